//! Indexed reading, part of stage `input`: the chunks of an MCAP file that
//! hold the wanted channels, found by the file's chunk index, read by
//! offset, and decompressed and decoded on all cores (rayon), handed on in
//! file order with a bounded read-ahead, so memory stays flat. What
//! [`super::decode`] uses when a file's summary section indexes every chunk
//! and nothing the index does not cover holds a wanted message; otherwise
//! it streams the file.
//!
//! In: a file, its [`FileIndex`], which channels are wanted, and a
//! stateless decoder of their messages. Out: each chunk's messages on those
//! channels, in file order ([`DecodedChunk`]), or why the chunk is corrupt.

use std::{
    collections::{BTreeMap, HashMap},
    io::{Read, Seek, SeekFrom},
    ops::Range,
    path::Path,
};

use binrw::BinRead;
use mcap::records::{ChunkHeader, Record, op};
use rayon::prelude::*;

use super::{
    MessageError, ReadError,
    file::RecordingFile,
    scan::{Flow, corrupt_chunk, decompress_chunk, visit_chunk_content},
};
use crate::samples::Sample;

/// A channel as the summary section lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct IndexedChannel {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
}

/// A chunk as the chunk index lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct IndexedChunk {
    /// Offset of the chunk record.
    offset: u64,
    /// Length of the chunk record.
    length: u64,
    /// Where the chunk's message indexes end.
    end: u64,
    /// The channels with messages in it; `None` when the index does not say.
    channels: Option<Vec<u16>>,
}

/// What a file's summary section says of its chunks and channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FileIndex {
    /// By offset.
    chunks: Vec<IndexedChunk>,
    /// It lists every chunk the statistics count.
    complete: bool,
    pub channels: BTreeMap<u16, IndexedChannel>,
}

impl FileIndex {
    /// The index of a file's summary, when it has one.
    pub(crate) fn of(summary: &mcap::Summary) -> Option<Self> {
        let stats = summary.stats.as_ref()?;
        if summary.chunk_indexes.is_empty() {
            return None;
        }
        let complete = stats.chunk_count as usize == summary.chunk_indexes.len();
        let mut chunks: Vec<IndexedChunk> = summary
            .chunk_indexes
            .iter()
            .map(|c| IndexedChunk {
                offset: c.chunk_start_offset,
                length: c.chunk_length,
                end: c
                    .chunk_start_offset
                    .saturating_add(c.chunk_length)
                    .saturating_add(c.message_index_length),
                channels: (!c.message_index_offsets.is_empty())
                    .then(|| c.message_index_offsets.keys().copied().collect()),
            })
            .collect();
        chunks.sort_by_key(|c| c.offset);
        let channels = summary
            .channels
            .iter()
            .map(|(&id, c)| {
                let (schema_name, schema_encoding) = c
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone()))
                    .unwrap_or_default();
                let channel = IndexedChannel {
                    topic: c.topic.clone(),
                    schema_name,
                    schema_encoding,
                    message_encoding: c.message_encoding.clone(),
                };
                (id, channel)
            })
            .collect();
        Some(Self {
            chunks,
            complete,
            channels,
        })
    }

    /// Whether the chunk at `offset` is indexed with its channels and none
    /// of them is on a topic that is `wanted`.
    pub(crate) fn chunk_lacks(&self, offset: u64, wanted: impl Fn(&str) -> bool) -> bool {
        let Ok(at) = self.chunks.binary_search_by_key(&offset, |c| c.offset) else {
            return false;
        };
        self.chunks[at].channels.as_ref().is_some_and(|ids| {
            !ids.iter()
                .filter_map(|id| self.channels.get(id))
                .any(|c| wanted(&c.topic))
        })
    }
}

/// The chunks to read from one file and the channels wanted in them.
#[derive(Debug)]
pub(crate) struct Plan<'a> {
    file: &'a Path,
    chunks: Vec<&'a IndexedChunk>,
    /// Channel id -> the caller's slot for it.
    slots: HashMap<u16, usize>,
    /// Bytes read to make sure nothing lies outside the chunks.
    pub bytes_read: u64,
}

