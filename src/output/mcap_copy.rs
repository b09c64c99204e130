//! The MCAP copy writer: a recording copied record by record with new
//! channels, messages, metadata and attachments added (part of stage
//! `output`).
//!
//! In: the records of an input recording and the new content. Out: one
//! MCAP file, atomically.

use std::{
    collections::BTreeMap,
    fs,
    io::{BufWriter, Write},
    path::{Path, PathBuf},
    sync::mpsc,
    thread,
};

use foxglove::Encode;

use super::{AtomicFile, Result, WriteError, encode::CALIBRATION_FDS, mcap_options, refuse_input};

/// A schema for a new channel.
#[derive(Debug, Clone)]
pub struct NewSchema {
    /// Schema name, e.g. `foxglove.PoseInFrame`.
    pub name: String,
    /// Schema encoding, e.g. `protobuf`.
    pub encoding: String,
    /// Schema data.
    pub data: Vec<u8>,
}

impl NewSchema {
    /// The schema of a Foxglove message type.
    pub fn foxglove<T: Encode>() -> Self {
        let schema = T::get_schema().expect("foxglove types carry their schema");
        Self {
            name: schema.name,
            encoding: schema.encoding,
            data: schema.data.into_owned(),
        }
    }

    /// The `ros2msg` schema of `nav_msgs/msg/Odometry`.
    pub fn ros2_odometry() -> Self {
        Self {
            name: "nav_msgs/msg/Odometry".to_string(),
            encoding: "ros2msg".to_string(),
            data: crate::input::ros2::ODOMETRY_DEFINITION.as_bytes().to_vec(),
        }
    }

    /// The schema of `umbmark.Calibration`.
    pub fn calibration() -> Self {
        Self {
            name: "umbmark.Calibration".to_string(),
            encoding: "protobuf".to_string(),
            data: CALIBRATION_FDS.to_vec(),
        }
    }
}

/// A copy of a recording with channels, messages, metadata and attachments
/// added: every input record goes through [`McapCopy::copy`] unchanged in
/// content (schema and channel ids renumbered, so that the files of a
/// rosbag2 folder become one), new ones through the other methods.
///
/// The calls are queued in batches and, when the thread pool has more than
/// one thread, handed to a thread of the copy's own that owns the `mcap`
/// writer (chunking, compression, writing), so that the compression runs
/// beside the reading, decoding and dead reckoning of the input; with one
/// thread each batch is written when it is full. The writer sees the same
/// calls in the same order either way: the file is the same byte for byte.
pub struct McapCopy {
    file: AtomicFile,
    sink: Sink,
    batch: Batch,
    ids: Ids,
    /// Input id -> output id, for the file being copied.
    schema_ids: BTreeMap<u16, u16>,
    channel_ids: BTreeMap<u16, u16>,
    sequences: BTreeMap<u16, u32>,
}

type Writer = mcap::Writer<BufWriter<fs::File>>;

/// Where the batches go.
enum Sink {
    /// Written here, when full (`None` once taken back).
    Here(Option<Box<Writer>>),
    /// Written by the writer thread, which gives the writer back when the
    /// channel closes (or the error that stopped it).
    Thread {
        batches: Option<mpsc::SyncSender<Batch>>,
        writer: Option<thread::JoinHandle<mcap::McapResult<Writer>>>,
    },
}

/// Batches in flight to the writer thread: bounds the memory the copy holds
/// ahead of the writer.
const BATCHES_IN_FLIGHT: usize = 4;
/// Bytes of message data a batch collects before it is handed on.
const BATCH_BYTES: usize = 1 << 20;
/// Calls a batch collects before it is handed on.
const BATCH_CALLS: usize = 8192;

/// Calls on the writer, in order; messages' data in one buffer.
#[derive(Default)]
struct Batch {
    calls: Vec<Call>,
    data: Vec<u8>,
}

