//! Writes calibrated copies of recordings: every input record unchanged,
//! plus the odometry with nominal and corrected parameters, the laps scene,
//! the calibration message, metadata record and report attachment, all
//! interleaved in log-time order.
//!
//! In: a [`Calibration`] (or a correction from an earlier report) and the
//! input recordings. Out: `<name>.umbmark.mcap` files. It drives `input`
//! (records in), `output::odometry_stream` (dead reckoning
//! as the encoder messages stream past), `report` (renderings) and
//! [`mcap_copy`](super::mcap_copy) (records out).

use std::{
    collections::VecDeque,
    path::{Path, PathBuf},
};

use foxglove::messages::{PoseInFrame, SceneUpdate};
use mcap::records::Record;
use prost::Message;

use super::{
    OutputResult as Result,
    mcap_copy::{McapCopy, NewSchema},
    odometry_stream::{OdometryStreams, PoseWriter},
};
use crate::{
    calibrate::{Calibration, Lap, Recording, lap_ellipses, umbmark::Correction, world_paths},
    config::RobotParams,
    input::{self, DecodeOptions, SampleDecoder, SelectedChannel, clean::CleanOptions},
    math::Pose2,
    odometry::OdometryParams,
    report::foxglove as render,
    samples::Sample,
};

/// Topic of the odometry with the nominal parameters.
pub const RAW_ODOMETRY_TOPIC: &str = "/umbmark/odometry/raw";
/// Topic of the odometry with the corrected parameters.
pub const CORRECTED_ODOMETRY_TOPIC: &str = "/umbmark/odometry/corrected";
/// Topic of the nominal odometry as `nav_msgs/msg/Odometry`, for ROS 2 inputs.
pub const RAW_ROS2_ODOMETRY_TOPIC: &str = "/umbmark/odom_raw";
/// Topic of the corrected odometry as `nav_msgs/msg/Odometry`, for ROS 2 inputs.
pub const CORRECTED_ROS2_ODOMETRY_TOPIC: &str = "/umbmark/odom";

/// Topic of the laps scene.
pub const LAPS_TOPIC: &str = "/umbmark/laps";
/// Topic of the calibration message.
pub const CALIBRATION_TOPIC: &str = "/umbmark/calibration";
/// Name of the calibration metadata record.
pub const CALIBRATION_RECORD: &str = "umbmark.calibration";
/// Name of the report attachment.
pub const REPORT_ATTACHMENT: &str = "umbmark-report.json";

/// Options of the written copies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExportOptions {
    /// Highest rate of the odometry channels, Hz (integration uses every sample).
    pub odometry_hz: f64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self { odometry_hz: 100.0 }
    }
}

/// The output file of a recording: `<dir>/<input stem>.umbmark.mcap`.
pub fn output_path(dir: &Path, input: &Path) -> PathBuf {
    let stem = input::recording_stem(input);
    dir.join(format!("{stem}.umbmark.mcap"))
}

/// A message of a new channel waiting for its place in log-time order.
/// Rendered only when its time comes, so that the scenes of many laps are
/// not all held at once.
struct Pending<'a> {
    log_time_ns: u64,
    channel: usize,
    data: Box<dyn FnOnce() -> Result<Vec<u8>> + 'a>,
}

/// What a copy adds besides the odometry.
struct Additions<'a> {
    /// Extra channels: topic and schema.
    channels: Vec<(&'static str, NewSchema)>,
    /// Their messages, by log time.
    messages: Vec<Pending<'a>>,
    metadata: Option<(String, std::collections::BTreeMap<String, String>)>,
    attachment: Option<(String, Vec<u8>)>,
}

/// Where the copy's odometry comes from.
struct OdometrySource<'a> {
    encoders: &'a SelectedChannel,
    decode: DecodeOptions,
    frame_id: String,
    streams: OdometryStreams,
}