/// The chunks of `file` that hold the channels `slot` gives a slot, when
/// the index can be trusted to find every message on them: the chunks do
/// not overlap, and the records between and around them (read here; in
/// files from the usual writers there are none but the header and the
/// summary) hold no chunk the index lacks and no wanted message. `None`
/// means: stream the file.
pub(crate) fn plan<'a>(
    file: &'a Path,
    index: &'a FileIndex,
    slot: impl Fn(&IndexedChannel) -> Option<usize>,
) -> Option<Plan<'a>> {
    if !index.complete {
        return None;
    }
    let slots: HashMap<u16, usize> = index
        .channels
        .iter()
        .filter_map(|(&id, channel)| slot(channel).map(|s| (id, s)))
        .collect();
    let mut handle = RecordingFile::open(file).ok()?;
    let file_len = handle.len().ok()?;
    let mut bytes_read = 0;
    // The records outside the chunks: from the header to the first chunk,
    // between chunks (after each one's message indexes), and after the last.
    let mut from = mcap::MAGIC.len() as u64;
    for chunk in index.chunks.iter().map(Some).chain(std::iter::once(None)) {
        let to = chunk.map_or(file_len, |c| c.offset);
        if to < from || chunk.is_some_and(|c| c.end > file_len) {
            return None;
        }
        if to > from {
            let mut gap = vec![0; usize::try_from(to - from).ok()?];
            handle.seek(SeekFrom::Start(from)).ok()?;
            handle.read_exact(&mut gap).ok()?;
            bytes_read += gap.len() as u64;
            if !gap_is_clear(&gap, &slots, chunk.is_none()) {
                return None;
            }
        }
        if let Some(chunk) = chunk {
            from = chunk.end;
        }
    }
    let chunks: Vec<&IndexedChunk> = index
        .chunks
        .iter()
        .filter(|c| {
            c.channels
                .as_ref()
                .is_none_or(|ids| ids.iter().any(|id| slots.contains_key(id)))
        })
        .collect();
    log::debug!(
        "{}: {} of {} chunks hold the wanted channels; read by the chunk index",
        file.display(),
        chunks.len(),
        index.chunks.len()
    );
    Some(Plan {
        file,
        chunks,
        slots,
        bytes_read,
    })
}

/// Whether records outside the chunks hold nothing the chunk index would
/// miss: no chunk, no message on a wanted channel, nothing unreadable. The
/// last gap ends at the data section's end.
fn gap_is_clear(gap: &[u8], slots: &HashMap<u16, usize>, last: bool) -> bool {
    let mut clear = true;
    let mut parsed = 0_usize;
    let _ = visit_chunk_content(gap, &mut |record: Record<'_>| {
        parsed += 1;
        match record {
            Record::Chunk { .. } => clear = false,
            Record::Message { header, .. } if slots.contains_key(&header.channel_id) => {
                clear = false
            }
            Record::DataEnd(_) if last => return Ok::<_, ()>(Flow::Stop),
            _ => {}
        }
        Ok(if clear { Flow::Continue } else { Flow::Stop })
    });
    // A gap that holds no readable record (or stops being readable before
    // the data section ends) is not clear: the streaming reader decides.
    clear && parsed > 0
}

/// A message of a wanted channel, as a chunk holds it.
#[derive(Debug)]
pub(crate) struct ChunkMessage {
    /// The caller's slot of its channel.
    pub slot: usize,
    /// Its log time, ns.
    pub log_time_ns: i64,
    /// Its bytes, in the chunk's [`DecodedChunk::arena`].
    pub data: Range<usize>,
    /// What the stateless decoder made of it, if it could.
    pub decoded: Option<Result<Sample, MessageError>>,
}

/// A chunk's messages on the wanted channels, in file order.
#[derive(Debug)]
pub(crate) struct DecodedChunk {
    /// Offset of the chunk record.
    pub offset: u64,
    /// The messages.
    pub messages: Vec<ChunkMessage>,
    /// Their bytes.
    pub arena: Vec<u8>,
    /// Set when the chunk is corrupt (none of its messages is given): why,
    /// and what was lost.
    pub corrupt: Option<String>,
}