/// One call on the `mcap` writer (the rare ones boxed: a batch holds
/// thousands of messages).
enum Call {
    Schema(Box<(u16, mcap::records::SchemaHeader, Vec<u8>)>),
    Channel(Box<mcap::records::Channel>),
    /// A message whose data ends at `end` in the batch's buffer (it starts
    /// where the one before ended).
    Message {
        header: mcap::records::MessageHeader,
        end: usize,
    },
    Attachment(Box<mcap::Attachment<'static>>),
    Metadata(Box<mcap::records::Metadata>),
    Private(Box<(u8, Vec<u8>)>),
}

/// The writer was taken back already.
fn stopped() -> mcap::McapError {
    mcap::McapError::Io(std::io::Error::other("the copy's writer has stopped"))
}

impl Drop for Sink {
    /// An unfinished copy's writer thread is let finish before the copy
    /// (and its temporary file) goes.
    fn drop(&mut self) {
        if let Sink::Thread { batches, writer } = self {
            batches.take();
            if let Some(writer) = writer.take() {
                let _ = writer.join();
            }
        }
    }
}

impl Batch {
    fn is_full(&self) -> bool {
        self.data.len() >= BATCH_BYTES || self.calls.len() >= BATCH_CALLS
    }

    /// Makes the calls on `writer`.
    fn apply(self, writer: &mut Writer) -> mcap::McapResult<()> {
        let mut start = 0;
        for call in self.calls {
            match call {
                Call::Schema(schema) => {
                    let (id, header, data) = &*schema;
                    writer
                        .add_schema_with_id(*id, &header.name, &header.encoding, data)
                        .map(drop)?
                }
                Call::Channel(c) => writer
                    .add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map(drop)?,
                Call::Message { header, end } => {
                    writer.write_to_known_channel(&header, &self.data[start..end])?;
                    start = end;
                }
                Call::Attachment(attachment) => writer.attach(&attachment)?,
                Call::Metadata(metadata) => writer.write_metadata(&metadata)?,
                Call::Private(record) => {
                    writer.write_private_record(record.0, &record.1, Default::default())?
                }
            }
        }
        Ok(())
    }
}

/// Schema and channel ids of the output, given out as the `mcap` writer's
/// `add_schema` and `add_channel` would (the same content gets the same id)
/// so that they are known before the writer has seen the call.
#[derive(Default)]
struct Ids {
    schemas: BTreeMap<(String, String, Vec<u8>), u16>,
    channels: BTreeMap<(u16, String, String, BTreeMap<String, String>), u16>,
}

impl Ids {
    /// The id of a schema, and whether it is new.
    fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Option<(u16, bool)> {
        let key = (name.to_string(), encoding.to_string(), data.to_vec());
        if let Some(&id) = self.schemas.get(&key) {
            return Some((id, false));
        }
        // Schema id 0 means "no schema".
        let id = u16::try_from(self.schemas.len() + 1).ok()?;
        self.schemas.insert(key, id);
        Some((id, true))
    }

    /// The id of a channel, and whether it is new.
    fn channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Option<(u16, bool)> {
        let key = (
            schema_id,
            topic.to_string(),
            encoding.to_string(),
            metadata.clone(),
        );
        if let Some(&id) = self.channels.get(&key) {
            return Some((id, false));
        }
        // As the `mcap` writer does, from 1.
        let id = u16::try_from(self.channels.len() + 1).ok()?;
        self.channels.insert(key, id);
        Some((id, true))
    }
}

impl McapCopy {
    /// Starts a copy at `destination` whose header has the input's
    /// `profile` (e.g. `ros2`), refusing a path equal to one of `inputs`.
    pub fn create(destination: &Path, inputs: &[PathBuf], profile: &str) -> Result<Self> {
        refuse_input(destination, inputs)?;
        let mut file = AtomicFile::create(destination)?;
        let io_error = |source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        };
        let handle = file.file().try_clone().map_err(io_error)?;
        let writer = mcap_options()
            .profile(profile)
            .create(BufWriter::with_capacity(1 << 20, handle))
            .map_err(|source| WriteError::Mcap {
                path: destination.to_path_buf(),
                source,
            })?;
        let sink = if rayon::current_num_threads() > 1 {
            let (batches, received) = mpsc::sync_channel::<Batch>(BATCHES_IN_FLIGHT);
            let writer = thread::Builder::new()
                .name("umbmark-writer".to_string())
                .spawn(move || {
                    let mut writer = writer;
                    for batch in received {
                        batch.apply(&mut writer)?;
                    }
                    Ok(writer)
                })
                .map_err(io_error)?;
            Sink::Thread {
                batches: Some(batches),
                writer: Some(writer),
            }
        } else {
            Sink::Here(Some(Box::new(writer)))
        };
        Ok(Self {
            file,
            sink,
            batch: Batch::default(),
            ids: Ids::default(),
            schema_ids: BTreeMap::new(),
            channel_ids: BTreeMap::new(),
            sequences: BTreeMap::new(),
        })
    }