/// Copies `input` (whose header's profile is `profile`) to `destination`
/// with the odometry channels and `additions`.
fn copy_with_odometry(
    input: &Path,
    profile: &str,
    inputs: &[PathBuf],
    destination: &Path,
    source: OdometrySource<'_>,
    additions: Additions<'_>,
) -> Result<(PathBuf, input::Damage)> {
    let OdometrySource {
        encoders,
        decode,
        frame_id,
        mut streams,
    } = source;
    let mut out = McapCopy::create(destination, inputs, profile)?;
    let pose_schema = NewSchema::foxglove::<PoseInFrame>();
    let pose_channels = [
        out.add_channel(RAW_ODOMETRY_TOPIC, &pose_schema, "protobuf")?,
        out.add_channel(CORRECTED_ODOMETRY_TOPIC, &pose_schema, "protobuf")?,
    ];
    // ROS 2 tools see the odometry on standard topics too.
    let ros2_channels = if encoders.kind.is_ros2() {
        let schema = NewSchema::ros2_odometry();
        Some([
            out.add_channel(RAW_ROS2_ODOMETRY_TOPIC, &schema, "cdr")?,
            out.add_channel(CORRECTED_ROS2_ODOMETRY_TOPIC, &schema, "cdr")?,
        ])
    } else {
        None
    };
    let mut extra_channels = Vec::new();
    for (topic, schema) in &additions.channels {
        extra_channels.push(out.add_channel(topic, schema, "protobuf")?);
    }
    let mut pending: VecDeque<Pending<'_>> = {
        let mut messages = additions.messages;
        messages.sort_by_key(|m| m.log_time_ns);
        messages.into()
    };
    let mut decoder = SampleDecoder::new(input, decode);
    let mut wheel_samples = 0_u64;
    let mut skipped = None;
    let mut last_log_time = 0;
    let mut current_file = None;
    let mut encoder_channels = std::collections::BTreeSet::new();
    let mut poses_out = PoseWriter {
        frame_id,
        pose_channels,
        ros2_channels,
        source_log_times: VecDeque::new(),
        buffer: Vec::new(),
    };
    let damage = input::for_each_record(input, |file, record| -> Result<()> {
        if current_file != Some(file) {
            current_file = Some(file);
            out.start_file();
            encoder_channels.clear();
        }
        match &record {
            Record::Channel(channel) if channel.topic == encoders.topic => {
                encoder_channels.insert(channel.id);
            }
            Record::Message { header, .. } => {
                while pending
                    .front()
                    .is_some_and(|m| m.log_time_ns <= header.log_time)
                {
                    let m = pending.pop_front().expect("checked");
                    out.write(extra_channels[m.channel], m.log_time_ns, &(m.data)()?)?;
                }
                last_log_time = last_log_time.max(header.log_time);
            }
            _ => {}
        }
        out.copy(&record)?;
        let Record::Message { header, data } = &record else {
            return Ok(());
        };
        if !encoder_channels.contains(&header.channel_id) {
            return Ok(());
        }
        let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
        let sample = match decoder.decode_one(encoders, data, log_time_ns) {
            Ok(Some(Sample::Encoder(sample))) => sample,
            Ok(_) => return Ok(()),
            Err(reason) => {
                skipped.get_or_insert(reason);
                return Ok(());
            }
        };
        wheel_samples += 1;
        // The poses of a sample are logged when its message was.
        poses_out.source(sample.time_ns, header.log_time);
        for poses in streams.push(sample) {
            poses_out.write(&mut out, &poses, header.log_time)?;
        }
        Ok(())
    })?;
    if wheel_samples == 0 {
        // The copy is dropped unfinished: nothing is left at the destination.
        return Err(super::OutputError::NoWheelSamples {
            path: input.to_path_buf(),
            topic: encoders.topic.clone(),
            reason: skipped,
        });
    }
    for poses in streams.finish() {
        poses_out.write(&mut out, &poses, last_log_time)?;
    }
    for m in pending {
        out.write(extra_channels[m.channel], m.log_time_ns, &(m.data)()?)?;
    }
    if let Some((name, values)) = additions.metadata {
        out.metadata(&name, values)?;
    }
    if let Some((name, data)) = additions.attachment {
        out.attach(&name, "application/json", last_log_time, &data)?;
    }
    Ok((out.finish()?, damage))
}

fn encode(message: &impl Message) -> Vec<u8> {
    message.encode_to_vec()
}

fn log_time(time_ns: i64) -> u64 {
    u64::try_from(time_ns).unwrap_or(0)
}

