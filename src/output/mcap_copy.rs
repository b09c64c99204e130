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
pub struct McapCopy {
    file: AtomicFile,
    writer: mcap::Writer<BufWriter<fs::File>>,
    /// Input id -> output id, for the file being copied.
    schema_ids: BTreeMap<u16, u16>,
    channel_ids: BTreeMap<u16, u16>,
    sequences: BTreeMap<u16, u32>,
}

impl McapCopy {
    /// Starts a copy at `destination` whose header has the input's
    /// `profile` (e.g. `ros2`), refusing a path equal to one of `inputs`.
    pub fn create(destination: &Path, inputs: &[PathBuf], profile: &str) -> Result<Self> {
        refuse_input(destination, inputs)?;
        let mut file = AtomicFile::create(destination)?;
        let handle = file.file().try_clone().map_err(|source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        })?;
        let writer = mcap_options()
            .profile(profile)
            .create(BufWriter::with_capacity(1 << 20, handle))
            .map_err(|source| WriteError::Mcap {
                path: destination.to_path_buf(),
                source,
            })?;
        Ok(Self {
            file,
            writer,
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

    /// Begins copying the next input file: its ids are its own.
    pub fn start_file(&mut self) {
        self.schema_ids.clear();
        self.channel_ids.clear();
    }

    /// Copies one input record. Records that only index or summarise the
    /// input (chunk and message indexes, statistics, summary offsets, the
    /// header and footer) are not copied: the writer makes its own.
    pub fn copy(&mut self, record: &mcap::records::Record<'_>) -> Result<()> {
        use mcap::records::Record;
        let result = match record {
            Record::Schema { header, data } => self
                .writer
                .add_schema(&header.name, &header.encoding, data)
                .map(|id| {
                    self.schema_ids.insert(header.id, id);
                }),
            Record::Channel(channel) => {
                let schema_id = self
                    .schema_ids
                    .get(&channel.schema_id)
                    .copied()
                    .unwrap_or(0);
                self.writer
                    .add_channel(
                        schema_id,
                        &channel.topic,
                        &channel.message_encoding,
                        &channel.metadata,
                    )
                    .map(|id| {
                        self.channel_ids.insert(channel.id, id);
                    })
            }
            Record::Message { header, data } => match self.channel_ids.get(&header.channel_id) {
                Some(&channel_id) => self.writer.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id,
                        ..*header
                    },
                    data,
                ),
                None => Err(mcap::McapError::UnknownChannel(
                    header.sequence,
                    header.channel_id,
                )),
            },
            Record::Attachment { header, data, .. } => self.writer.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name.clone(),
                media_type: header.media_type.clone(),
                data: std::borrow::Cow::Borrowed(data),
            }),
            Record::Metadata(metadata) => self.writer.write_metadata(metadata),
            Record::Unknown { opcode, data } if *opcode >= 0x80 => self
                .writer
                .write_private_record(*opcode, data, Default::default()),
            _ => Ok(()),
        };
        result.map_err(|e| self.mcap_error(e))
    }

    /// Adds a channel of umbmark's; returns its id.
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema: &NewSchema,
        message_encoding: &str,
    ) -> Result<u16> {
        let schema_id = self
            .writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(|e| self.mcap_error(e))?;
        self.writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| self.mcap_error(e))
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
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_error(e))
    }

    /// Adds an attachment.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        self.writer
            .attach(&mcap::Attachment {
                log_time: log_time_ns,
                create_time: log_time_ns,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(|e| self.mcap_error(e))
    }

    /// Adds a metadata record.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<()> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: values,
            })
            .map_err(|e| self.mcap_error(e))
    }

    /// Finishes the file (summary, indexes) and renames it into place.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.writer.finish().map_err(|e| self.mcap_error(e))?;
        let Self { file, writer, .. } = self;
        let mut sink = writer.into_inner();
        sink.flush().map_err(|source| WriteError::Io {
            path: file.destination().to_path_buf(),
            source,
        })?;
        drop(sink);
        file.commit()
    }
}
