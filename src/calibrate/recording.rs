//! Stage `recording`: one recording streamed once. Its encoder samples are
//! cleaned and segmented into laps as they pass; each lap is measured
//! against the ground truth held around it (or, for returns measured by
//! hand, later by the returns file), and its samples are kept on disk for
//! the later stages.
//!
//! In: an [`Input`] and the [`CalibrateOptions`]. Out: a [`Recording`]: its
//! robot parameters, channels and counts, its [`MeasuredLap`]s and its
//! skipped stretches.

use std::{
    path::{Path, PathBuf},
    sync::Arc,
};

use super::{
    CalibrateError, CalibrateOptions, Result,
    drive::{DriveData, DriveOptions},
    spill::{Spill, Spilled},
    truth::{GroundTruthTrack, RestSide},
};
use crate::{
    calibrate::umbmark::{ReturnError, return_error},
    config::{self, RawParams, RobotParams},
    diagnostics::SkipReason,
    input::clean::{CleanOptions, CleanStats, EncoderCleaner},
    input::{self, ChannelKind, SampleStats, Selection},
    laps::{Found, LapOptions, LapWindow, Segmenter, Skipped},
    math::Pose2,
    odometry::{OdometryParams, integrate},
    samples::{EncoderSample, PoseSample, Sample},
};

/// One recording of a run.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// Its laps are bump runs (extended UMBmark), from `--bumps`.
    pub bumps: bool,
}

/// A skipped stretch and the recording it is in.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedStretch {
    /// The recording.
    pub input: PathBuf,
    /// The stretch.
    pub stretch: Skipped,
}

/// A lap of one recording, measured against the ground truth: what the
/// later stages start from. Its samples are kept on disk.
#[derive(Debug, Clone)]
pub struct MeasuredLap {
    /// The recording it came from.
    pub source: PathBuf,
    /// Whether it is a bump run.
    pub bumps: bool,
    /// Where and how the lap was found (without its samples).
    pub window: LapWindow,
    /// Ground truth at the lap's start, world frame.
    pub start_in_world: Pose2,
    /// Ground truth at the lap's end, world frame.
    pub end_in_world: Pose2,
    /// Ground truth at the end in the lap-start frame (`absolute`).
    pub absolute_in_lap: Pose2,
    /// Return error with the nominal parameters.
    pub error: ReturnError,
    /// The lap's encoder samples and ground truth, kept on disk.
    pub data: Spilled,
}

impl MeasuredLap {
    /// The lap's encoder samples, from its start to its end.
    pub fn encoders(&self) -> Result<Vec<EncoderSample>> {
        self.data.encoders().map_err(CalibrateError::Spill)
    }

    /// The ground-truth samples from the lap's start to its end.
    pub fn truth_path(&self) -> Result<Vec<PoseSample>> {
        self.data.truth().map_err(CalibrateError::Spill)
    }
}

impl AsRef<MeasuredLap> for MeasuredLap {
    fn as_ref(&self) -> &MeasuredLap {
        self
    }
}

/// What reading one recording gave.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The recording.
    pub input: Input,
    /// Its parameters.
    pub robot: RobotParams,
    /// What the recording holds.
    pub summary: input::RecordingSummary,
    /// The channels used.
    pub selection: Selection,
    /// Counts from reading.
    pub stats: SampleStats,
    /// How the encoder stream was cleaned.
    pub clean_options: CleanOptions,
    /// How its laps were found.
    pub lap_options: LapOptions,
    /// What cleaning the encoder stream dropped or flagged.
    pub clean: CleanStats,
    /// Ground-truth samples dropped for repeating another's time.
    pub truth_duplicates: u64,
    /// Lengths of legs that were not about L (to tell a wrong L).
    pub rejected_legs_m: Vec<f64>,
    /// Laps found, by start time.
    pub laps: Vec<MeasuredLap>,
    /// Stretches skipped, by start time.
    pub skipped: Vec<Skipped>,
    /// The whole drive (cleaned encoder samples and ground truth) for the
    /// drive-wide calibration; empty for bump runs. Taken out by
    /// [`super::combine`].
    pub drive: DriveData,
    /// The first ground-truth pose (world frame), where the odometry written
    /// back starts when there is no lap.
    pub first_truth: Option<Pose2>,
    /// How the drive-wide calibration is to cut and judge the drive.
    pub drive_options: DriveOptions,
}

