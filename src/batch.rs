//! Runs many recordings at once: plans the runs (each recording its own, or
//! all pooled under `--group`), calibrates them in parallel, writes each
//! run's outputs, and the summary over all of them. One run failing does
//! not stop the others.
//!
//! A batch may be split over machines: `--shard K/N` keeps the runs whose
//! name hashes to K, and [`summarize`] merges the run folders the shards
//! wrote (each holds its `run.json`) into the summary one machine would
//! have written.
//!
//! In: input paths (files and folders) and [`BatchOptions`]. Out: per run
//! `run.json`, `report.json`, `report.md`, `return-errors.svg`, `paths.svg`
//! and the calibrated MCAP copies under `<out>/<run>/`; `<out>/summary.json`,
//! `<out>/summary.md` and, when runs name their robot, `<out>/fleet.md` and
//! `<out>/trends.svg`; a [`RunResult`] per run.

use std::{
    collections::BTreeSet,
    io::Write,
    path::{Path, PathBuf},
    sync::Arc,
};

use rayon::prelude::*;

use crate::{
    calibrate::exact::WheelErrors,
    calibrate::umbmark::Direction,
    calibrate::{self, CalibrateOptions, Calibration, Input},
    config::RobotParams,
    fleet::{self, RobotIdOptions, Tracked},
    input,
    input::remote::Location,
    output,
    output::annotated::ExportOptions,
    report::{self, json::Report, plots},
};

/// One calibration: its name (the output folder) and recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Name of the run and of its folder under the output folder.
    pub name: String,
    /// Its recordings.
    pub inputs: Vec<Input>,
}

/// Options of a batch.
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Calibration options.
    pub calibrate: CalibrateOptions,
    /// Options of the MCAP copies.
    pub export: ExportOptions,
    /// The output folder.
    pub out: PathBuf,
    /// Write the reports only, no MCAP copies.
    pub report_only: bool,
    /// The node the `controller.yaml` parameters are for.
    pub controller_node: String,
    /// How each run's robot is named.
    pub robot_ids: RobotIdOptions,
    /// Object storage the outputs go to: each run's folder is uploaded
    /// from `out` (then a staging folder) when the run is done.
    pub upload: Option<Location>,
}

impl BatchOptions {
    /// How an output written at `path` (under `out`) is named to people:
    /// its URL when the outputs go to object storage.
    pub fn shown(&self, path: &Path) -> String {
        match (&self.upload, path.strip_prefix(&self.out)) {
            (Some(upload), Ok(relative)) => upload.child(&relative.to_string_lossy()).url,
            _ => path.display().to_string(),
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Calibrated, nothing lost.
    Ok,
    /// Calibrated, but something was skipped or lost.
    Partial,
    /// Not calibrated.
    Failed,
}

/// A row of the summary: one run's figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRow {
    /// The run.
    pub name: String,
    /// Its recordings.
    pub inputs: Vec<PathBuf>,
    /// The robot it calibrated, when the run names one (see
    /// [`RobotIdOptions`]).
    #[serde(default)]
    pub robot_id: Option<String>,
    /// When it was recorded: the first message's log time, UTC (RFC 3339).
    #[serde(default)]
    pub recorded: Option<String>,
    /// The calibration followed over time.
    #[serde(default)]
    pub tracked: Option<Tracked>,
    /// How it ended.
    pub status: Status,
    /// Why it failed, or what was lost.
    pub note: Option<String>,
    /// Bump-free cw laps.
    pub laps_cw: usize,
    /// Bump-free ccw laps.
    pub laps_ccw: usize,
    /// `E_max,syst` before correction, m.
    pub e_max_syst_m: Option<f64>,
    /// `E_max,syst` after correction, m.
    pub e_max_syst_after_m: Option<f64>,
    /// `E_max,syst` after correction by leave-one-out, m.
    pub e_max_syst_after_loo_m: Option<f64>,
    /// Mean distance from the start of the held-out laps' returns after
    /// the correction fitted without each, m.
    pub held_out_after_m: Option<f64>,
    /// `E_d`.
    pub e_d: Option<f64>,
    /// `E_b`.
    pub e_b: Option<f64>,
    /// `E_s` of the exact calibration.
    pub exact_e_s: Option<f64>,
    /// `E_max,syst` after the exact calibration by leave-one-out, m.
    pub exact_e_max_syst_after_loo_m: Option<f64>,
    /// Why the run has no exact calibration.
    pub exact_refused: Option<String>,
    /// The larger of the fitted wheel noises `k_r`, `k_l`, m.
    pub wheel_noise_m: Option<f64>,
    /// Share of the laps inside their predicted 95% ellipse.
    pub share_inside_95: Option<f64>,
    /// `E_d`, `E_b`, `E_s` of the drive-wide calibration.
    pub drive: Option<WheelErrors>,
    /// Its held-out RMS position error per 10 m with the fitted parameters, m.
    pub drive_holdout_after_m: Option<f64>,
    /// Why the run has no drive-wide calibration.
    pub drive_refused: Option<String>,
    /// The run's report, relative to the batch's output folder.
    pub report: Option<PathBuf>,
}

impl RunRow {
    /// The row of a run that gave no figure.
    fn failed(name: String, inputs: Vec<PathBuf>, note: Option<String>) -> Self {
        Self {
            name,
            inputs,
            robot_id: None,
            recorded: None,
            tracked: None,
            status: Status::Failed,
            note,
            laps_cw: 0,
            laps_ccw: 0,
            e_max_syst_m: None,
            e_max_syst_after_m: None,
            e_max_syst_after_loo_m: None,
            held_out_after_m: None,
            e_d: None,
            e_b: None,
            exact_e_s: None,
            exact_e_max_syst_after_loo_m: None,
            exact_refused: None,
            wheel_noise_m: None,
            share_inside_95: None,
            drive: None,
            drive_holdout_after_m: None,
            drive_refused: None,
            report: None,
        }
    }
}

/// What a run gave.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Its summary row.
    pub row: RunRow,
    /// The human summary for stdout (empty when the run failed).
    pub text: String,
    /// What the user should know, for stderr: the warnings, and why a run
    /// that lost something did.
    pub diagnostics: Vec<String>,
    /// Why the run failed (its row's note says it in words).
    pub error: Option<Arc<RunError>>,
}