    fn mcap_error(&self, source: mcap::McapError) -> WriteError {
        WriteError::Mcap {
            path: self.file.destination().to_path_buf(),
            source,
        }
    }

    /// Queues a call; hands the batch on when it is full.
    fn call(&mut self, call: Call) -> Result<()> {
        self.batch.calls.push(call);
        if self.batch.is_full() {
            self.hand_on()?;
        }
        Ok(())
    }

    /// Hands the batch to the writer (or its thread).
    fn hand_on(&mut self) -> Result<()> {
        let batch = std::mem::take(&mut self.batch);
        let result = match &mut self.sink {
            Sink::Here(Some(writer)) => batch.apply(writer),
            Sink::Here(None) => Err(stopped()),
            Sink::Thread { batches, .. } => match batches.as_ref().map(|b| b.send(batch)) {
                Some(Ok(())) => Ok(()),
                // The writer thread stopped: its error says why.
                _ => self.writer().map(drop),
            },
        };
        result.map_err(|e| self.mcap_error(e))
    }

    /// The writer, back from its thread when there is one (all batches
    /// handed on are written).
    fn writer(&mut self) -> mcap::McapResult<Writer> {
        match &mut self.sink {
            Sink::Here(writer) => writer.take().map(|w| *w).ok_or_else(stopped),
            Sink::Thread { batches, writer } => {
                batches.take();
                match writer.take().map(thread::JoinHandle::join) {
                    Some(Ok(result)) => result,
                    Some(Err(_)) => Err(mcap::McapError::Io(std::io::Error::other(
                        "the writer thread panicked",
                    ))),
                    None => Err(stopped()),
                }
            }
        }
    }

    /// Begins copying the next input file: its ids are its own.
    pub fn start_file(&mut self) {
        self.schema_ids.clear();
        self.channel_ids.clear();
    }