/// The parameters of one recording as given: its `umbmark.robot` record,
/// overridden by the robot file.
pub fn raw_params(
    summary: &input::RecordingSummary,
    robot_file: Option<&Path>,
) -> Result<RawParams> {
    let mut raw = RawParams::default();
    if let Some(values) = summary.metadata_record(config::ROBOT_RECORD) {
        raw.add_metadata(summary.path.clone(), values);
    }
    if let Some(path) = robot_file {
        let text = input::read_text(path).map_err(|source| CalibrateError::RobotFile {
            path: path.to_path_buf(),
            source,
        })?;
        raw.add_toml(path.to_path_buf(), &text)?;
    }
    Ok(raw)
}

/// Validates the parameters of a recording whose wheel source is
/// `encoders`: counts per revolution are the encoders' own, or, for wheel
/// angles (joint states, a controller's odometry), [`input::JOINT_TICKS_PER_REV`].
pub fn resolve_params(raw: &RawParams, encoders: ChannelKind) -> Result<RobotParams> {
    let angles = (encoders != ChannelKind::WheelEncoders).then_some(input::JOINT_TICKS_PER_REV);
    Ok(raw.resolve(angles)?)
}

/// The recording's channels and parameters: the selection is made with the
/// frames and joints the parameters name.
pub fn select(
    summary: &input::RecordingSummary,
    select: &input::SelectOptions,
    robot_file: Option<&Path>,
) -> Result<(Selection, RobotParams)> {
    let raw = raw_params(summary, robot_file)?;
    let selection = input::select_channels(summary, &raw.select_options(select))?;
    let robot = resolve_params(&raw, selection.encoders.kind)?;
    Ok((selection, robot))
}

/// Whether a recording's `umbmark.test` record says it is a bump run.
fn is_bump_recording(summary: &input::RecordingSummary) -> bool {
    summary
        .metadata_record(config::TEST_RECORD)
        .and_then(|values| values.get("bumps"))
        .and_then(|bumps| bumps.trim().parse::<f64>().ok())
        .is_some_and(|bumps| bumps > 0.0)
}

/// Reads one recording: finds its laps and measures their return errors
/// against the ground truth, streaming.
pub fn read(input: &Input, options: &CalibrateOptions) -> Result<Recording> {
    let summary = input::quick_summary(&input.path)?;
    let (selection, robot) = select(&summary, &options.select, options.robot_file.as_deref())?;
    let bumps = input.bumps || is_bump_recording(&summary);
    let nominal = OdometryParams::nominal(&robot);
    let mut laps = LapAssembler {
        source: &input.path,
        without_truth: selection.ground_truth.is_none(),
        spill: Spill::new().map_err(CalibrateError::Spill)?,
        bumps,
        nominal,
        segmenter: Segmenter::new(nominal, robot.square_side_m, options.laps),
        truth: GroundTruthTrack::new((options.max_ground_truth_gap_s * 1e9) as i64),
        pending: Vec::new(),
        laps: Vec::new(),
        skipped: Vec::new(),
    };
    let clean_options = clean_options(&robot, options);
    let mut cleaner = EncoderCleaner::new(clean_options);
    let decode = robot.decode_options(selection.tf_frames.as_ref());
    let mut drive = DriveData::default();
    let mut first_truth = None;
    let mut stats = input::read_samples(&summary, &selection, &decode, |sample| match sample {
        Sample::Pose(pose) => {
            first_truth.get_or_insert(pose.pose_in_world);
            if !bumps {
                drive.push_truth(pose);
            }
            laps.truth.push(pose);
        }
        Sample::Encoder(encoder) => {
            for sample in cleaner.push(encoder) {
                if !bumps {
                    drive.push_encoder(sample);
                }
                laps.push(sample);
            }
        }
    })?;
    stats.fetched = input::remote::fetched(&input.path);
    if let Some(f) = stats.fetched {
        log::info!(
            "{}: fetched {} of {} bytes ({:.1}%)",
            input.path.display(),
            f.fetched_bytes,
            f.size_bytes,
            100.0 * f.fetched_bytes as f64 / f.size_bytes.max(1) as f64
        );
    }
    let (rest, clean) = cleaner.finish();
    for sample in rest {
        if !bumps {
            drive.push_encoder(sample);
        }
        laps.push(sample);
    }
    drive.settle();
    let (laps, skipped, rejected_legs_m, truth_duplicates) = laps.finish();
    if options.strict {
        let damage = input::Damage {
            cut: stats.cut.clone(),
            corrupt_chunks: stats.corrupt_chunks.clone(),
        };
        if !damage.is_empty() {
            return Err(CalibrateError::Damaged {
                path: input.path.clone(),
                problems: damage.describe(),
            });
        }
    }
    log::debug!(
        "{}: encoders {} ({:?}, {} messages), ground truth {:?} ({:?}, {} messages); {} laps, {} skipped",
        input.path.display(),
        selection.encoders.topic,
        selection.encoders.kind,
        stats.encoder_messages,
        selection.ground_truth.as_ref().map(|c| c.topic.as_str()),
        selection.ground_truth.as_ref().map(|c| c.kind),
        stats.pose_messages,
        laps.len(),
        skipped.len(),
    );
    Ok(Recording {
        input: input.clone(),
        robot,
        summary,
        selection,
        stats,
        clean_options,
        lap_options: options.laps,
        clean,
        truth_duplicates,
        laps,
        skipped,
        rejected_legs_m,
        drive,
        first_truth,
        drive_options: DriveOptions {
            max_gap_ns: (options.max_ground_truth_gap_s * 1e9) as i64,
            ..DriveOptions::default()
        },
    })
}

