//! The simulator's recordings written as MCAP files that follow the input
//! contract: wheel encoders, ground truth and the metadata records.
//!
//! In: a [`Simulation`]. Out: an MCAP file, atomically.

use std::{
    collections::BTreeMap,
    io::BufWriter,
    path::{Path, PathBuf},
};

use foxglove::Encode;
use prost::Message;

use super::Simulation;
use crate::{
    config::{ROBOT_RECORD, TEST_RECORD, TRUTH_RECORD},
    input::{POSE_IN_FRAME_SCHEMA, WHEEL_ENCODERS_SCHEMA},
    output::{
        AtomicFile, Result, WriteError,
        encode::{WHEEL_ENCODERS_FDS, pose_in_frame, wheel_encoders},
        mcap_options,
    },
};

/// Topic of the simulator's wheel encoders.
pub const ENCODERS_TOPIC: &str = "/wheel_encoders";
/// Topic of the simulator's ground truth.
pub const GROUND_TRUTH_TOPIC: &str = "/ground_truth";
/// Frame of the simulator's ground truth.
pub const WORLD_FRAME: &str = "world";

fn log_time(time_ns: i64) -> u64 {
    u64::try_from(time_ns).unwrap_or(0)
}

impl Simulation {
    /// Writes the simulation as an MCAP recording that follows the input
    /// contract.
    pub fn write(&self, destination: &Path) -> Result<PathBuf> {
        write_simulation(self, destination)
    }
}

fn write_simulation(simulation: &Simulation, destination: &Path) -> Result<PathBuf> {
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
        let mut robot = simulation.robot.to_metadata();
        if !simulation.config.robot_id.is_empty() {
            robot.insert(
                crate::fleet::ROBOT_ID_KEY.to_string(),
                simulation.config.robot_id.clone(),
            );
        }
        writer
            .write_metadata(&metadata(ROBOT_RECORD, robot))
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
