//! Record streaming under every reader in `read`: pulls an MCAP file through
//! the `mcap` crate's sans-io linear reader, a buffer at a time, opens each
//! chunk, and hands every record to a visitor. It gets everything it can out
//! of a damaged file: a chunk that fails its CRC or does not decompress is
//! skipped and reported with its offset and time range; a file cut short
//! (the recorder died) gives every complete record, those of a chunk cut in
//! the middle included, and says where the data ends and what was lost.
//!
//! In: a path. Out: parsed [`mcap::records::Record`]s, in file order, and
//! how the file ended.

use std::{
    io::{Read, Seek, SeekFrom},
    path::Path,
};

use binrw::BinRead;
use mcap::{
    McapError,
    records::{ChunkHeader, Record, op},
    sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions},
};

use super::{ReadError, file::RecordingFile};

/// Records larger than this are refused rather than buffered.
const RECORD_LENGTH_LIMIT: usize = 1 << 32;
/// Chunks that declare more uncompressed data than this are corrupt (a
/// damaged size field must not make the reader reserve exabytes).
const CHUNK_UNCOMPRESSED_LIMIT: u64 = 1 << 30;

/// What [`chunk_records`] did.
enum ChunkOutcome {
    /// Every record was visited (or the visitor asked to stop).
    Done(Flow),
    /// The chunk is corrupt: why. No record of it was visited.
    Corrupt(String),
}

/// Visits the records of a chunk, decompressed and checked (size, CRC)
/// before any is visited; for a `partial` chunk (the file ends inside it),
/// every complete record.
fn chunk_records<E>(
    header: &ChunkHeader,
    data: &[u8],
    partial: bool,
    visit: &mut impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<ChunkOutcome, E> {
    match decompress_chunk(header, data, partial) {
        Ok(records_bytes) => Ok(ChunkOutcome::Done(visit_chunk_content(
            &records_bytes,
            visit,
        )?)),
        Err(reason) => Ok(ChunkOutcome::Corrupt(reason)),
    }
}

/// A chunk's records, decompressed and checked (size, CRC): its content,
/// or why it is corrupt. For a `partial` chunk (the file ends inside it),
/// whatever decompresses. Every length is bounded by the chunk's declared
/// uncompressed size, which is itself bounded, so a damaged size field
/// cannot make the reader reserve exabytes.
pub(crate) fn decompress_chunk(
    header: &ChunkHeader,
    data: &[u8],
    partial: bool,
) -> Result<Vec<u8>, String> {
    if header.uncompressed_size > CHUNK_UNCOMPRESSED_LIMIT {
        return Err(format!(
            "the chunk declares {} uncompressed bytes",
            header.uncompressed_size
        ));
    }
    let size = header.uncompressed_size as usize;
    let compressed = if partial {
        data
    } else {
        let length = usize::try_from(header.compressed_size).unwrap_or(usize::MAX);
        data.get(..length).ok_or_else(|| {
            format!(
                "the chunk declares {} compressed bytes but holds {}",
                header.compressed_size,
                data.len()
            )
        })?
    };
    let mut records_bytes = Vec::with_capacity(size);
    let decompressed = match header.compression.as_str() {
        "" => {
            records_bytes.extend_from_slice(&compressed[..compressed.len().min(size)]);
            Ok(())
        }
        "zstd" => zstd::stream::read::Decoder::new(compressed)
            .and_then(|d| d.take(size as u64).read_to_end(&mut records_bytes))
            .map(drop),
        "lz4" => lz4::Decoder::new(compressed)
            .and_then(|d| d.take(size as u64).read_to_end(&mut records_bytes))
            .map(drop),
        other => return Err(format!("unsupported chunk compression {other:?}")),
    };
    if !partial {
        if let Err(e) = decompressed {
            return Err(format!("{} decompression failed: {e}", header.compression));
        }
        if records_bytes.len() != size {
            return Err(format!(
                "the chunk holds {} of its {size} uncompressed bytes",
                records_bytes.len()
            ));
        }
        let crc = crc32fast::hash(&records_bytes);
        if header.uncompressed_crc != 0 && crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC failed (expected {:08X}, got {crc:08X})",
                header.uncompressed_crc
            ));
        }
    }
    Ok(records_bytes)
}

/// Visits the records framed in `records_bytes` (a chunk's content, or
/// any run of records without the magic), parsed by the crate's reader,
/// up to the first that does not parse.
pub(crate) fn visit_chunk_content<E>(
    records_bytes: &[u8],
    visit: &mut impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<Flow, E> {
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_record_length_limit(records_bytes.len());
    let mut reader = LinearReader::new_with_options(options);
    let mut input = records_bytes;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(record) => {
                        if visit(record)? == Flow::Stop {
                            return Ok(Flow::Stop);
                        }
                    }
                    // A record that does not parse in a chunk that passed its CRC
                    // (or was cut): the rest of the chunk is lost.
                    Err(_) => break,
                }
            }
            Err(_) => break,
        }
    }
    Ok(Flow::Continue)
}

