//! Runs the stages over recordings: read -> odometry -> laps -> umbmark,
//! files in parallel (rayon), laps in parallel, results sorted so the output
//! does not depend on the scheduling.
//!
//! In: the paths of the recordings of one run and [`CalibrateOptions`].
//! Out: a [`Calibration`]: the laps with their return errors, the skipped
//! stretches, the UMBmark figures and corrections, and warnings.

use std::{
    collections::VecDeque,
    path::{Path, PathBuf},
    sync::Arc,
};

use nalgebra::Point2;
use rayon::prelude::*;

use crate::{
    clean::{CleanOptions, CleanStats, EncoderCleaner},
    config::{self, RawParams, RobotParams},
    exact::{self, ExactError, ExactFit, ExactOptions, LapTrack, WheelErrors},
    laps::{Found, LapOptions, LapWindow, Segmenter, Skipped},
    math::{Pose2, heading_rad, pose2, thin, wrap_angle_rad},
    odometry::{
        DeadReckoner, NoiseBasis, OdometryParams, UncertainReckoner, WheelNoise, integrate,
    },
    read::{self, ChannelKind, SampleStats, SelectOptions, Selection},
    samples::{EncoderSample, PoseSample, Sample},
    spill::{Spill, Spilled},
    umbmark::{Correction, Direction, Figures, Nonsystematic, ReturnError, Scatter},
    uncertainty::{Ellipse, LapScatter, LapSpread, NoiseFit, ellipse_95, fit_wheel_noise},
};

/// What can stop a run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A recording could not be read.
    #[error(transparent)]
    Read(#[from] read::ReadError),
    /// A parameter is missing or wrong.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// The robot TOML file could not be read.
    #[error("cannot read {path}: {source}")]
    RobotFile {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// No lap was found in a direction.
    #[error("no {direction} lap found in {inputs}{}", skipped_note(*.skipped, .first_skipped, .notes))]
    NoLaps {
        /// The direction without laps.
        direction: Direction,
        /// The inputs of the run.
        inputs: String,
        /// How many stretches were skipped.
        skipped: usize,
        /// Why the first of them was.
        first_skipped: Option<String>,
        /// What else went wrong on the way (skipped messages, a cut file).
        notes: Vec<String>,
    },
    /// The scratch file of the laps failed.
    #[error("cannot use the temporary file that holds the laps: {0}")]
    Spill(std::io::Error),
    /// A figure could not be drawn.
    #[error("{reason}")]
    Render {
        /// What went wrong.
        reason: String,
    },
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] crate::write::WriteError),
    /// A damaged recording, with `--strict`.
    #[error("{path} is damaged (--strict makes this an error): {}", .problems.join("; "))]
    Damaged {
        /// The recording.
        path: PathBuf,
        /// What is wrong.
        problems: Vec<String>,
    },
    /// The recordings of one run describe different robots.
    #[error("{path} has other robot parameters than {first}: one run must be one robot")]
    MixedRobots {
        /// The first recording.
        first: PathBuf,
        /// The one that differs.
        path: PathBuf,
    },
}

fn skipped_note(skipped: usize, first: &Option<String>, notes: &[String]) -> String {
    let mut parts = Vec::new();
    if let Some(first) = first {
        parts.push(format!(
            "{skipped} {} of motion {} not laps, the first: {first}",
            if skipped == 1 { "stretch" } else { "stretches" },
            if skipped == 1 { "is" } else { "are" }
        ));
    }
    parts.extend(notes.iter().cloned());
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({})", parts.join("; "))
    }
}

/// `pub type Result` of the pipeline.
pub type Result<T> = std::result::Result<T, PipelineError>;

/// Options of a calibration run.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// A TOML file whose keys override the recordings' `umbmark.robot` record.
    pub robot_file: Option<PathBuf>,
    /// Which channels to read.
    pub select: SelectOptions,
    /// Lap segmentation tolerances.
    pub laps: LapOptions,
    /// Longest distance in time from a lap's start or end to the
    /// ground-truth sample used, s.
    pub max_ground_truth_gap_s: f64,
    /// How far back in time an encoder sample may arrive and still be put in order, s.
    pub reorder_window_s: f64,
    /// Wheel speed above which an encoder step is a glitch, m/s.
    pub max_wheel_speed_mps: f64,
    /// A damaged recording (cut short, corrupt chunks) is an error.
    pub strict: bool,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        Self {
            robot_file: None,
            select: SelectOptions::default(),
            laps: LapOptions::default(),
            max_ground_truth_gap_s: 0.5,
            reorder_window_s: 0.5,
            max_wheel_speed_mps: 5.0,
            strict: false,
        }
    }
}

/// One recording of a run.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// Its laps are bump runs (extended UMBmark), from `--bumps`.
    pub bumps: bool,
}