/// How the encoder stream of a robot is cleaned.
pub fn clean_options(robot: &RobotParams, options: &CalibrateOptions) -> CleanOptions {
    let nominal = OdometryParams::nominal(robot);
    CleanOptions {
        reorder_window_ns: (options.reorder_window_s * 1e9) as i64,
        max_wheel_speed_mps: options.max_wheel_speed_mps,
        ..CleanOptions::new(
            nominal.left_m_per_tick.max(nominal.right_m_per_tick),
            robot.counter_bits,
        )
    }
}

/// Finds the laps of one recording as its samples stream past, and
/// measures each against the ground truth held around it.
struct LapAssembler<'a> {
    source: &'a Path,
    /// The returns are measured by hand: a lap is kept as soon as it is
    /// found, at the origin of its lap-start frame.
    without_truth: bool,
    spill: Arc<Spill>,
    bumps: bool,
    nominal: OdometryParams,
    segmenter: Segmenter,
    truth: GroundTruthTrack,
    /// Laps found, waiting for the ground truth after their end.
    pending: Vec<LapWindow>,
    laps: Vec<MeasuredLap>,
    skipped: Vec<Skipped>,
}

impl LapAssembler<'_> {
    fn push(&mut self, sample: EncoderSample) {
        self.segmenter.push(sample);
        for found in self.segmenter.drain() {
            match found {
                Found::Lap(window) => self.pending.push(window),
                Found::Skipped(stretch) => self.skipped.push(stretch),
            }
        }
        if !self.pending.is_empty() {
            let latest = self.truth.latest_ns().unwrap_or(i64::MIN);
            let (ready, waiting): (Vec<_>, Vec<_>) = self
                .pending
                .drain(..)
                .partition(|w| self.without_truth || latest > w.rest_after_ns);
            self.pending = waiting;
            for window in ready {
                self.measure(window);
            }
        }
        let keep_from = self
            .pending
            .iter()
            .map(|w| w.rest_before_ns)
            .chain(self.segmenter.earliest_pending_ns())
            .min()
            .unwrap_or(sample.time_ns);
        self.truth.forget_before(keep_from);
    }

    fn measure(&mut self, window: LapWindow) {
        if self.without_truth {
            match keep_lap(self.source, self.bumps, window, self.nominal, &self.spill) {
                Ok(lap) => self.laps.push(lap),
                Err(stretch) => self.skipped.push(stretch),
            }
            return;
        }
        match measure_lap(
            self.source,
            self.bumps,
            window,
            &self.truth,
            self.nominal,
            &self.spill,
        ) {
            Ok(lap) => self.laps.push(lap),
            Err(stretch) => self.skipped.push(stretch),
        }
    }

    /// The laps and skipped stretches by start time, the legs rejected as
    /// not about L, and the ground-truth duplicates dropped.
    fn finish(mut self) -> (Vec<MeasuredLap>, Vec<Skipped>, Vec<f64>, u64) {
        let rejected_legs_m = self.segmenter.rejected_legs_m().to_vec();
        let segmenter = std::mem::replace(
            &mut self.segmenter,
            Segmenter::new(self.nominal, None, LapOptions::default()),
        );
        for found in segmenter.finish() {
            match found {
                Found::Lap(window) => self.pending.push(window),
                Found::Skipped(stretch) => self.skipped.push(stretch),
            }
        }
        for window in std::mem::take(&mut self.pending) {
            self.measure(window);
        }
        self.laps.sort_by_key(|l| l.window.start_time_ns);
        self.skipped.sort_by_key(|s| s.start_time_ns);
        (
            self.laps,
            self.skipped,
            rejected_legs_m,
            self.truth.duplicates(),
        )
    }
}