/// Whether the visitor wants more records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Flow {
    /// Go on with the next record.
    Continue,
    /// Stop reading; the file's remainder is not looked at.
    Stop,
}

/// Where a damaged recording stopped being readable, or a part of it that
/// could not be read.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Cut {
    /// The file.
    pub file: std::path::PathBuf,
    /// Byte offset of the record that could not be read.
    pub offset: u64,
    /// What was wrong, and what was lost.
    pub reason: String,
}

/// How a scan ended.
#[derive(Debug, Clone, Default)]
pub(crate) struct ScanEnd {
    /// Bytes of the file read.
    pub bytes_read: u64,
    /// Set when the file ended early or held a record that could not be read.
    pub cut: Option<Cut>,
    /// Chunks skipped because they were corrupt.
    pub corrupt_chunks: Vec<Cut>,
}

/// What the report says of a corrupt chunk skipped.
pub(crate) fn corrupt_chunk(error: &str, header: &ChunkHeader) -> String {
    format!(
        "corrupt chunk skipped ({error}); lost: {}",
        time_range(header)
    )
}

fn time_range(header: &ChunkHeader) -> String {
    format!(
        "messages logged from {:.3} s to {:.3} s",
        header.message_start_time as f64 * 1e-9,
        header.message_end_time as f64 * 1e-9
    )
}