/// Why a run of a batch failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// It could not be calibrated.
    #[error(transparent)]
    Calibrate(#[from] calibrate::CalibrateError),
    /// Its outputs could not be written.
    #[error(transparent)]
    Output(#[from] output::OutputError),
    /// Its measured returns give no calibration.
    #[error(transparent)]
    Returns(#[from] calibrate::returns::ReturnsRunError),
    /// It failed where it ran (its record says why).
    #[error("{0}")]
    Recorded(String),
}

/// Plans the runs of a batch: the recordings found among `paths` (see
/// [`input::find_recordings`]), each its own run named after its stem, or
/// all in one run named `group`. Bump recordings join every run.
pub fn plan(paths: &[PathBuf], bumps: &[PathBuf], group: Option<&str>) -> input::Result<Vec<Run>> {
    let recordings = input::find_recordings(paths)?;
    let bumps: Vec<Input> = input::find_recordings(bumps)?
        .into_iter()
        .map(|path| Input { path, bumps: true })
        .collect();
    let plain = |path: &PathBuf| Input {
        path: path.clone(),
        bumps: false,
    };
    if let Some(name) = group {
        let mut inputs: Vec<Input> = recordings.iter().map(plain).collect();
        inputs.extend(bumps);
        return Ok(vec![Run {
            name: name.to_string(),
            inputs,
        }]);
    }
    Ok(recordings
        .iter()
        .zip(run_names(&recordings))
        .map(|(path, name)| {
            let mut inputs = vec![plain(path)];
            inputs.extend(bumps.iter().cloned());
            Run { name, inputs }
        })
        .collect())
}

/// The names of runs of one recording each: the recordings' stems, made
/// unique with a counter (`run`, `run-2`, ...).
pub fn run_names(recordings: &[PathBuf]) -> Vec<String> {
    let mut seen = BTreeSet::new();
    recordings
        .iter()
        .map(|path| {
            let stem = crate::input::recording_stem(path);
            let mut name = stem.clone();
            let mut n = 2;
            while !seen.insert(name.clone()) {
                name = format!("{stem}-{n}");
                n += 1;
            }
            name
        })
        .collect()
}

/// Writes the outputs of a calibrated run into `folder`; returns the
/// report's path and the MCAP copies.
fn write_outputs(
    run: &Run,
    calibration: &Calibration,
    folder: &Path,
    options: &BatchOptions,
) -> output::OutputResult<(PathBuf, Vec<PathBuf>)> {
    let inputs: Vec<PathBuf> = run.inputs.iter().map(|i| i.path.clone()).collect();
    let report = Report::new(calibration);
    let json = report.to_json();
    let mut markdown = Vec::new();
    report::markdown::render(&report, &run.name, &mut markdown).expect("writing to a Vec");
    // Each lap in its own start frame, so that all laps overlay one square.
    let paths: Vec<_> = calibration.laps.iter().map(|l| &l.after.paths).collect();
    let figures = [
        (
            "return-errors.svg",
            plots::return_errors_svg(&report, &format!("{}: return positions", run.name)),
        ),
        (
            "paths.svg",
            (!paths.is_empty()).then(|| plots::paths_svg(&paths, &format!("{}: paths", run.name))),
        ),
        (
            "drive-errors.svg",
            plots::drive_errors_svg(
                &report,
                &format!("{}: held-out error of the drive-wide calibration", run.name),
            ),
        ),
    ];
    let mut files = vec![
        ("report.json", json.clone().into_bytes()),
        ("report.md", markdown),
    ];
    for (name, text) in report::controller::parameter_files(calibration, &options.controller_node) {
        files.push((name, text.into_bytes()));
    }
    for (name, svg) in figures.into_iter().filter_map(|(n, svg)| Some((n, svg?))) {
        files.push((
            name,
            svg.map_err(|source| output::OutputError::Render {
                figure: name.to_string(),
                source,
            })?
            .into_bytes(),
        ));
    }
    for (name, _) in &files {
        output::refuse_input(&folder.join(name), &inputs)?;
    }
    let mut copies = Vec::new();
    if !options.report_only {
        for recording in &calibration.run.recordings {
            let destination = output::annotated::output_path(folder, &recording.input.path);
            copies.push(output::annotated::write_calibrated(
                calibration,
                recording,
                &destination,
                &json,
                &inputs,
                options.export,
            )?);
        }
    }
    for (name, bytes) in &files {
        output::write_file(&folder.join(name), bytes)?;
    }
    Ok((folder.join("report.json"), copies))
}

/// UMBmark of measured returns alone (`calibrate --returns FILE --robot
/// ROBOT`), written as a run named after the file's stem.
pub fn run_returns(path: &Path, robot: &RobotParams, options: &BatchOptions) -> RunResult {
    let result = calibrate_returns(path, robot, options);
    with_record(result, options)
}

fn calibrate_returns(path: &Path, robot: &RobotParams, options: &BatchOptions) -> RunResult {
    let name = path.file_stem().map_or_else(
        || "returns".to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let folder = options.out.join(&name);
    let mut row = RunRow::failed(name.clone(), vec![path.to_path_buf()], None);
    let written = match calibrate::returns::calibrate_returns(path, robot) {
        Ok(returns) => match write_returns(&returns, &name, &folder, robot, options) {
            Ok(()) => Ok(returns),
            Err(error) => Err(RunError::from(error)),
        },
        Err(error) => Err(RunError::from(error)),
    };
    match written {
        Ok(returns) => {
            let f = &returns.figures;
            let c = &returns.correction;
            row.status = Status::Ok;
            row.robot_id = options.robot_ids.robot_of(&path.display().to_string(), &[]);
            row.tracked = Some(Tracked {
                source: fleet::TrackedSource::Umbmark,
                e_d: f.e_d,
                e_b: f.e_b,
                e_s: None,
                standard_errors: None,
            });
            row.laps_cw = f.cw.runs;
            row.laps_ccw = f.ccw.runs;
            row.e_max_syst_m = Some(f.e_max_syst_m);
            row.e_d = Some(f.e_d);
            row.e_b = Some(f.e_b);
            row.report = Some(Path::new(&name).join("report.json"));
            let text = format!(
                "{}\n  measured returns: {} cw, {} ccw\n  centres of gravity: cw ({:+.1}, {:+.1}) mm, ccw ({:+.1}, {:+.1}) mm\n  E_max,syst {:.1} mm (drive the square again with the correction to measure it after)\n  alpha {:.4} deg, beta {:.4} deg; E_d {:.6}, E_b {:.6}\n  corrected: wheelbase {:.2} mm, D_L {:.3} mm, D_R {:.3} mm (c_L {:.6}, c_R {:.6})\n  report: {}\n",
                path.display(),
                f.cw.runs,
                f.ccw.runs,
                f.cw.x_cg_m * 1e3,
                f.cw.y_cg_m * 1e3,
                f.ccw.x_cg_m * 1e3,
                f.ccw.y_cg_m * 1e3,
                f.e_max_syst_m * 1e3,
                f.alpha_deg,
                f.beta_deg,
                f.e_d,
                f.e_b,
                c.wheelbase_m * 1e3,
                c.left_wheel_diameter_m * 1e3,
                c.right_wheel_diameter_m * 1e3,
                c.c_l,
                c.c_r,
                options.shown(&folder.join("report.json"))
            );
            let diagnostics = if returns.headings_measured {
                Vec::new()
            } else {
                vec!["the returns file has no theta_rad for every row: the headings' figures are not known".to_string()]
            };
            RunResult {
                row,
                text,
                diagnostics,
                error: None,
            }
        }
        Err(error) => {
            row.note = Some(error.to_string());
            RunResult {
                row,
                text: String::new(),
                diagnostics: Vec::new(),
                error: Some(Arc::new(error)),
            }
        }
    }
}

/// Writes the outputs of UMBmark from measured returns into `folder`.
fn write_returns(
    returns: &calibrate::returns::ReturnsCalibration,
    name: &str,
    folder: &Path,
    robot: &RobotParams,
    options: &BatchOptions,
) -> output::OutputResult<()> {
    let path = &returns.source;
    let report = Report::of_returns(returns);
    let json = report.to_json();
    let mut markdown = Vec::new();
    report::markdown::render(&report, name, &mut markdown).expect("writing to a Vec");
    let mut files = vec![("report.json", json.into_bytes()), ("report.md", markdown)];
    let (controller, text) = report::controller::correction_file(
        robot,
        &returns.correction,
        "UMBmark of the measured returns",
        &options.controller_node,
    );
    files.push((controller, text.into_bytes()));
    if let Some(svg) = plots::return_errors_svg(&report, &format!("{name}: measured returns")) {
        let svg = svg.map_err(|source| output::OutputError::Render {
            figure: "return-errors.svg".to_string(),
            source,
        })?;
        files.push(("return-errors.svg", svg.into_bytes()));
    }
    for (file, _) in &files {
        output::refuse_input(&folder.join(file), &[path.to_path_buf()])
            .map_err(output::OutputError::from)?;
    }
    for (file, bytes) in &files {
        output::write_file(&folder.join(file), bytes).map_err(output::OutputError::from)?;
    }
    Ok(())
}

/// Calibrates one run and writes its outputs, and its record
/// (`<out>/<run>/run.json`) whether it failed or not.
pub fn run_one(run: &Run, options: &BatchOptions) -> RunResult {
    with_record(calibrate_run(run, options), options)
}

fn calibrate_run(run: &Run, options: &BatchOptions) -> RunResult {
    let inputs: Vec<PathBuf> = run.inputs.iter().map(|i| i.path.clone()).collect();
    let failed = |error: RunError| {
        let mut row = RunRow::failed(run.name.clone(), inputs.clone(), Some(error.to_string()));
        row.robot_id = fleet::identify(
            &options.robot_ids,
            inputs
                .iter()
                .map(|p| (p.to_str().unwrap_or_default(), &[][..], None)),
        )
        .robot_id;
        RunResult {
            row,
            text: String::new(),
            diagnostics: Vec::new(),
            error: Some(Arc::new(error)),
        }
    };
    let calibration = match calibrate::calibrate(&run.inputs, &options.calibrate) {
        Ok(calibration) => calibration,
        Err(error) => return failed(RunError::Calibrate(error)),
    };
    let folder = options.out.join(&run.name);
    let (report_path, copies) = match write_outputs(run, &calibration, &folder, options) {
        Ok(written) => written,
        Err(error) => return failed(RunError::Output(error)),
    };
    let mut text = Vec::new();
    report::summary(&calibration, &mut text).expect("writing to a Vec");
    writeln!(text, "  report: {}", options.shown(&report_path)).expect("writing to a Vec");
    for copy in &copies {
        writeln!(text, "  recording: {}", options.shown(copy)).expect("writing to a Vec");
    }
    let lost = calibration.lost_something();
    let paths: Vec<String> = calibration
        .run
        .recordings
        .iter()
        .map(|r| r.input.path.display().to_string())
        .collect();
    let identity = fleet::identify(
        &options.robot_ids,
        calibration
            .run
            .recordings
            .iter()
            .zip(&paths)
            .map(|(r, path)| {
                (
                    path.as_str(),
                    &r.summary.metadata[..],
                    r.summary.start_time_ns,
                )
            }),
    );
    let mut diagnostics = report::diagnostics(&calibration);
    diagnostics.extend(identity.warnings);
    let umbmark = calibration.umbmark.as_ref().ok();
    let exact = umbmark.and_then(|u| u.exact.as_ref().ok());
    let drive = calibration.drive.as_ref().ok();
    RunResult {
        row: RunRow {
            name: run.name.clone(),
            inputs,
            robot_id: identity.robot_id,
            recorded: identity.recorded,
            tracked: Tracked::of(&calibration),
            status: if lost { Status::Partial } else { Status::Ok },
            note: lost.then(|| {
                let skipped = calibration.run.skipped.len();
                let mut notes: Vec<String> = calibration
                    .run
                    .warnings
                    .iter()
                    .map(ToString::to_string)
                    .collect();
                if skipped > 0 {
                    notes.insert(0, format!("{skipped} stretches skipped"));
                }
                notes.join("; ")
            }),
            laps_cw: calibration.laps_in(Direction::Cw, false),
            laps_ccw: calibration.laps_in(Direction::Ccw, false),
            e_max_syst_m: umbmark.map(|u| u.figures.e_max_syst_m),
            e_max_syst_after_m: umbmark.map(|u| u.after.figures.e_max_syst_m),
            e_max_syst_after_loo_m: umbmark
                .and_then(|u| u.after.leave_one_out.map(|f| f.e_max_syst_m)),
            held_out_after_m: umbmark.and_then(|u| u.after.held_out.map(|h| h.after_m)),
            e_d: umbmark.map(|u| u.figures.e_d),
            e_b: umbmark.map(|u| u.figures.e_b),
            exact_e_s: exact.map(|e| e.fit.errors.e_s),
            exact_e_max_syst_after_loo_m: exact.map(|e| e.figures_loo.e_max_syst_m),
            exact_refused: umbmark
                .and_then(|u| u.exact.as_ref().err())
                .map(ToString::to_string),
            wheel_noise_m: umbmark
                .and_then(|u| u.wheel_noise.as_ref())
                .map(|f| f.noise.k_right_m.max(f.noise.k_left_m)),
            share_inside_95: umbmark
                .and_then(|u| u.wheel_noise.as_ref())
                .map(|f| f.share_inside_95),
            drive: drive.map(|d| d.errors),
            drive_holdout_after_m: drive.and_then(|d| d.holdout.after_m),
            drive_refused: calibration.drive.as_ref().err().map(ToString::to_string),
            report: Some(Path::new(&run.name).join("report.json")),
        },
        text: String::from_utf8(text).expect("the summary is UTF-8"),
        diagnostics,
        error: None,
    }
}

/// What a run's folder keeps of it (`run.json`): its summary row, its
/// summary text and its diagnostics, from which [`summarize`] rebuilds the
/// batch's summary wherever the run was calibrated.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// The version of this layout.
    pub schema_version: u32,
    /// The run's row of the summary.
    pub row: RunRow,
    /// Its summary for people (empty when it failed).
    pub text: String,
    /// Its warnings.
    pub diagnostics: Vec<String>,
}

/// The version of [`RunRecord`]'s layout.
pub const RUN_RECORD_VERSION: u32 = 1;
/// The name of a run folder's record.
pub const RUN_RECORD: &str = "run.json";

/// `result` with its record written into its folder under `out` (and the
/// folder uploaded, when the outputs go to object storage); a record that
/// cannot be written fails the run.
fn with_record(mut result: RunResult, options: &BatchOptions) -> RunResult {
    let record = RunRecord {
        schema_version: RUN_RECORD_VERSION,
        row: result.row.clone(),
        text: result.text.clone(),
        diagnostics: result.diagnostics.clone(),
    };
    let mut json = serde_json::to_string_pretty(&record).expect("records serialise");
    json.push('\n');
    let folder = options.out.join(&result.row.name);
    let written = output::write_file(&folder.join(RUN_RECORD), json.as_bytes())
        .map_err(output::OutputError::Write)
        .and_then(|_| match &options.upload {
            Some(upload) => upload_folder(&folder, &upload.child(&result.row.name)),
            None => Ok(()),
        });
    for input in &result.row.inputs {
        input::remote::forget(input);
    }
    if let Err(error) = written {
        let error = RunError::Output(error);
        result.row.status = Status::Failed;
        result.row.note = Some(error.to_string());
        result.text.clear();
        result.error = Some(Arc::new(error));
    }
    result
}

/// Uploads the files of `folder` under `to`, each complete or absent, the
/// run's record last (a run folder with its record is whole), and removes
/// the local folder.
pub fn upload_folder(folder: &Path, to: &Location) -> output::OutputResult<()> {
    let mut files: Vec<PathBuf> = walkdir::WalkDir::new(folder)
        .sort_by_file_name()
        .into_iter()
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_file())
        .map(|e| e.into_path())
        .collect();
    files.sort_by_key(|f| f.file_name().is_some_and(|n| n == RUN_RECORD));
    for file in &files {
        let relative = file.strip_prefix(folder).unwrap_or(file);
        let bytes = std::fs::read(file).map_err(|source| {
            output::OutputError::Write(output::WriteError::Io {
                path: file.clone(),
                source,
            })
        })?;
        upload_bytes(bytes, &to.child(&relative.to_string_lossy()))?;
    }
    let _ = std::fs::remove_dir_all(folder);
    Ok(())
}

/// Uploads `bytes` to `target`, complete or absent.
fn upload_bytes(bytes: Vec<u8>, target: &Location) -> output::OutputResult<()> {
    target.put_atomic(bytes).map_err(|source| {
        output::OutputError::Write(output::WriteError::Io {
            path: PathBuf::from(&target.url),
            source,
        })
    })
}

/// Runs every run of a batch in parallel; `done` is called as each
/// finishes. Results come back in the order of `runs`.
pub fn run_all(
    runs: &[Run],
    options: &BatchOptions,
    done: &(dyn Fn(&RunResult) + Sync),
) -> Vec<RunResult> {
    runs.par_iter()
        .map(|run| {
            let result = run_one(run, options);
            done(&result);
            result
        })
        .collect()
}

/// Writes the summary of a batch into the output folder: `summary.json`
/// and `summary.md` (the runs by name, whatever order they ran in) and,
/// when runs name their robot, `fleet.md` and `trends.svg`; each also to
/// `upload` when the outputs go to object storage.
pub fn write_summary<'a>(
    rows: impl IntoIterator<Item = &'a RunRow>,
    out: &Path,
    upload: Option<&Location>,
) -> output::OutputResult<()> {
    let mut rows: Vec<&RunRow> = rows.into_iter().collect();
    rows.sort_by(|a, b| a.name.cmp(&b.name));
    let json = serde_json::json!({ "schema_version": 1, "runs": rows });
    let mut text = serde_json::to_string_pretty(&json).expect("rows serialise");
    text.push('\n');
    let mut md = Vec::new();
    render_summary_markdown(&rows, &mut md).expect("writing to a Vec");
    let mut files = vec![("summary.json", text.into_bytes()), ("summary.md", md)];
    let (robots, unnamed) = fleet::by_robot(rows.iter().copied());
    if !robots.is_empty() {
        let mut fleet_md = Vec::new();
        report::fleet::render(&robots, &unnamed, &mut fleet_md).expect("writing to a Vec");
        files.push(("fleet.md", fleet_md));
        if let Some(svg) = plots::trends_svg(&robots) {
            let svg = svg.map_err(|source| output::OutputError::Render {
                figure: "trends.svg".to_string(),
                source,
            })?;
            files.push(("trends.svg", svg.into_bytes()));
        }
    }
    for (name, bytes) in files {
        output::write_file(&out.join(name), &bytes)?;
        if let Some(upload) = upload {
            upload_bytes(bytes, &upload.child(name))?;
        }
    }
    Ok(())
}