/// A lap with its measurements.
#[derive(Debug, Clone)]
pub struct MeasuredLap {
    /// The recording it came from.
    pub source: PathBuf,
    /// Whether it is a bump run.
    pub bumps: bool,
    /// Where and how the lap was found.
    pub window: LapWindow,
    /// Ground truth at the lap's start, world frame.
    pub start_in_world: Pose2,
    /// Ground truth at the lap's end, world frame.
    pub end_in_world: Pose2,
    /// Ground truth at the end in the lap-start frame (`absolute`).
    pub absolute_in_lap: Pose2,
    /// Return error with the nominal parameters.
    pub error: ReturnError,
    /// Return error with the corrected parameters.
    pub error_after: Option<ReturnError>,
    /// The covariance basis propagated along the corrected odometry, in the
    /// lap-start frame.
    pub noise_basis: Option<NoiseBasis>,
    /// The predicted 95% ellipse of the return position (lap-start frame),
    /// when the wheel noise could be fitted.
    pub ellipse_95: Option<Ellipse>,
    /// Where the return position fell against the predicted scatter, for
    /// the bump-free laps the wheel noise was fitted on.
    pub spread: Option<LapSpread>,
    /// Its paths for plotting, once the laps are read back.
    pub paths: Option<LapPaths>,
    /// The lap's encoder samples and ground truth, kept on disk.
    pub data: Spilled,
}

/// One lap's paths in its start frame (x along the first leg), thinned for
/// plotting, m.
#[derive(Debug, Clone, Default)]
pub struct LapPaths {
    /// The ground truth.
    pub truth: Vec<(f64, f64)>,
    /// Dead reckoning with the nominal parameters, from the true start.
    pub raw: Vec<(f64, f64)>,
    /// Dead reckoning with the corrected parameters, from the true start.
    pub corrected: Vec<(f64, f64)>,
}

/// Most points kept per plotted path.
pub const MAX_PATH_POINTS: usize = 1500;
/// Most points kept over all plotted paths (memory and file size stay
/// bounded however many laps there are).
pub const MAX_TOTAL_PATH_POINTS: usize = 300_000;

impl MeasuredLap {
    /// The lap's encoder samples, from its start to its end.
    pub fn encoders(&self) -> Result<Vec<EncoderSample>> {
        self.data.encoders().map_err(PipelineError::Spill)
    }

    /// The ground-truth samples from the lap's start to its end.
    pub fn truth_path(&self) -> Result<Vec<PoseSample>> {
        self.data.truth().map_err(PipelineError::Spill)
    }
}

/// A skipped stretch and the recording it is in.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SkippedStretch {
    /// The recording.
    pub input: PathBuf,
    /// The stretch.
    #[serde(flatten)]
    pub stretch: Skipped,
}

/// What reading one recording gave.
#[derive(Debug, Clone)]
pub struct InputResult {
    /// The recording.
    pub input: Input,
    /// Its parameters.
    pub robot: RobotParams,
    /// What the recording holds.
    pub summary: read::RecordingSummary,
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
}

/// The outcome of a calibration run.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The recordings, in the order given.
    pub inputs: Vec<InputResult>,
    /// The robot's nominal parameters (of the first recording).
    pub robot: RobotParams,
    /// The side L used.
    pub square_side_m: f64,
    /// Whether L was estimated from the odometry's legs.
    pub square_side_estimated: bool,
    /// All laps, by recording order then start time.
    pub laps: Vec<MeasuredLap>,
    /// All skipped stretches.
    pub skipped: Vec<SkippedStretch>,
    /// UMBmark figures of the bump-free laps.
    pub figures: Figures,
    /// The corrected parameters.
    pub correction: Correction,
    /// UMBmark figures of the same laps dead-reckoned with the correction.
    pub figures_after: Figures,
    /// UMBmark figures of each lap corrected with parameters fitted without
    /// it (leave-one-out); `None` with fewer than two laps in a direction.
    pub figures_loo: Option<Figures>,
    /// Scatter of the corrected return positions, cw and ccw.
    pub scatter_after: [Option<Scatter>; 2],
    /// Whether E_max,syst after correction is above 3 SEM: the systematic
    /// error still stands out of the scatter, and another round of
    /// calibration would help (as the paper iterates).
    pub another_round: Option<bool>,
    /// The extended UMBmark's figure, when there are bump runs.
    pub nonsystematic: Option<Nonsystematic>,
    /// The wheel noise fitted to the scatter of the laps, when a direction
    /// has two bump-free laps or more.
    pub wheel_noise: Option<NoiseFit>,
    /// The exact calibration of the whole laps, or why the laps cannot
    /// give one.
    pub exact: std::result::Result<ExactCalibration, ExactError>,
    /// Things the user should know.
    pub warnings: Vec<String>,
}

impl Calibration {
    /// The odometry with the corrected parameters.
    pub fn corrected_params(&self) -> OdometryParams {
        let c = &self.correction;
        OdometryParams::corrected(&self.robot, c.c_l, c.c_r, c.wheelbase_m)
    }

    /// Whether anything was skipped or lost (exit code 3).
    pub fn lost_something(&self) -> bool {
        !self.skipped.is_empty()
            || self.inputs.iter().any(|i| {
                i.stats.cut.is_some()
                    || !i.stats.corrupt_chunks.is_empty()
                    || i.clean.lost_something()
                    || i.truth_duplicates > 0
                    || i.stats.undecodable_messages > 0
                    || i.stats.skipped_joint_states > 0
            })
    }
}