/// Reads the chunks of `plan`, a window of them at a time (twice the
/// threads), decompressing and decoding each window on the thread pool
/// while `consume` takes the window before, in file order. `decode` turns
/// a message of a slot into a sample when it can do so without the
/// messages before it. Returns the bytes read.
pub(crate) fn read_chunks<E: From<ReadError>>(
    plan: &Plan<'_>,
    decode: impl Fn(usize, &[u8], i64) -> Option<Result<Sample, MessageError>> + Sync,
    mut consume: impl FnMut(DecodedChunk) -> Result<Flow, E>,
) -> Result<u64, E> {
    let io_error = |source| ReadError::Io {
        path: plan.file.to_path_buf(),
        source,
    };
    let mut handle = RecordingFile::open(plan.file).map_err(io_error)?;
    let window = (2 * rayon::current_num_threads()).max(2);
    let mut bytes_read = plan.bytes_read;
    let mut ready: Vec<DecodedChunk> = Vec::new();
    for chunks in plan
        .chunks
        .chunks(window)
        .map(Some)
        .chain(std::iter::once(None))
    {
        if crate::interrupt::requested() {
            return Err(ReadError::Interrupted.into());
        }
        let mut raw = Vec::new();
        let ranges: Vec<Range<u64>> = chunks
            .into_iter()
            .flatten()
            .map(|c| c.offset..c.offset + c.length)
            .collect();
        handle.prefetch(&ranges).map_err(io_error)?;
        for chunk in chunks.into_iter().flatten() {
            let length = usize::try_from(chunk.length).unwrap_or(usize::MAX);
            let mut bytes = Vec::with_capacity(length);
            handle
                .seek(SeekFrom::Start(chunk.offset))
                .and_then(|_| (&mut handle).take(chunk.length).read_to_end(&mut bytes))
                .and_then(|read| {
                    if read == length {
                        Ok(())
                    } else {
                        Err(std::io::ErrorKind::UnexpectedEof.into())
                    }
                })
                .map_err(io_error)?;
            bytes_read += bytes.len() as u64;
            raw.push((chunk.offset, bytes));
        }
        let mut decoded = Vec::new();
        let flow = rayon::in_place_scope(|scope| {
            scope.spawn(|_| {
                decoded = raw
                    .into_par_iter()
                    .map(|(offset, bytes)| decode_chunk(offset, &bytes, &plan.slots, &decode))
                    .collect();
            });
            for chunk in ready.drain(..) {
                if consume(chunk)? == Flow::Stop {
                    return Ok(Flow::Stop);
                }
            }
            Ok::<_, E>(Flow::Continue)
        })?;
        if flow == Flow::Stop {
            break;
        }
        ready = decoded;
    }
    Ok(bytes_read)
}

/// One chunk record's messages on the wanted channels.
fn decode_chunk(
    offset: u64,
    record: &[u8],
    slots: &HashMap<u16, usize>,
    decode: &(impl Fn(usize, &[u8], i64) -> Option<Result<Sample, MessageError>> + Sync),
) -> DecodedChunk {
    let mut chunk = DecodedChunk {
        offset,
        messages: Vec::new(),
        arena: Vec::new(),
        corrupt: None,
    };
    let mut body = std::io::Cursor::new(record.get(9..).unwrap_or_default());
    let header = match ChunkHeader::read_le(&mut body) {
        Ok(header) if record[0] == op::CHUNK => header,
        _ => {
            chunk.corrupt = Some(format!(
                "the chunk index points at byte {offset}, which holds no chunk; what it indexes there was lost"
            ));
            return chunk;
        }
    };
    let data = &record[9 + body.position() as usize..];
    let content = match decompress_chunk(&header, data, false) {
        Ok(content) => content,
        Err(error) => {
            chunk.corrupt = Some(corrupt_chunk(&error, &header));
            return chunk;
        }
    };
    let _ = visit_chunk_content(&content, &mut |record: Record<'_>| {
        if let Record::Message { header, data } = record
            && let Some(&slot) = slots.get(&header.channel_id)
        {
            let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
            let decoded = decode(slot, &data, log_time_ns);
            // The bytes are kept where the decoder still needs them: a
            // message it could not decode alone, a pose (whose frame is checked).
            let start = chunk.arena.len();
            if !matches!(decoded, Some(Ok(Sample::Encoder(_)))) {
                chunk.arena.extend_from_slice(&data);
            }
            chunk.messages.push(ChunkMessage {
                slot,
                log_time_ns,
                data: start..chunk.arena.len(),
                decoded,
            });
        }
        Ok::<_, ()>(Flow::Continue)
    });
    chunk
}