/// Writes the calibrated copy of one recording of a calibration run.
pub fn write_calibrated(
    calibration: &Calibration,
    input: &Recording,
    destination: &Path,
    report_json: &str,
    all_inputs: &[PathBuf],
    options: ExportOptions,
) -> Result<PathBuf> {
    let laps: Vec<_> = calibration
        .laps
        .iter()
        .enumerate()
        .filter(|(_, lap)| lap.measured.source == input.input.path)
        .collect();
    let frame_id = input
        .stats
        .ground_truth_frame
        .clone()
        .unwrap_or_else(|| "world".to_string());
    let nominal = OdometryParams::nominal(&calibration.run.robot);
    let corrected = calibration.corrected_params();
    let start = laps.first().map_or(
        input.first_truth.unwrap_or_else(Pose2::identity),
        |(_, l)| l.measured.start_in_world,
    );
    // A stream in order needs no reorder window: its samples are written
    // right after their messages, in log-time order.
    let in_order = input.clean.reordered
        + input.clean.duplicates
        + input.clean.conflicting
        + input.clean.too_late
        == 0;
    let clean = CleanOptions {
        reorder_window_ns: if in_order {
            0
        } else {
            input.clean_options.reorder_window_ns
        },
        ..input.clean_options
    };
    let streams = OdometryStreams::new(
        clean,
        [nominal, corrected],
        start,
        laps.iter()
            .map(|(_, l)| (l.measured.window.start_time_ns, l.measured.start_in_world))
            .collect(),
        laps.iter()
            .map(|(_, l)| l.measured.window.end_time_ns)
            .collect(),
        options,
    );

    let messages = scene_messages(
        calibration,
        &laps,
        &frame_id,
        input.summary.start_time_ns.unwrap_or(0),
    );
    // What the input could not give is in the calibration's warnings already.
    copy_with_odometry(
        &input.input.path,
        &input.summary.profile,
        all_inputs,
        destination,
        OdometrySource {
            encoders: &input.selection.encoders,
            decode: input
                .robot
                .decode_options(input.selection.tf_frames.as_ref()),
            frame_id,
            streams,
        },
        Additions {
            channels: vec![
                (LAPS_TOPIC, NewSchema::foxglove::<SceneUpdate>()),
                (CALIBRATION_TOPIC, NewSchema::calibration()),
            ],
            messages,
            metadata: Some((
                CALIBRATION_RECORD.to_string(),
                render::calibration_metadata(calibration),
            )),
            attachment: Some((
                REPORT_ATTACHMENT.to_string(),
                report_json.as_bytes().to_vec(),
            )),
        },
    )
    .map(|(path, _)| path)
}

/// The messages of the laps scene (each lap at its end, the centres of
/// gravity after the last) and the calibration message (at `first_time`,
/// the recording's start), for the copy holding `laps` (numbered in the
/// run).
fn scene_messages<'a>(
    calibration: &'a Calibration,
    laps: &[(usize, &'a Lap)],
    frame_id: &str,
    first_time: u64,
) -> Vec<Pending<'a>> {
    let noise = calibration
        .umbmark
        .as_ref()
        .ok()
        .and_then(|u| u.wheel_noise.as_ref())
        .map(|fit| fit.noise);
    let mut messages: Vec<Pending<'_>> = Vec::new();
    for &(index, lap) in laps {
        let frame_id = frame_id.to_string();
        messages.push(Pending {
            log_time_ns: log_time(lap.measured.window.end_time_ns),
            channel: 0,
            data: Box::new(move || {
                let [truth, raw, corrected_path] = world_paths(lap);
                let ellipses = noise.map_or_else(Vec::new, |noise| lap_ellipses(lap, noise));
                Ok(encode(&render::lap_entity(
                    index + 1,
                    lap,
                    [&truth, &raw, &corrected_path],
                    &ellipses,
                    &frame_id,
                )))
            }),
        });
    }
    let lap_refs: Vec<_> = laps.iter().map(|(_, l)| *l).collect();
    let last_end = lap_refs.last().map_or(0, |l| l.measured.window.end_time_ns);
    if let Ok(umbmark) = &calibration.umbmark {
        let centres = encode(&render::centres_entity(
            umbmark, &lap_refs, frame_id, last_end,
        ));
        messages.push(Pending {
            log_time_ns: log_time(last_end),
            channel: 0,
            data: Box::new(move || Ok(centres)),
        });
    }
    let message = encode(&render::calibration_message(
        calibration,
        i64::try_from(first_time).unwrap_or(0),
    ));
    messages.push(Pending {
        log_time_ns: first_time,
        channel: 1,
        data: Box::new(move || Ok(message)),
    });
    messages
}

/// Writes a copy of `input` with the odometry of `robot` before and after
/// `correction` (`umbmark correct`). The odometry starts at the first
/// ground-truth pose when the recording has one, else at the origin of
/// A corrected copy written, with what the reader should know.
#[derive(Debug)]
pub struct CorrectedCopy {
    /// The copy.
    pub path: PathBuf,
    /// What a damaged input could not give.
    pub damage: input::Damage,
    /// Warnings (a robot other than the calibration's).
    pub warnings: Vec<String>,
}