/// Reads the parameters of one recording whose encoders are `encoders`.
pub fn robot_params(
    summary: &read::RecordingSummary,
    encoders: ChannelKind,
    robot_file: Option<&Path>,
) -> Result<RobotParams> {
    let mut raw = RawParams::default();
    if let Some(values) = summary.metadata_record(config::ROBOT_RECORD) {
        raw.add_metadata(summary.path.clone(), values);
    }
    if let Some(path) = robot_file {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::RobotFile {
            path: path.to_path_buf(),
            source,
        })?;
        raw.add_toml(path.to_path_buf(), &text)?;
    }
    let angles = (encoders == ChannelKind::JointState).then_some(read::JOINT_TICKS_PER_REV);
    Ok(raw.resolve(angles)?)
}

/// Whether a recording's `umbmark.test` record says it is a bump run.
fn is_bump_recording(summary: &read::RecordingSummary) -> bool {
    summary
        .metadata_record(config::TEST_RECORD)
        .and_then(|values| values.get("bumps"))
        .and_then(|bumps| bumps.trim().parse::<f64>().ok())
        .is_some_and(|bumps| bumps > 0.0)
}

/// The ground truth around the laps being assembled, in time order.
struct GroundTruthTrack {
    samples: VecDeque<PoseSample>,
    max_gap_ns: i64,
    /// Samples dropped for repeating the time of another.
    duplicates: u64,
}

impl GroundTruthTrack {
    fn push(&mut self, sample: PoseSample) {
        let at = self
            .samples
            .iter()
            .rposition(|s| s.time_ns <= sample.time_ns)
            .map_or(0, |i| i + 1);
        if at > 0 && self.samples[at - 1].time_ns == sample.time_ns {
            self.duplicates += 1;
            return;
        }
        self.samples.insert(at, sample);
    }

    fn latest_ns(&self) -> Option<i64> {
        self.samples.back().map(|s| s.time_ns)
    }

    /// Drops samples no longer needed, keeping one before `time_ns`.
    fn forget_before(&mut self, time_ns: i64) {
        while self.samples.len() > 1 && self.samples[1].time_ns <= time_ns {
            self.samples.pop_front();
        }
    }

    /// The pose where the robot stood at rest from `from_ns` to `to_ns`:
    /// the median of the ground-truth samples of that stretch (robust to the
    /// glitches and the settling of a motion-capture pose), or, where it
    /// holds none, the nearest sample on the side of the rest that `side`
    /// names, within the largest gap.
    fn rest_pose(
        &self,
        from_ns: i64,
        to_ns: i64,
        side: RestSide,
    ) -> std::result::Result<Pose2, String> {
        let first = self.samples.partition_point(|s| s.time_ns < from_ns);
        let after = self.samples.partition_point(|s| s.time_ns <= to_ns);
        if first < after {
            let rest: Vec<Pose2> = self
                .samples
                .range(first..after)
                .map(|s| s.pose_in_world)
                .collect();
            return Ok(median_pose(&rest));
        }
        match side {
            // Before a lap: the last sample before the rest ends.
            RestSide::Before => {
                let sample = after
                    .checked_sub(1)
                    .and_then(|i| self.samples.get(i))
                    .ok_or_else(|| "the ground truth starts after it".to_string())?;
                self.within_gap(sample, to_ns)
            }
            RestSide::After => {
                let sample = self
                    .samples
                    .get(first)
                    .ok_or_else(|| "the ground truth ends before it".to_string())?;
                self.within_gap(sample, from_ns)
            }
        }
    }

    fn within_gap(&self, sample: &PoseSample, time_ns: i64) -> std::result::Result<Pose2, String> {
        let gap_ns = (sample.time_ns - time_ns).abs();
        if gap_ns > self.max_gap_ns {
            return Err(format!(
                "the nearest ground truth is {:.3} s away (limit {:.3} s)",
                gap_ns as f64 * 1e-9,
                self.max_gap_ns as f64 * 1e-9
            ));
        }
        Ok(sample.pose_in_world)
    }
}

/// Which side of a lap a rest is on.
#[derive(Debug, Clone, Copy)]
enum RestSide {
    Before,
    After,
}

/// The median pose of `poses` (not empty): x, y and heading each by their
/// median, taken in the frame of the first pose so that the result moves
/// with the world frame.
fn median_pose(poses: &[Pose2]) -> Pose2 {
    fn median(mut values: Vec<f64>) -> f64 {
        values.sort_by(f64::total_cmp);
        let n = values.len();
        if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        }
    }
    let first = poses[0];
    let relative: Vec<Pose2> = poses.iter().map(|p| first.inverse() * p).collect();
    first
        * pose2(
            median(relative.iter().map(|p| p.translation.x).collect()),
            median(relative.iter().map(|p| p.translation.y).collect()),
            median(relative.iter().map(heading_rad).collect()),
        )
}

/// The return error `absolute - calculated` of a lap, in the lap-start frame.
pub fn return_error(
    absolute_in_lap: &Pose2,
    calculated_in_lap: &Pose2,
    calculated_turn_rad: f64,
) -> ReturnError {
    ReturnError {
        x_m: absolute_in_lap.translation.x - calculated_in_lap.translation.x,
        y_m: absolute_in_lap.translation.y - calculated_in_lap.translation.y,
        theta_rad: wrap_angle_rad(heading_rad(absolute_in_lap) - calculated_turn_rad),
    }
}

