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