/// What `correct` applies, and to which robot.
#[derive(Debug, Clone, Copy)]
pub struct CorrectionToApply<'a> {
    /// The robot the calibration was made for.
    pub robot: &'a RobotParams,
    /// The correction.
    pub correction: &'a Correction,
}

/// Writes a copy of `input` with the nominal and corrected odometry,
/// the wheel source chosen as `calibrate` chooses it (`select`, the
/// recording's parameters and `robot_file`). Refused when the wheels give no
/// sample; warns when the recording's robot is not the calibration's.
pub fn write_corrected(
    input: &Path,
    apply: CorrectionToApply<'_>,
    select: &input::SelectOptions,
    robot_file: Option<&Path>,
    destination: &Path,
    all_inputs: &[PathBuf],
    options: ExportOptions,
) -> Result<CorrectedCopy> {
    let summary = input::quick_summary(input)?;
    // The recording's parameters over the calibration's: a ROS 2 bag
    // without its own takes the calibration's robot.
    let mut raw = crate::config::RawParams::default();
    raw.add_metadata(
        PathBuf::from("the calibration's robot"),
        &apply.robot.to_metadata(),
    );
    let own = crate::calibrate::raw_params(&summary, robot_file)?;
    raw.extend(&own);
    let select = raw.select_options(select);
    let candidates = input::Candidates::of(&summary, &select)?;
    let encoders = candidates.choose(input::Role::WheelEncoder)?;
    let robot = crate::calibrate::resolve_params(&raw, encoders.kind)?;
    let mut warnings = Vec::new();
    let differs = |a: f64, b: f64| (a - b).abs() > 1e-9 * a.abs().max(b.abs());
    if differs(robot.wheelbase_m, apply.robot.wheelbase_m)
        || differs(robot.wheel_diameter_m, apply.robot.wheel_diameter_m)
    {
        warnings.push(format!(
            "{}: the calibration was made for a robot of wheelbase {} m and wheel diameter {} m; this recording's is {} m and {} m; its correction is applied as it was made (wheelbase {:.6} m, c_l {:.6}, c_r {:.6})",
            input.display(),
            apply.robot.wheelbase_m,
            apply.robot.wheel_diameter_m,
            robot.wheelbase_m,
            robot.wheel_diameter_m,
            apply.correction.wheelbase_m,
            apply.correction.c_l,
            apply.correction.c_r,
        ));
    }
    let selection = candidates.selection().ok();
    let decode = robot.decode_options(selection.as_ref().and_then(|s| s.tf_frames.as_ref()));
    let (start, frame_id) = match &selection {
        Some(selection) => first_pose(&summary, selection, &decode)?,
        None => (Pose2::identity(), "odom".to_string()),
    };
    let nominal = OdometryParams::nominal(&robot);
    let corrected = OdometryParams::corrected(
        &robot,
        apply.correction.c_l,
        apply.correction.c_r,
        apply.correction.wheelbase_m,
    );
    let (path, damage) = copy_with_odometry(
        input,
        &summary.profile,
        all_inputs,
        destination,
        OdometrySource {
            encoders: &encoders,
            decode,
            frame_id,
            streams: OdometryStreams::new(
                CleanOptions::new(
                    nominal.left_m_per_tick.max(nominal.right_m_per_tick),
                    robot.counter_bits,
                ),
                [nominal, corrected],
                start,
                Vec::new(),
                Vec::new(),
                options,
            ),
        },
        Additions {
            channels: Vec::new(),
            messages: Vec::new(),
            metadata: None,
            attachment: None,
        },
    )?;
    Ok(CorrectedCopy {
        path,
        damage,
        warnings,
    })
}

/// The first ground-truth pose of a recording and its frame: reading stops
/// there.
fn first_pose(
    summary: &input::RecordingSummary,
    selection: &input::Selection,
    decode: &DecodeOptions,
) -> Result<(Pose2, String)> {
    let mut first = None;
    let stats = input::read_samples_until(summary, selection, decode, |sample| {
        if let Sample::Pose(pose) = sample {
            first = Some(pose.pose_in_world);
        }
        first.is_none()
    })?;
    Ok((
        first.unwrap_or_else(Pose2::identity),
        stats
            .ground_truth_frame
            .unwrap_or_else(|| "world".to_string()),
    ))
}