/// Reads one recording: finds its laps and measures their return errors
/// against the ground truth, streaming.
pub fn process_input(input: &Input, options: &CalibrateOptions) -> Result<InputResult> {
    let summary = read::quick_summary(&input.path)?;
    let selection = read::select_channels(&summary, &options.select)?;
    let robot = robot_params(
        &summary,
        selection.encoders.kind,
        options.robot_file.as_deref(),
    )?;
    let bumps = input.bumps || is_bump_recording(&summary);
    let nominal = OdometryParams::nominal(&robot);
    let mut laps = LapAssembler {
        source: &input.path,
        spill: Spill::new().map_err(PipelineError::Spill)?,
        bumps,
        nominal,
        segmenter: Segmenter::new(nominal, robot.square_side_m, options.laps),
        truth: GroundTruthTrack {
            samples: VecDeque::new(),
            max_gap_ns: (options.max_ground_truth_gap_s * 1e9) as i64,
            duplicates: 0,
        },
        pending: Vec::new(),
        laps: Vec::new(),
        skipped: Vec::new(),
    };
    let clean_options = clean_options(&robot, options);
    let mut cleaner = EncoderCleaner::new(clean_options);
    let decode = robot.decode_options();
    let stats = read::read_samples(&summary, &selection, &decode, |sample| match sample {
        Sample::Pose(pose) => laps.truth.push(pose),
        Sample::Encoder(encoder) => {
            for sample in cleaner.push(encoder) {
                laps.push(sample);
            }
        }
    })?;
    let (rest, clean) = cleaner.finish();
    for sample in rest {
        laps.push(sample);
    }
    let (laps, skipped, rejected_legs_m, truth_duplicates) = laps.finish();
    if options.strict {
        let damage = read::Damage {
            cut: stats.cut.clone(),
            corrupt_chunks: stats.corrupt_chunks.clone(),
        };
        if !damage.is_empty() {
            return Err(PipelineError::Damaged {
                path: input.path.clone(),
                problems: damage.describe(),
            });
        }
    }
    Ok(InputResult {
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
        let latest = self.truth.latest_ns().unwrap_or(i64::MIN);
        let (ready, waiting): (Vec<_>, Vec<_>) = self
            .pending
            .drain(..)
            .partition(|w| latest > w.rest_after_ns);
        self.pending = waiting;
        for window in ready {
            self.measure(window);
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
            self.truth.duplicates,
        )
    }
}

fn measure_lap(
    source: &Path,
    bumps: bool,
    window: LapWindow,
    truth: &GroundTruthTrack,
    nominal: OdometryParams,
    spill: &Arc<Spill>,
) -> std::result::Result<MeasuredLap, Skipped> {
    let skip = |reason: String| Skipped {
        start_time_ns: window.start_time_ns,
        end_time_ns: window.end_time_ns,
        reason: format!("{} lap: {reason}", window.direction),
    };
    let start_in_world = truth
        .rest_pose(
            window.rest_before_ns,
            window.start_time_ns,
            RestSide::Before,
        )
        .map_err(|r| skip(format!("at its start, {r}")))?;
    let end_in_world = truth
        .rest_pose(window.end_time_ns, window.rest_after_ns, RestSide::After)
        .map_err(|r| skip(format!("at its end, {r}")))?;
    let absolute_in_lap = start_in_world.inverse() * end_in_world;
    // Ground truth that stands still while the encoders drive a square is
    // the wrong channel, or a tracker that lost the robot.
    let mean_leg_m = window.legs_m.iter().sum::<f64>() / 4.0;
    let moved_m = truth
        .samples
        .iter()
        .filter(|s| (window.start_time_ns..=window.end_time_ns).contains(&s.time_ns))
        .map(|s| (s.pose_in_world.translation.vector - start_in_world.translation.vector).norm())
        .fold(0.0, f64::max);
    if moved_m < 0.1 * mean_leg_m {
        return Err(skip(format!(
            "the ground truth hardly moves ({moved_m:.3} m at most) while the odometry drives legs of {mean_leg_m:.3} m"
        )));
    }
    let (calculated, turn) = integrate(nominal, &window.encoders);
    let error = return_error(&absolute_in_lap, &calculated, turn);
    let truth_path: Vec<PoseSample> = truth
        .samples
        .iter()
        .filter(|s| (window.start_time_ns..=window.end_time_ns).contains(&s.time_ns))
        .copied()
        .collect();
    let data = spill
        .put(&window.encoders, &truth_path)
        .map_err(|e| skip(format!("cannot keep its samples: {e}")))?;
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
        error_after: None,
        noise_basis: None,
        ellipse_95: None,
        spread: None,
        paths: None,
        data,
    })
}

/// The dead-reckoned positions of a lap over its `encoders` from its true
/// start (world frame), one path per set of parameters.
pub fn lap_paths_over<const N: usize>(
    params: [OdometryParams; N],
    lap: &MeasuredLap,
    encoders: &[EncoderSample],
) -> [Vec<Point2<f64>>; N] {
    params.map(|params| positions(params, lap.start_in_world, encoders))
}

