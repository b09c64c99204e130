//! Stage `write`: files out. MCAP recordings (the simulator's; later the
//! calibrated copies of the inputs) and report files, each written to a
//! temporary file beside its destination and renamed into place only when
//! complete, so no partial output ever carries the final name.
//!
//! In: samples, parameters, rendered report bytes. Out: files.

use std::{
    collections::BTreeMap,
    fs,
    io::{BufWriter, Write},
    path::{Path, PathBuf},
};

use foxglove::Encode;
use prost::Message;

use crate::{
    config::{ROBOT_RECORD, TEST_RECORD, TRUTH_RECORD},
    math::{heading_rad, quaternion_from_yaw},
    proto,
    read::{POSE_IN_FRAME_SCHEMA, WHEEL_ENCODERS_SCHEMA},
    samples::{EncoderSample, PoseSample},
    simulate::Simulation,
};

/// Topic of the simulator's wheel encoders.
pub const ENCODERS_TOPIC: &str = "/wheel_encoders";
/// Topic of the simulator's ground truth.
pub const GROUND_TRUTH_TOPIC: &str = "/ground_truth";
/// Frame of the simulator's ground truth.
pub const WORLD_FRAME: &str = "world";

/// Self-contained FileDescriptorSet of `umbmark.WheelEncoders`.
pub const WHEEL_ENCODERS_FDS: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/umbmark_WheelEncoders.fds"));

/// What can go wrong while writing.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file or folder could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("cannot write MCAP {path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        source: mcap::McapError,
    },
    /// The output would overwrite an input.
    #[error("refusing to write {path}: it is one of the inputs")]
    WouldOverwriteInput {
        /// The file.
        path: PathBuf,
    },
}

/// What can stop the outputs of a run.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An input recording could not be read again for its copy.
    #[error(transparent)]
    Read(#[from] crate::read::ReadError),
    /// A lap's samples could not be read back.
    #[error(transparent)]
    Calibrate(#[from] crate::calibrate::CalibrateError),
    /// A figure could not be drawn.
    #[error("cannot draw {figure}: {reason}")]
    Render {
        /// The figure.
        figure: String,
        /// What the plotting library said.
        reason: String,
    },
}

/// The result of writing a run's outputs.
pub type OutputResult<T> = std::result::Result<T, OutputError>;

/// `pub type Result` of the write stage.
pub type Result<T> = std::result::Result<T, WriteError>;

/// A file being written: a temporary file in the destination's folder,
/// renamed to the destination by [`AtomicFile::commit`] and deleted if
/// dropped before.
pub struct AtomicFile {
    destination: PathBuf,
    temp: tempfile::NamedTempFile,
}

impl AtomicFile {
    /// Starts writing `destination`, creating its folder if needed.
    pub fn create(destination: &Path) -> Result<Self> {
        let io = |source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        };
        let folder = destination
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(folder).map_err(io)?;
        let name = destination
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".partial");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(fs::Permissions::from_mode(0o644));
        }
        let temp = builder.tempfile_in(folder).map_err(io)?;
        Ok(Self {
            destination: destination.to_path_buf(),
            temp,
        })
    }

    /// The file to write into.
    pub fn file(&mut self) -> &mut fs::File {
        self.temp.as_file_mut()
    }

    /// The final path.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Flushes the file to disk and renames it into place.
    pub fn commit(self) -> Result<PathBuf> {
        let io = |source| WriteError::Io {
            path: self.destination.clone(),
            source,
        };
        self.temp.as_file().sync_all().map_err(io)?;
        let destination = self.destination.clone();
        self.temp
            .persist(&destination)
            .map_err(|e| WriteError::Io {
                path: destination.clone(),
                source: e.error,
            })?;
        Ok(destination)
    }
}

/// Writes `bytes` to `destination` atomically.
pub fn write_file(destination: &Path, bytes: &[u8]) -> Result<PathBuf> {
    let mut file = AtomicFile::create(destination)?;
    file.file()
        .write_all(bytes)
        .map_err(|source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        })?;
    file.commit()
}