/// A lap of a run whose returns were measured by hand: it starts at the
/// origin of its lap-start frame, and until the returns file says where it
/// stopped ([`super::returns::MeasuredReturns::apply`]) it is taken to have
/// returned there.
fn keep_lap(
    source: &Path,
    bumps: bool,
    mut window: LapWindow,
    nominal: OdometryParams,
    spill: &Arc<Spill>,
) -> std::result::Result<MeasuredLap, Skipped> {
    let (calculated, turn) = integrate(nominal, &window.encoders);
    let data = spill.put(&window.encoders, &[]).map_err(|e| Skipped {
        start_time_ns: window.start_time_ns,
        end_time_ns: window.end_time_ns,
        reason: SkipReason::NotKept {
            direction: window.direction,
            error: e.to_string(),
        },
    })?;
    window.encoders = Vec::new();
    Ok(MeasuredLap {
        source: source.to_path_buf(),
        bumps,
        window,
        start_in_world: Pose2::identity(),
        end_in_world: Pose2::identity(),
        absolute_in_lap: Pose2::identity(),
        error: return_error(&Pose2::identity(), &calculated, turn),
        data,
    })
}

fn measure_lap(
    source: &Path,
    bumps: bool,
    window: LapWindow,
    truth: &GroundTruthTrack,
    nominal: OdometryParams,
    spill: &Arc<Spill>,
) -> std::result::Result<MeasuredLap, Skipped> {
    let direction = window.direction;
    let skip = |reason: SkipReason| Skipped {
        start_time_ns: window.start_time_ns,
        end_time_ns: window.end_time_ns,
        reason,
    };
    let no_truth = |at_end: bool| {
        move |gap| {
            skip(SkipReason::NoTruth {
                direction,
                at_end,
                gap,
            })
        }
    };
    let start_in_world = truth
        .rest_pose(
            window.rest_before_ns,
            window.start_time_ns,
            RestSide::Before,
        )
        .map_err(no_truth(false))?;
    let end_in_world = truth
        .rest_pose(window.end_time_ns, window.rest_after_ns, RestSide::After)
        .map_err(no_truth(true))?;
    let absolute_in_lap = start_in_world.inverse() * end_in_world;
    // Ground truth that stands still while the encoders drive a square is
    // the wrong channel, or a tracker that lost the robot.
    let mean_leg_m = window.legs_m.iter().sum::<f64>() / 4.0;
    let moved_m = truth
        .between(window.start_time_ns, window.end_time_ns)
        .map(|s| (s.pose_in_world.translation.vector - start_in_world.translation.vector).norm())
        .fold(0.0, f64::max);
    if moved_m < 0.1 * mean_leg_m {
        return Err(skip(SkipReason::TruthStill {
            direction,
            moved_m,
            leg_m: mean_leg_m,
        }));
    }
    let (calculated, turn) = integrate(nominal, &window.encoders);
    let error = return_error(&absolute_in_lap, &calculated, turn);
    // The path the exact fit follows: the poses measured at once where
    // there are such (a TF chain's poses between its slow link's samples
    // are interpolated, not measured).
    let measured: Vec<PoseSample> = truth
        .between(window.start_time_ns, window.end_time_ns)
        .filter(|s| s.measured_ns == [s.time_ns; 2])
        .copied()
        .collect();
    let truth_path: Vec<PoseSample> = if measured.len() >= 2 {
        measured
    } else {
        truth
            .between(window.start_time_ns, window.end_time_ns)
            .copied()
            .collect()
    };
    let data = spill.put(&window.encoders, &truth_path).map_err(|e| {
        skip(SkipReason::NotKept {
            direction,
            error: e.to_string(),
        })
    })?;
    let mut window = window;
    window.encoders = Vec::new();
    Ok(MeasuredLap {
        source: source.to_path_buf(),
        bumps,
        window,
        start_in_world,
        end_in_world,
        absolute_in_lap,
        error,
        data,
    })
}