/// The dead-reckoned position at each of `encoders` from `start`.
fn positions(params: OdometryParams, start: Pose2, encoders: &[EncoderSample]) -> Vec<Point2<f64>> {
    let mut reckoner = DeadReckoner::new(params, start);
    encoders
        .iter()
        .map(|s| {
            reckoner.update(s);
            reckoner.position_m().into()
        })
        .collect()
}

/// `(x, y)` of at most `max` of `points`, for plotting.
fn plotted(points: &[Point2<f64>], max: usize) -> Vec<(f64, f64)> {
    thin(points, max).iter().map(|p| (p.x, p.y)).collect()
}

/// Predicted 95% ellipses of a lap's dead reckoning with `params` from its
/// true start, world frame: one each `spacing_m` of travel and one at the
/// end (the lap's own [`MeasuredLap::ellipse_95`] when it has one), each
/// centred on the dead-reckoned position.
pub fn lap_ellipses(
    params: OdometryParams,
    lap: &MeasuredLap,
    encoders: &[EncoderSample],
    noise: WheelNoise,
    spacing_m: f64,
) -> Vec<(Point2<f64>, Ellipse)> {
    let start = lap.start_in_world;
    let mut reckoner = UncertainReckoner::chunked(params, Pose2::identity(), COVARIANCE_CHUNK_M);
    let place = |reckoner: &mut UncertainReckoner| {
        let at = start * Point2::from(reckoner.reckoner().position_m());
        let mut ellipse = ellipse_95(&reckoner.basis(), noise);
        ellipse.angle_rad += start.rotation.angle();
        (at, ellipse)
    };
    let mut ellipses = Vec::new();
    let (mut travelled_m, mut next_m) = (0.0, spacing_m);
    for sample in encoders {
        let step = reckoner.update(sample);
        travelled_m += step.distance_m.abs();
        if travelled_m >= next_m {
            ellipses.push(place(&mut reckoner));
            next_m = travelled_m + spacing_m;
        }
    }
    // The end's ellipse is the lap's own (the report's).
    let (at, mut ellipse) = place(&mut reckoner);
    if let Some(own) = lap.ellipse_95 {
        ellipse = Ellipse {
            angle_rad: own.angle_rad + start.rotation.angle(),
            ..own
        };
    }
    ellipses.push((at, ellipse));
    ellipses
}

/// Wheel travel over which the covariance takes one step, m (see
/// [`UncertainReckoner::chunked`]).
const COVARIANCE_CHUNK_M: f64 = 0.02;

/// UMBmark figures of a calibration's bump-free laps dead-reckoned with
/// `params`: how another correction (fitted on other runs, say) does on
/// these laps.
pub fn figures_with(calibration: &Calibration, params: OdometryParams) -> Result<Figures> {
    let errors = |direction| -> Result<Vec<ReturnError>> {
        calibration
            .laps
            .iter()
            .filter(|l| !l.bumps && l.window.direction == direction)
            .map(|l| {
                let (calculated, turn) = integrate(params, &l.encoders()?);
                Ok(return_error(&l.absolute_in_lap, &calculated, turn))
            })
            .collect()
    };
    Ok(Figures::compute(
        &errors(Direction::Cw)?,
        &errors(Direction::Ccw)?,
        calibration.square_side_m,
        params.wheelbase_m,
    ))
}

/// Calibrates from the laps of `inputs` (one run).
pub fn calibrate(inputs: &[Input], options: &CalibrateOptions) -> Result<Calibration> {
    let results: Vec<InputResult> = inputs
        .par_iter()
        .map(|input| process_input(input, options))
        .collect::<Result<_>>()?;
    combine(results)
}

/// A side length L that the odometry's legs contradict (no lap is found,
/// and the legs it rejected are far from L) is a parameter error.
fn wrong_side(robot: &RobotParams, results: &[InputResult]) -> Result<()> {
    let Some(side_m) = robot.square_side_m else {
        return Ok(());
    };
    let mut legs: Vec<f64> = results
        .iter()
        .flat_map(|r| r.rejected_legs_m.iter().copied())
        .collect();
    legs.sort_by(f64::total_cmp);
    let Some(&median) = legs.get(legs.len() / 2) else {
        return Ok(());
    };
    let ratio = median / side_m;
    if (0.5..=2.0).contains(&ratio) {
        return Ok(());
    }
    Err(config::ConfigError::Invalid {
        key: "square_side_m".to_string(),
        value: side_m.to_string(),
        origin: robot
            .sources
            .get("square_side_m")
            .cloned()
            .unwrap_or_else(|| "the robot parameters".to_string()),
        reason: format!(
            "the odometry drove legs of {median:.3} m (median of {} legs), {ratio:.3} times L",
            legs.len()
        ),
    }
    .into())
}