/// One shard of a batch split over `count` machines (`--shard K/N`, K from
/// 0): the runs whose name's CRC-32 (IEEE, as `zlib.crc32`) leaves `index`
/// divided by `count`. A run stays in its shard when recordings are added
/// or removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, from 0.
    pub index: u32,
    /// N.
    pub count: u32,
}

impl Shard {
    /// Whether the run named `name` is in this shard.
    pub fn holds(&self, name: &str) -> bool {
        crc32fast::hash(name.as_bytes()) % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("{text:?}: a shard is K/N, K from 0 to N - 1 (0/4 to 3/4)");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Why the run folders of a batch cannot be merged.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum SummarizeError {
    /// A folder or record cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A record is not a run record.
    #[error("{path}: not a run record: {reason}")]
    Record { path: PathBuf, reason: String },
    /// A folder holds no run folder.
    #[error("{path}: no run folder (a folder with {RUN_RECORD}) in it")]
    NoRuns { path: PathBuf },
    /// Two folders hold a run of the same name.
    #[error("run {name} is in both {first} and {second}: merge each run once")]
    Duplicate {
        name: String,
        first: PathBuf,
        second: PathBuf,
    },
}

/// The run records under `folders`: each folder is a run folder (it holds
/// `run.json`) or holds run folders. Sorted by run name; a run found twice
/// is an error.
pub fn read_run_records(folders: &[PathBuf]) -> Result<Vec<RunRecord>, SummarizeError> {
    let mut found: std::collections::BTreeMap<String, (PathBuf, RunRecord)> = Default::default();
    for folder in folders {
        let records = if input::remote::is_remote(folder) {
            remote_records(folder)?
        } else {
            local_records(folder)?
        };
        if records.is_empty() {
            return Err(SummarizeError::NoRuns {
                path: folder.clone(),
            });
        }
        for (path, bytes) in records {
            let record: RunRecord =
                serde_json::from_slice(&bytes).map_err(|e| SummarizeError::Record {
                    path: path.clone(),
                    reason: e.to_string(),
                })?;
            if record.schema_version != RUN_RECORD_VERSION {
                return Err(SummarizeError::Record {
                    path,
                    reason: format!(
                        "schema_version {} (this umbmark reads {RUN_RECORD_VERSION})",
                        record.schema_version
                    ),
                });
            }
            let name = record.row.name.clone();
            if let Some((first, _)) = found.get(&name) {
                return Err(SummarizeError::Duplicate {
                    name,
                    first: first.clone(),
                    second: path,
                });
            }
            found.insert(name, (path, record));
        }
    }
    Ok(found.into_values().map(|(_, record)| record).collect())
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> SummarizeError {
    let path = path.to_path_buf();
    move |source| SummarizeError::Io { path, source }
}

/// The run records of a local folder: its own, or its run folders'.
fn local_records(folder: &Path) -> Result<Vec<(PathBuf, Vec<u8>)>, SummarizeError> {
    let mut paths = Vec::new();
    if folder.join(RUN_RECORD).is_file() {
        paths.push(folder.join(RUN_RECORD));
    } else {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(folder)
            .map_err(io_error(folder))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io_error(folder))?;
        entries.sort();
        paths.extend(
            entries
                .into_iter()
                .map(|e| e.join(RUN_RECORD))
                .filter(|r| r.is_file()),
        );
    }
    paths
        .into_iter()
        .map(|path| {
            let bytes = std::fs::read(&path).map_err(io_error(&path))?;
            Ok((path, bytes))
        })
        .collect()
}

/// The run records under a prefix in object storage: its own, or its run
/// folders' (one level down).
fn remote_records(prefix: &Path) -> Result<Vec<(PathBuf, Vec<u8>)>, SummarizeError> {
    let base = format!("{}/", prefix.to_string_lossy().trim_end_matches('/'));
    let location = Location::parse(&base).map_err(io_error(prefix))?;
    let urls = location.list(&[RUN_RECORD]).map_err(io_error(prefix))?;
    let own = format!("{base}{RUN_RECORD}");
    let chosen: Vec<String> = if urls.contains(&own) {
        vec![own]
    } else {
        urls.into_iter()
            .filter(|u| {
                u.strip_prefix(&base).is_some_and(|rest| {
                    rest.matches('/').count() == 1 && rest.ends_with(&format!("/{RUN_RECORD}"))
                })
            })
            .collect()
    };
    chosen
        .into_iter()
        .map(|url| {
            let path = PathBuf::from(&url);
            let bytes = Location::parse(&url)
                .and_then(|l| l.get())
                .map_err(io_error(&path))?;
            Ok((path, bytes))
        })
        .collect()
}

/// The rows of an earlier summary: its `summary.json`, or a folder holding
/// one (`check --baseline`).
pub fn read_summary(path: &Path) -> Result<Vec<RunRow>, SummarizeError> {
    #[derive(serde::Deserialize)]
    struct Summary {
        schema_version: u32,
        runs: Vec<RunRow>,
    }
    let is_json = path.extension().is_some_and(|e| e == "json");
    let file = if is_json {
        path.to_path_buf()
    } else {
        PathBuf::from(format!(
            "{}/summary.json",
            path.to_string_lossy().trim_end_matches('/')
        ))
    };
    let bytes = if input::remote::is_remote(&file) {
        Location::parse(&file.to_string_lossy()).and_then(|l| l.get())
    } else {
        std::fs::read(&file)
    }
    .map_err(io_error(&file))?;
    let summary: Summary = serde_json::from_slice(&bytes).map_err(|e| SummarizeError::Record {
        path: file.clone(),
        reason: format!("not an umbmark summary: {e}"),
    })?;
    if summary.schema_version != 1 {
        return Err(SummarizeError::Record {
            path: file,
            reason: format!(
                "summary schema_version {} (this umbmark reads 1)",
                summary.schema_version
            ),
        });
    }
    Ok(summary.runs)
}

/// The results of the runs recorded under `folders` (see
/// [`read_run_records`]), as the batch that calibrated them returned them.
pub fn summarize(folders: &[PathBuf]) -> Result<Vec<RunResult>, SummarizeError> {
    Ok(read_run_records(folders)?
        .into_iter()
        .map(|record| RunResult {
            error: (record.row.status == Status::Failed).then(|| {
                Arc::new(RunError::Recorded(
                    record.row.note.clone().unwrap_or_default(),
                ))
            }),
            row: record.row,
            text: record.text,
            diagnostics: record.diagnostics,
        })
        .collect())
}

fn render_summary_markdown(rows: &[&RunRow], out: &mut impl Write) -> std::io::Result<()> {
    let mm = |m: Option<f64>| m.map_or("-".to_string(), |m| format!("{:.1}", m * 1e3));
    let ratio = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
    writeln!(out, "# UMBmark summary\n")?;
    writeln!(
        out,
        "| run | laps cw | laps ccw | E_max,syst (mm) | after (mm) | after, leave-one-out (mm) | E_d | E_b | exact: E_s | exact: after, leave-one-out (mm) | drive: E_d | drive: E_b | drive: E_s | drive: held out per 10 m (mm) | status | note |"
    )?;
    writeln!(
        out,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"
    )?;
    for row in rows {
        writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            row.name,
            row.laps_cw,
            row.laps_ccw,
            mm(row.e_max_syst_m),
            mm(row.e_max_syst_after_m),
            mm(row.e_max_syst_after_loo_m),
            ratio(row.e_d),
            ratio(row.e_b),
            ratio(row.exact_e_s),
            mm(row.exact_e_max_syst_after_loo_m),
            ratio(row.drive.map(|d| d.e_d)),
            ratio(row.drive.map(|d| d.e_b)),
            ratio(row.drive.map(|d| d.e_s)),
            mm(row.drive_holdout_after_m),
            match row.status {
                Status::Ok => "ok",
                Status::Partial => "partial",
                Status::Failed => "failed",
            },
            row.note.as_deref().unwrap_or("").replace('|', "\\|")
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_by_the_names_crc() {
        let shard: Shard = "2/4".parse().unwrap();
        assert_eq!(shard, Shard { index: 2, count: 4 });
        assert_eq!(shard.to_string(), "2/4");
        for bad in ["4/4", "1/0", "-1/4", "1", "a/b", "1/4/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        // CRC-32's check value: crc32("123456789") = 0xCBF43926, as zlib has it.
        assert_eq!(0xCBF4_3926_u32 % 1000, 262);
        assert!(
            Shard {
                index: 262,
                count: 1000
            }
            .holds("123456789")
        );
        // Every name is in exactly one shard.
        for name in ["a", "run-2", "robot-7_2026-12-01", ""] {
            let holding = (0..7)
                .filter(|&index| Shard { index, count: 7 }.holds(name))
                .count();
            assert_eq!(holding, 1, "{name}");
        }
    }

    #[test]
    fn a_row_survives_its_record() {
        let row = RunRow {
            e_d: Some(1.000_123_456_789_012_3),
            e_max_syst_m: Some(0.1 + 0.2),
            robot_id: Some("r7".into()),
            recorded: Some("2026-12-01T10:00:00Z".into()),
            ..RunRow::failed("run".into(), vec![PathBuf::from("s3://b/k.mcap")], None)
        };
        let json = serde_json::to_string(&row).unwrap();
        let back: RunRow = serde_json::from_str(&json).unwrap();
        assert_eq!(back, row);
        assert_eq!(back.e_d.unwrap().to_bits(), row.e_d.unwrap().to_bits());
    }
}