    /// A new schema's id, queueing its record when it is new.
    fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        let (id, new) = self
            .ids
            .schema(name, encoding, data)
            .ok_or_else(|| self.mcap_error(mcap::McapError::TooManySchemas))?;
        if new {
            let header = mcap::records::SchemaHeader {
                id,
                name: name.to_string(),
                encoding: encoding.to_string(),
            };
            self.call(Call::Schema(Box::new((id, header, data.to_vec()))))?;
        }
        Ok(id)
    }

    /// A new channel's id, queueing its record when it is new.
    fn channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16> {
        let (id, new) = self
            .ids
            .channel(schema_id, topic, message_encoding, metadata)
            .ok_or_else(|| self.mcap_error(mcap::McapError::TooManyChannels))?;
        if new {
            self.call(Call::Channel(Box::new(mcap::records::Channel {
                id,
                schema_id,
                topic: topic.to_string(),
                message_encoding: message_encoding.to_string(),
                metadata: metadata.clone(),
            })))?;
        }
        Ok(id)
    }

    fn message(&mut self, header: mcap::records::MessageHeader, data: &[u8]) -> Result<()> {
        self.batch.data.extend_from_slice(data);
        let end = self.batch.data.len();
        self.call(Call::Message { header, end })
    }

    /// Copies one input record. Records that only index or summarise the
    /// input (chunk and message indexes, statistics, summary offsets, the
    /// header and footer) are not copied: the writer makes its own.
    pub fn copy(&mut self, record: &mcap::records::Record<'_>) -> Result<()> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => {
                let id = self.schema(&header.name, &header.encoding, data)?;
                self.schema_ids.insert(header.id, id);
            }
            Record::Channel(channel) => {
                let schema_id = self
                    .schema_ids
                    .get(&channel.schema_id)
                    .copied()
                    .unwrap_or(0);
                let id = self.channel(
                    schema_id,
                    &channel.topic,
                    &channel.message_encoding,
                    &channel.metadata,
                )?;
                self.channel_ids.insert(channel.id, id);
            }
            Record::Message { header, data } => match self.channel_ids.get(&header.channel_id) {
                Some(&channel_id) => self.message(
                    mcap::records::MessageHeader {
                        channel_id,
                        ..*header
                    },
                    data,
                )?,
                None => {
                    return Err(self.mcap_error(mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    )));
                }
            },
            Record::Attachment { header, data, .. } => {
                self.call(Call::Attachment(Box::new(mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name.clone(),
                    media_type: header.media_type.clone(),
                    data: std::borrow::Cow::Owned(data.to_vec()),
                })))?
            }
            Record::Metadata(metadata) => self.call(Call::Metadata(Box::new(metadata.clone())))?,
            Record::Unknown { opcode, data } if *opcode >= 0x80 => {
                self.call(Call::Private(Box::new((*opcode, data.to_vec()))))?
            }
            _ => {}
        }
        Ok(())
    }

    /// Adds a channel of umbmark's; returns its id.
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema: &NewSchema,
        message_encoding: &str,
    ) -> Result<u16> {
        let schema_id = self.schema(&schema.name, &schema.encoding, &schema.data)?;
        self.channel(schema_id, topic, message_encoding, &BTreeMap::new())
    }

    /// Writes a message of a new channel, log and publish time `log_time_ns`.
    pub fn write(&mut self, channel_id: u16, log_time_ns: u64, data: &[u8]) -> Result<()> {
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.message(header, data)
    }

    /// Adds an attachment.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        self.call(Call::Attachment(Box::new(mcap::Attachment {
            log_time: log_time_ns,
            create_time: log_time_ns,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Owned(data.to_vec()),
        })))
    }

    /// Adds a metadata record.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<()> {
        self.call(Call::Metadata(Box::new(mcap::records::Metadata {
            name: name.to_string(),
            metadata: values,
        })))
    }

    /// Finishes the file (summary, indexes) and renames it into place.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.hand_on()?;
        let mut writer = self.writer().map_err(|e| self.mcap_error(e))?;
        writer.finish().map_err(|e| self.mcap_error(e))?;
        let mut sink = writer.into_inner();
        sink.flush().map_err(|source| WriteError::Io {
            path: self.file.destination().to_path_buf(),
            source,
        })?;
        drop(sink);
        let Self { file, .. } = self;
        file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A copy whose writer fails (a message of a channel it was never
    /// given) reports the failure when it finishes, on its own thread or
    /// not, and leaves nothing at the destination.
    #[test]
    fn a_failed_write_leaves_nothing() {
        for threads in [1, 2] {
            let dir = tempfile::tempdir().unwrap();
            let destination = dir.path().join("out.mcap");
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let result = pool.install(|| {
                let mut copy = McapCopy::create(&destination, &[], "").unwrap();
                let channel = copy
                    .add_channel("/a", &NewSchema::calibration(), "protobuf")
                    .unwrap();
                copy.write(channel, 1, b"x").unwrap();
                copy.write(channel + 7, 2, b"y").unwrap();
                copy.finish()
            });
            let error = result.unwrap_err().to_string();
            assert!(error.contains("out.mcap"), "{threads} threads: {error}");
            assert!(!destination.exists(), "{threads} threads");
            assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        }
    }

    /// The ids given out ahead of the writer are the ones it would give.
    #[test]
    fn ids_are_the_writers() {
        let mut ids = Ids::default();
        let mut writer = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        let none = BTreeMap::new();
        for (name, topic) in [("a", "/x"), ("b", "/y"), ("a", "/z"), ("a", "/x")] {
            let (schema, _) = ids.schema(name, "protobuf", name.as_bytes()).unwrap();
            let expected = writer
                .add_schema(name, "protobuf", name.as_bytes())
                .unwrap();
            assert_eq!(schema, expected);
            let (channel, _) = ids.channel(schema, topic, "protobuf", &none).unwrap();
            let expected = writer
                .add_channel(schema, topic, "protobuf", &none)
                .unwrap();
            assert_eq!(channel, expected);
        }
    }
}