/// For each lap, the odometry fitted on the other bump-free laps
/// (leave-one-out); `None` for bump laps, and altogether when a direction
/// has fewer than two laps.
fn leave_one_out_params(
    laps: &[MeasuredLap],
    robot: &RobotParams,
    side_m: f64,
) -> Option<Vec<Option<OdometryParams>>> {
    let count = |d| {
        laps.iter()
            .filter(|l| !l.bumps && l.window.direction == d)
            .count()
    };
    if count(Direction::Cw) < 2 || count(Direction::Ccw) < 2 {
        return None;
    }
    Some(
        laps.iter()
            .enumerate()
            .map(|(i, lap)| {
                if lap.bumps {
                    return None;
                }
                let others = |d| {
                    laps.iter()
                        .enumerate()
                        .filter(|(j, l)| *j != i && !l.bumps && l.window.direction == d)
                        .map(|(_, l)| l.error)
                        .collect::<Vec<_>>()
                };
                let fit = Figures::compute(
                    &others(Direction::Cw),
                    &others(Direction::Ccw),
                    side_m,
                    robot.wheelbase_m,
                );
                let c = Correction::from_errors(
                    fit.e_d,
                    fit.e_b,
                    robot.wheelbase_m,
                    robot.wheel_diameter_m,
                );
                Some(OdometryParams::corrected(
                    robot,
                    c.c_l,
                    c.c_r,
                    c.wheelbase_m,
                ))
            })
            .collect(),
    )
}