/// Refuses an output path that is one of the inputs (also through links).
pub fn refuse_input(output: &Path, inputs: &[PathBuf]) -> Result<()> {
    let canonical = |p: &Path| fs::canonicalize(p).ok();
    let out = canonical(output);
    for input in inputs {
        if input == output || (out.is_some() && canonical(input) == out) {
            return Err(WriteError::WouldOverwriteInput {
                path: output.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// The options of every MCAP file umbmark writes: chunked, zstd, full
/// summary and indexes, single-threaded compression (byte-identical output).
pub fn mcap_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("umbmark/", env!("CARGO_PKG_VERSION")))
}

/// Nanoseconds since the epoch as a protobuf timestamp.
pub fn timestamp(time_ns: i64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: time_ns.div_euclid(1_000_000_000),
        nanos: time_ns.rem_euclid(1_000_000_000) as i32,
    }
}

/// Nanoseconds since the epoch as a Foxglove timestamp (saturating).
pub fn foxglove_timestamp(time_ns: i64) -> foxglove::messages::Timestamp {
    let sec = time_ns
        .div_euclid(1_000_000_000)
        .clamp(0, i64::from(u32::MAX)) as u32;
    foxglove::messages::Timestamp::new(sec, time_ns.rem_euclid(1_000_000_000) as u32)
}

/// A ground-truth sample as a `foxglove.PoseInFrame`.
pub fn pose_in_frame(sample: &PoseSample, frame_id: &str) -> foxglove::messages::PoseInFrame {
    let [x, y, z, w] = quaternion_from_yaw(heading_rad(&sample.pose_in_world));
    foxglove::messages::PoseInFrame {
        timestamp: Some(foxglove_timestamp(sample.time_ns)),
        frame_id: frame_id.to_string(),
        pose: Some(foxglove::messages::Pose {
            position: Some(foxglove::messages::Vector3 {
                x: sample.pose_in_world.translation.x,
                y: sample.pose_in_world.translation.y,
                z: 0.0,
            }),
            orientation: Some(foxglove::messages::Quaternion { x, y, z, w }),
        }),
    }
}

/// A pose as a CDR-encoded `nav_msgs/msg/Odometry` (pose only, zero
/// covariance and twist), child frame `base_link`.
pub fn ros2_odometry(sample: &PoseSample, frame_id: &str) -> Vec<u8> {
    use crate::read::ros2;
    let [x, y, z, w] = quaternion_from_yaw(heading_rad(&sample.pose_in_world));
    let message = ros2::Odometry {
        header: ros2::Header {
            stamp: ros2::Time::from_ns(sample.time_ns),
            frame_id: frame_id.to_string(),
        },
        child_frame_id: "base_link".to_string(),
        pose: ros2::PoseWithCovariance {
            pose: ros2::Pose {
                position: ros2::Vector3 {
                    x: sample.pose_in_world.translation.x,
                    y: sample.pose_in_world.translation.y,
                    z: 0.0,
                },
                orientation: ros2::Quaternion { x, y, z, w },
            },
            covariance: [[0.0; 6]; 6],
        },
        twist: ros2::TwistWithCovariance {
            twist: ros2::Twist::default(),
            covariance: [[0.0; 6]; 6],
        },
    };
    cdr::serialize::<_, _, cdr::CdrLe>(&message, cdr::Infinite)
        .expect("CDR serialises plain structs")
}

/// An encoder sample as a `umbmark.WheelEncoders`.
pub fn wheel_encoders(sample: &EncoderSample) -> proto::WheelEncoders {
    proto::WheelEncoders {
        timestamp: Some(timestamp(sample.time_ns)),
        left_ticks: sample.left_ticks,
        right_ticks: sample.right_ticks,
    }
}

fn log_time(time_ns: i64) -> u64 {
    u64::try_from(time_ns).unwrap_or(0)
}

/// Writes a simulation as an MCAP recording that follows the input contract.
pub fn write_simulation(simulation: &Simulation, destination: &Path) -> Result<PathBuf> {
    let mut file = AtomicFile::create(destination)?;
    let mcap_error = |source| WriteError::Mcap {
        path: destination.to_path_buf(),
        source,
    };
    {
        let sink = BufWriter::new(file.file());
        let mut writer = mcap_options().create(sink).map_err(mcap_error)?;
        let metadata = |name: &str, values: BTreeMap<String, String>| mcap::records::Metadata {
            name: name.to_string(),
            metadata: values,
        };
        writer
            .write_metadata(&metadata(ROBOT_RECORD, simulation.robot.to_metadata()))
            .map_err(mcap_error)?;
        writer
            .write_metadata(&metadata(TRUTH_RECORD, truth_metadata(simulation)))
            .map_err(mcap_error)?;
        let bumps = simulation.truth.laps.iter().any(|l| l.bumps);
        writer
            .write_metadata(&metadata(
                TEST_RECORD,
                BTreeMap::from([
                    (
                        "bumps".to_string(),
                        if bumps { "10" } else { "0" }.to_string(),
                    ),
                    ("laps".to_string(), simulation.config.laps.clone()),
                ]),
            ))
            .map_err(mcap_error)?;

        let encoder_schema = writer
            .add_schema(WHEEL_ENCODERS_SCHEMA, "protobuf", WHEEL_ENCODERS_FDS)
            .map_err(mcap_error)?;
        let encoder_channel = writer
            .add_channel(encoder_schema, ENCODERS_TOPIC, "protobuf", &BTreeMap::new())
            .map_err(mcap_error)?;
        let pose_schema_info = foxglove::messages::PoseInFrame::get_schema()
            .expect("foxglove types carry their schema");
        debug_assert_eq!(pose_schema_info.name, POSE_IN_FRAME_SCHEMA);
        let pose_schema = writer
            .add_schema(
                &pose_schema_info.name,
                &pose_schema_info.encoding,
                &pose_schema_info.data,
            )
            .map_err(mcap_error)?;
        let pose_channel = writer
            .add_channel(
                pose_schema,
                GROUND_TRUTH_TOPIC,
                "protobuf",
                &BTreeMap::new(),
            )
            .map_err(mcap_error)?;

        let mut buffer = Vec::new();
        let (mut i, mut j) = (0, 0);
        let (encoders, poses) = (&simulation.encoders, &simulation.ground_truth);
        while i < encoders.len() || j < poses.len() {
            buffer.clear();
            let take_encoder =
                j >= poses.len() || (i < encoders.len() && encoders[i].time_ns <= poses[j].time_ns);
            let (channel_id, sequence, time_ns) = if take_encoder {
                Message::encode(&wheel_encoders(&encoders[i]), &mut buffer)
                    .expect("a Vec grows as needed");
                i += 1;
                (encoder_channel, i, encoders[i - 1].time_ns)
            } else {
                Message::encode(&pose_in_frame(&poses[j], WORLD_FRAME), &mut buffer)
                    .expect("a Vec grows as needed");
                j += 1;
                (pose_channel, j, poses[j - 1].time_ns)
            };
            writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id,
                        sequence: sequence as u32,
                        log_time: log_time(time_ns),
                        publish_time: log_time(time_ns),
                    },
                    &buffer,
                )
                .map_err(mcap_error)?;
        }
        writer.finish().map_err(mcap_error)?;
    }
    file.commit()
}