/// Streams every record of the MCAP file at `path` to `visit`.
///
/// A file that does not start with the MCAP magic is an error. Problems
/// later in the file are reported in the returned [`ScanEnd`].
pub(crate) fn scan_records<E: From<ReadError>>(
    path: &Path,
    visit: impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<ScanEnd, E> {
    scan_records_skipping(path, |_| false, visit)
}

/// [`scan_records`], not opening the chunks at the offsets `skip` names (the
/// file's index says they hold nothing the caller wants).
pub(crate) fn scan_records_skipping<E: From<ReadError>>(
    path: &Path,
    skip: impl Fn(u64) -> bool,
    mut visit: impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<ScanEnd, E> {
    let io_error = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut source = Source::open(path).map_err(io_error)?;
    // No record is longer than the file: a damaged length field must not
    // make the reader reserve more.
    let length_limit = match &source {
        Source::Plain(file) => {
            let file_len = file.len().map_err(io_error)?;
            RECORD_LENGTH_LIMIT.min(usize::try_from(file_len).unwrap_or(usize::MAX))
        }
        Source::Zstd(_) => RECORD_LENGTH_LIMIT,
    };
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_record_length_limit(length_limit);
    let mut reader = LinearReader::new_with_options(options);
    let mut end = ScanEnd::default();
    let mut records_seen = 0_u64;
    // Offset of the next top-level record: after the 8 magic bytes.
    let mut offset = mcap::MAGIC.len() as u64;
    let cut = |offset: u64, reason: String| Cut {
        file: path.to_path_buf(),
        offset,
        reason,
    };
    while let Some(event) = reader.next_event() {
        if crate::interrupt::requested() {
            return Err(ReadError::Interrupted.into());
        }
        let event = match event {
            Ok(event) => event,
            Err(error) => {
                if records_seen == 0 {
                    return Err(first_record_error(path, end.bytes_read, error).into());
                }
                if matches!(error, McapError::UnexpectedEof) {
                    let reason = match &mut source {
                        Source::Plain(file) => recover_tail(file, offset, &mut visit)?,
                        Source::Zstd(_) => format!(
                            "{}; the data ends at byte {offset} of the decompressed file",
                            describe(&error)
                        ),
                    };
                    end.cut = Some(cut(offset, reason));
                } else {
                    end.cut = Some(cut(offset, describe(&error)));
                }
                return Ok(end);
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let read = loop {
                    match source.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        // A compressed file cut short: what was read stands.
                        Err(e) if matches!(source, Source::Zstd(_)) && records_seen > 0 => {
                            end.cut = Some(cut(
                                offset,
                                format!(
                                    "the zstd-compressed file cannot be read further ({e}); the data ends at byte {offset} of the decompressed file"
                                ),
                            ));
                            return Ok(end);
                        }
                        Err(e) => return Err(io_error(e).into()),
                    }
                };
                end.bytes_read += read as u64;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                records_seen += 1;
                let record_offset = offset;
                offset += 9 + data.len() as u64;
                let record = match mcap::parse_record(opcode, data) {
                    Ok(record) => record,
                    Err(error) => {
                        end.cut = Some(cut(
                            record_offset,
                            format!("record with opcode {opcode:#04x}: {}", describe(&error)),
                        ));
                        return Ok(end);
                    }
                };
                let Record::Chunk { header, data } = record else {
                    if visit(record)? == Flow::Stop {
                        return Ok(end);
                    }
                    continue;
                };
                if skip(record_offset) {
                    continue;
                }
                // A chunk's records are checked (CRC, decompression) before
                // any is used: a corrupt chunk is skipped whole.
                match chunk_records(&header, &data, false, &mut visit)? {
                    ChunkOutcome::Done(Flow::Stop) => return Ok(end),
                    ChunkOutcome::Done(Flow::Continue) => {}
                    ChunkOutcome::Corrupt(error) => end
                        .corrupt_chunks
                        .push(cut(record_offset, corrupt_chunk(&error, &header))),
                }
            }
        }
    }
    Ok(end)
}

/// A recording file as its bytes come: plain MCAP, or a whole MCAP file
/// compressed with zstd (rosbag2's `compression_mode: file`,
/// `*.mcap.zstd`), decompressed as it streams.
enum Source {
    Plain(RecordingFile),
    Zstd(zstd::stream::read::Decoder<'static, std::io::BufReader<RecordingFile>>),
}

/// The magic number that starts a zstd frame.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];

impl Source {
    fn open(path: &Path) -> std::io::Result<Self> {
        let mut file = RecordingFile::open_streaming(path)?;
        let mut magic = [0_u8; 4];
        let mut got = 0;
        while got < magic.len() {
            match file.read(&mut magic[got..])? {
                0 => break,
                n => got += n,
            }
        }
        file.seek(SeekFrom::Start(0))?;
        if got == magic.len() && magic == ZSTD_MAGIC {
            Ok(Self::Zstd(zstd::stream::read::Decoder::new(file)?))
        } else {
            Ok(Self::Plain(file))
        }
    }

    fn read(&mut self, buffer: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Self::Plain(file) => file.read(buffer),
            Self::Zstd(decoder) => decoder.read(buffer),
        }
    }
}

/// The file ends inside the record at `offset`. When that record is a
/// chunk, visits the complete records its partial data holds. Returns what
/// happened, for the report.
fn recover_tail<E: From<ReadError>>(
    file: &mut RecordingFile,
    offset: u64,
    visit: &mut impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<String, E> {
    let mut tail = Vec::new();
    let read = file
        .seek(SeekFrom::Start(offset))
        .and_then(|_| file.take(RECORD_LENGTH_LIMIT as u64).read_to_end(&mut tail));
    let unfinished = "the file ends in the middle of a record (an unfinished recording?)";
    if read.is_err() || tail.len() < 9 || tail[0] != op::CHUNK {
        return Ok(format!("{unfinished}; the data ends at byte {offset}"));
    }
    let mut body = std::io::Cursor::new(&tail[9..]);
    let Ok(header) = ChunkHeader::read_le(&mut body) else {
        return Ok(format!(
            "{unfinished}: a chunk whose header is cut; the data ends at byte {offset}"
        ));
    };
    let range = time_range(&header);
    let start = 9 + body.position() as usize;
    let mut recovered = 0_u64;
    let mut last_log_time = None;
    let mut counting = |record: Record<'_>| {
        if let Record::Message { header, .. } = &record {
            recovered += 1;
            last_log_time = Some(header.log_time);
        }
        visit(record)
    };
    chunk_records(&header, &tail[start..], true, &mut counting)?;
    let used = match last_log_time {
        Some(t) => format!(
            "{recovered} messages of it recovered, up to {:.3} s",
            t as f64 * 1e-9
        ),
        None => "none of its messages could be recovered".to_string(),
    };
    Ok(format!(
        "{unfinished}: the last chunk (at byte {offset}, {range}) is cut short; {used}; what followed was lost"
    ))
}

fn first_record_error(path: &Path, bytes_read: u64, error: McapError) -> ReadError {
    match error {
        McapError::BadMagic | McapError::UnexpectedEof if bytes_read < 8 => ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: if bytes_read == 0 {
                "the file is empty".to_string()
            } else {
                "it does not start with the MCAP magic bytes".to_string()
            },
        },
        McapError::BadMagic => ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: "it does not start with the MCAP magic bytes".to_string(),
        },
        other => ReadError::Mcap {
            path: path.to_path_buf(),
            offset: bytes_read,
            reason: describe(&other),
        },
    }
}

fn describe(error: &McapError) -> String {
    match error {
        McapError::UnexpectedEof => {
            "the file ends in the middle of a record (an unfinished recording?)".into()
        }
        McapError::UnexpectedEoc => "a chunk ends in the middle of a record".into(),
        other => other.to_string(),
    }
}