/// Combines the laps of the recordings of one run into a calibration.
pub fn combine(results: Vec<InputResult>) -> Result<Calibration> {
    let first = results.first().expect("a run has at least one input");
    let robot = first.robot.clone();
    for result in &results[1..] {
        let same = RobotParams {
            square_side_m: robot.square_side_m,
            ..result.robot.clone()
        } == robot;
        if !same {
            return Err(PipelineError::MixedRobots {
                first: first.input.path.clone(),
                path: result.input.path.clone(),
            });
        }
    }
    let mut warnings = Vec::new();
    let mut laps: Vec<MeasuredLap> = results
        .iter()
        .flat_map(|r| r.laps.iter().cloned())
        .collect();
    let skipped: Vec<SkippedStretch> = results
        .iter()
        .flat_map(|r| {
            r.skipped.iter().map(|s| SkippedStretch {
                input: r.input.path.clone(),
                stretch: s.clone(),
            })
        })
        .collect();
    for result in &results {
        let damage = read::Damage {
            cut: result.stats.cut.clone(),
            corrupt_chunks: result.stats.corrupt_chunks.clone(),
        };
        for problem in damage.describe() {
            warnings.push(format!("{problem}; the laps before and after it are used"));
        }
        for problem in result.clean.describe() {
            warnings.push(format!("{}: {problem}", result.input.path.display()));
        }
        if result.truth_duplicates > 0 {
            warnings.push(format!(
                "{}: {} ground-truth samples repeated the time of another and were dropped",
                result.input.path.display(),
                result.truth_duplicates
            ));
        }
        if result.stats.skipped_joint_states > 0 {
            warnings.push(format!(
                "{}: {} JointState messages lacked a wheel joint or had name and position of different lengths, and were skipped",
                result.input.path.display(),
                result.stats.skipped_joint_states
            ));
        }
        if result.stats.unresolved_transforms > 0 {
            warnings.push(format!(
                "{}: {} TF messages held no transform from {} to {}",
                result.input.path.display(),
                result.stats.unresolved_transforms,
                result.robot.decode_options().tf_parent_frame,
                result.robot.decode_options().tf_child_frame
            ));
        }
        if result.stats.undecodable_messages > 0 {
            warnings.push(format!(
                "{}: {} messages could not be decoded and were skipped; the first: {}",
                result.input.path.display(),
                result.stats.undecodable_messages,
                result.stats.first_undecodable.as_deref().unwrap_or("?")
            ));
        }
    }

    let settle_s = |lap: &MeasuredLap| {
        results
            .iter()
            .find(|r| r.input.path == lap.source)
            .map_or(LapOptions::default().settle_s, |r| r.lap_options.settle_s)
    };
    for (i, lap) in laps.iter().enumerate() {
        let settled = lap.window.settled;
        let sides: Vec<&str> = [
            (!settled.start, "before its start"),
            (!settled.end, "after its end"),
        ]
        .into_iter()
        .filter_map(|(unsettled, side)| unsettled.then_some(side))
        .collect();
        if !sides.is_empty() {
            warnings.push(format!(
                "lap {} ({}): the counts did not stand still for {} s {} (a wheel dithering at rest, or the recording starting or ending in motion); the boundary is where the stillness began",
                i + 1,
                lap.source.display(),
                settle_s(lap),
                sides.join(" and ")
            ));
        }
    }
    let (square_side_m, square_side_estimated) = match robot.square_side_m {
        Some(side) => (side, false),
        None => {
            let mut legs: Vec<f64> = laps.iter().flat_map(|l| l.window.legs_m).collect();
            legs.sort_by(f64::total_cmp);
            let side = legs.get(legs.len() / 2).copied().unwrap_or(f64::NAN);
            warnings.push(format!(
                "square_side_m is not given; estimated from the odometry's {} legs: {side:.4} m",
                legs.len()
            ));
            (side, true)
        }
    };

    let inputs_label = || {
        results
            .iter()
            .map(|r| r.input.path.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let systematic = |direction| {
        laps.iter()
            .filter(move |l| !l.bumps && l.window.direction == direction)
            .map(|l| l.error)
            .collect::<Vec<_>>()
    };
    let (cw, ccw) = (systematic(Direction::Cw), systematic(Direction::Ccw));
    for (direction, errors) in [(Direction::Cw, &cw), (Direction::Ccw, &ccw)] {
        if errors.is_empty() {
            wrong_side(&robot, &results)?;
            return Err(PipelineError::NoLaps {
                direction,
                inputs: inputs_label(),
                skipped: skipped.len(),
                first_skipped: skipped.first().map(|s| s.stretch.reason.clone()),
                notes: warnings,
            });
        }
        if errors.len() < 5 {
            warnings.push(format!(
                "only {} {direction} lap{} (UMBmark asks for 5 in each direction)",
                errors.len(),
                if errors.len() == 1 { "" } else { "s" }
            ));
        }
    }
    let figures = Figures::compute(&cw, &ccw, square_side_m, robot.wheelbase_m);
    let correction = Correction::from_errors(
        figures.e_d,
        figures.e_b,
        robot.wheelbase_m,
        robot.wheel_diameter_m,
    );
    let corrected = OdometryParams::corrected(
        &robot,
        correction.c_l,
        correction.c_r,
        correction.wheelbase_m,
    );
    // Every lap read back once: corrected in-sample, and out of sample.
    let loo_params = leave_one_out_params(&laps, &robot, square_side_m);
    let nominal = OdometryParams::nominal(&robot);
    let exact_options = ExactOptions::default().for_laps(laps.iter().filter(|l| !l.bumps).count());
    // Per lap: its leave-one-out return error, and its track for the exact
    // fit; its corrected return error, covariance and plotted paths go in it.
    type ReadBack = (Option<(Direction, ReturnError)>, Option<LapTrack>);
    let per_path = (MAX_TOTAL_PATH_POINTS / (3 * laps.len().max(1))).clamp(100, MAX_PATH_POINTS);
    let read_started = std::time::Instant::now();
    let read_back: Vec<ReadBack> = laps
        .par_iter_mut()
        .enumerate()
        .map(|(i, lap)| -> Result<_> {
            let encoders = lap.encoders()?;
            let to_lap = lap.start_in_world.inverse();
            let truth_in_lap: Vec<_> = lap
                .truth_path()?
                .iter()
                .map(|s| (s.time_ns, to_lap * s.pose_in_world))
                .collect();
            let mut uncertain =
                UncertainReckoner::chunked(corrected, Pose2::identity(), COVARIANCE_CHUNK_M);
            let corrected_path: Vec<Point2<f64>> = encoders
                .iter()
                .map(|s| {
                    uncertain.update(s);
                    uncertain.reckoner().position_m().into()
                })
                .collect();
            lap.noise_basis = Some(uncertain.basis());
            let reckoner = uncertain.reckoner();
            lap.error_after = Some(return_error(
                &lap.absolute_in_lap,
                &reckoner.pose(),
                reckoner.heading_rad(),
            ));
            let truth_path: Vec<Point2<f64>> = truth_in_lap
                .iter()
                .map(|(_, p)| p.translation.vector.into())
                .collect();
            lap.paths = Some(LapPaths {
                truth: plotted(&truth_path, per_path),
                raw: plotted(&positions(nominal, Pose2::identity(), &encoders), per_path),
                corrected: plotted(&corrected_path, per_path),
            });
            let loo = loo_params.as_ref().and_then(|p| p[i]);
            let loo = loo.map(|params| {
                let (calculated, turn) = integrate(params, &encoders);
                (
                    lap.window.direction,
                    return_error(&lap.absolute_in_lap, &calculated, turn),
                )
            });
            let track = (!lap.bumps).then(|| {
                LapTrack::new(
                    lap.window.direction,
                    &encoders,
                    &truth_in_lap,
                    nominal,
                    &exact_options,
                )
            });
            Ok((loo, track))
        })
        .collect::<Result<_>>()?;
    let (loo_errors, tracks): (Vec<_>, Vec<_>) = read_back.into_iter().unzip();
    log::debug!(
        "laps read back (corrected, covariance, plotted paths, leave-one-out, tracks): {:.3} s",
        read_started.elapsed().as_secs_f64()
    );
    let loo_of = |d| {
        loo_errors
            .iter()
            .flatten()
            .filter(|(dir, _)| *dir == d)
            .map(|(_, e)| *e)
            .collect::<Vec<_>>()
    };
    let figures_loo = loo_params.map(|_| {
        Figures::compute(
            &loo_of(Direction::Cw),
            &loo_of(Direction::Ccw),
            square_side_m,
            robot.wheelbase_m,
        )
    });
    let after = |direction| {
        laps.iter()
            .filter(|l| !l.bumps && l.window.direction == direction)
            .filter_map(|l| l.error_after)
            .collect::<Vec<_>>()
    };
    let figures_after = Figures::compute(
        &after(Direction::Cw),
        &after(Direction::Ccw),
        square_side_m,
        correction.wheelbase_m,
    );
    let scatter_after = [
        Scatter::of(&after(Direction::Cw)),
        Scatter::of(&after(Direction::Ccw)),
    ];
    let another_round = match scatter_after {
        [Some(cw), Some(ccw)] => Some(figures_after.e_max_syst_m > 3.0 * cw.sem_m.max(ccw.sem_m)),
        _ => None,
    };
    let wheel_noise = fit_lap_noise(&mut laps);
    let start = WheelErrors {
        e_d: figures.e_d,
        e_b: figures.e_b,
        e_s: 1.0,
    };
    let fit_started = std::time::Instant::now();
    let exact = exact_calibration(&robot, &laps, tracks, start, square_side_m);
    log::debug!(
        "exact calibration of {} laps: {:.3} s",
        laps.len(),
        fit_started.elapsed().as_secs_f64()
    );
    let bump = |direction| {
        laps.iter()
            .filter(|l| l.bumps && l.window.direction == direction)
            .map(|l| l.error)
            .collect::<Vec<_>>()
    };
    let (bump_cw, bump_ccw) = (bump(Direction::Cw), bump(Direction::Ccw));
    let nonsystematic = (!bump_cw.is_empty() || !bump_ccw.is_empty())
        .then(|| Nonsystematic::compute(&bump_cw, &bump_ccw, &figures));

    Ok(Calibration {
        inputs: results,
        robot,
        square_side_m,
        square_side_estimated,
        laps,
        skipped,
        figures,
        correction,
        figures_after,
        figures_loo,
        scatter_after,
        another_round,
        nonsystematic,
        wheel_noise,
        exact,
        warnings,
    })
}

/// The exact calibration and its figures, next to UMBmark's.
#[derive(Debug, Clone)]
pub struct ExactCalibration {
    /// The fit: `E_d`, `E_b`, `E_s` with standard errors.
    pub fit: ExactFit,
    /// The corrected parameters it gives.
    pub correction: Correction,
    /// UMBmark figures of the laps dead-reckoned with it.
    pub figures_after: Figures,
    /// UMBmark figures of each lap dead-reckoned with the fit made without
    /// it (leave-one-out).
    pub figures_loo: Figures,
}

/// Fits the exact calibration to the bump-free laps' `tracks` (one per lap,
/// `None` for bump laps) and measures it as UMBmark's is measured.
fn exact_calibration(
    robot: &RobotParams,
    laps: &[MeasuredLap],
    tracks: Vec<Option<LapTrack>>,
    start: WheelErrors,
    side_m: f64,
) -> std::result::Result<ExactCalibration, ExactError> {
    let (used, tracks): (Vec<&MeasuredLap>, Vec<LapTrack>) = laps
        .iter()
        .zip(tracks)
        .filter_map(|(lap, track)| Some((lap, track?)))
        .unzip();
    let fit = exact::fit(robot, &tracks, start, &ExactOptions::default())?;
    let (c_l, c_r) = fit.errors.factors();
    let correction = Correction {
        wheelbase_m: fit.errors.e_b * robot.wheelbase_m,
        left_wheel_diameter_m: c_l * robot.wheel_diameter_m,
        right_wheel_diameter_m: c_r * robot.wheel_diameter_m,
        c_l,
        c_r,
    };
    let error_with = |lap: &MeasuredLap, track: &LapTrack, errors: &WheelErrors| {
        let (calculated, turn) = track.end(errors.odometry(robot));
        (
            lap.window.direction,
            return_error(&lap.absolute_in_lap, &calculated, turn),
        )
    };
    let figures_of = |errors: Vec<(Direction, ReturnError)>| {
        let of = |d| {
            errors
                .iter()
                .filter(|(dir, _)| *dir == d)
                .map(|(_, e)| *e)
                .collect::<Vec<_>>()
        };
        Figures::compute(
            &of(Direction::Cw),
            &of(Direction::Ccw),
            side_m,
            correction.wheelbase_m,
        )
    };
    let after = used
        .par_iter()
        .zip(&tracks)
        .map(|(lap, track)| error_with(lap, track, &fit.errors))
        .collect();
    let loo = used
        .par_iter()
        .zip(&tracks)
        .zip(&fit.leave_one_out)
        .map(|((lap, track), errors)| error_with(lap, track, errors))
        .collect();
    Ok(ExactCalibration {
        figures_after: figures_of(after),
        figures_loo: figures_of(loo),
        fit,
        correction,
    })
}

/// Fits the wheel noise to the scatter of the bump-free laps' corrected
/// return errors, and gives every lap its predicted ellipse.
fn fit_lap_noise(laps: &mut [MeasuredLap]) -> Option<NoiseFit> {
    let scatter = |lap: &MeasuredLap| {
        Some(LapScatter {
            direction: lap.window.direction,
            error: lap.error_after?,
            basis: lap.noise_basis?,
        })
    };
    let fitted: Vec<(usize, LapScatter)> = laps
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.bumps)
        .filter_map(|(i, l)| Some((i, scatter(l)?)))
        .collect();
    let input: Vec<LapScatter> = fitted.iter().map(|(_, l)| *l).collect();
    let fit = fit_wheel_noise(&input)?;
    for ((index, _), spread) in fitted.iter().zip(&fit.spreads) {
        laps[*index].spread = *spread;
    }
    for lap in laps.iter_mut() {
        lap.ellipse_95 = lap.noise_basis.map(|b| ellipse_95(&b, fit.noise));
    }
    Some(fit)
}