/// The `umbmark.truth` record of a simulation.
pub fn truth_metadata(simulation: &Simulation) -> BTreeMap<String, String> {
    let t = &simulation.truth;
    BTreeMap::from([
        ("e_d".to_string(), t.e_d.to_string()),
        ("e_b".to_string(), t.e_b.to_string()),
        ("e_s".to_string(), t.e_s.to_string()),
        (
            "left_wheel_diameter_m".to_string(),
            t.left_wheel_diameter_m.to_string(),
        ),
        (
            "right_wheel_diameter_m".to_string(),
            t.right_wheel_diameter_m.to_string(),
        ),
        ("wheelbase_m".to_string(), t.wheelbase_m.to_string()),
        ("seed".to_string(), t.seed.to_string()),
    ])
}

/// Self-contained FileDescriptorSet of `umbmark.Calibration`.
pub const CALIBRATION_FDS: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/umbmark_Calibration.fds"));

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
            data: crate::read::ros2::ODOMETRY_DEFINITION.as_bytes().to_vec(),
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
    /// Starts a copy at `destination`, refusing a path equal to one of `inputs`.
    pub fn create(destination: &Path, inputs: &[PathBuf]) -> Result<Self> {
        refuse_input(destination, inputs)?;
        let mut file = AtomicFile::create(destination)?;
        let handle = file.file().try_clone().map_err(|source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        })?;
        let writer = mcap_options()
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
