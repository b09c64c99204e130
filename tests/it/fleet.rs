//! Fleets (issue 18): a batch split in shards and merged is the batch of one
//! machine; robots are followed over time; a robot whose calibration moved
//! since its baseline fails the check.

use std::{
    collections::BTreeSet,
    path::{Path, PathBuf},
};

use umbmark::simulate::SimConfig;

use crate::common::{assert_exit, simulated, text, umbmark};

const ROBOTS: usize = 5;
const DAY_NS: i64 = 86_400_000_000_000;

/// A small square test of robot `robot` on day `day` (from 2026-01-01),
/// its `E_d` off by `e_d`.
fn square(robot: usize, day: i64, e_d: f64) -> SimConfig {
    SimConfig {
        laps: "2cw,2ccw".into(),
        e_d,
        e_b: 1.004,
        square_side_m: 1.0,
        encoder_hz: 20.0,
        ground_truth_hz: 10.0,
        lap_pause_s: 1.0,
        slip_per_leg: 0.0,
        slip_per_turn: 0.0,
        ground_truth_noise_m: 0.0,
        ground_truth_noise_rad: 0.0,
        robot_id: format!("r{robot}"),
        start_time_ns: SimConfig::default().start_time_ns + day * DAY_NS,
        seed: (robot as u64) * 1000 + day as u64,
        ..SimConfig::default()
    }
}

/// `E_d` of robot `robot`: 1.000 to 1.004 across the fleet.
fn e_d(robot: usize) -> f64 {
    1.0 + 0.001 * robot as f64
}

/// `count` recordings in `dir`: robot `k % 5` on day `k / 5`.
fn recordings(dir: &Path, count: usize) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..count {
        let robot = k % ROBOTS;
        let day = (k / ROBOTS) as i64;
        simulated(
            dir,
            &format!("r{robot}-day{day:02}.mcap"),
            &square(robot, day, e_d(robot)),
        );
    }
    dir.to_path_buf()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The run folders (names) under `out`.
fn run_folders(out: &Path) -> BTreeSet<String> {
    std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("run.json").is_file())
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect()
}

fn same_file(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

#[test]
fn a_batch_in_four_shards_merges_into_the_batch_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let bags = recordings(&dir.path().join("bags"), 100);
    let one = dir.path().join("one");
    let judged = [
        "--report-only",
        "--max-ed-deviation",
        "0.0025",
        "--min-laps-per-direction",
        "2",
    ];
    let mut args = vec!["check", path(&bags), "--out", path(&one)];
    args.extend(judged);
    let one_junit = dir.path().join("one.xml");
    args.extend(["--junit", path(&one_junit)]);
    let whole = umbmark(&args);
    // Robots r3 and r4 are off by more than the limit.
    assert_exit(&whole, 1);

    let shards: Vec<PathBuf> = (0..4)
        .map(|k| dir.path().join(format!("shard-{k}")))
        .collect();
    for (k, out) in shards.iter().enumerate() {
        let shard = format!("{k}/4");
        let mut args = vec!["check", path(&bags), "--out", path(out), "--shard", &shard];
        args.extend(judged);
        let output = umbmark(&args);
        assert!(
            matches!(output.status.code(), Some(0 | 1)),
            "{}",
            text(&output.stderr)
        );
        assert!(
            !out.join("summary.json").exists(),
            "a shard writes no summary"
        );
    }
    // The shards split the runs: each run in exactly one, none left out.
    let mut seen = BTreeSet::new();
    for out in &shards {
        let runs = run_folders(out);
        assert!(
            runs.len() >= 10,
            "{}: {} runs of 100",
            out.display(),
            runs.len()
        );
        for run in runs {
            same_file(
                &out.join(&run).join("report.json"),
                &one.join(&run).join("report.json"),
            );
            assert!(seen.insert(run.clone()), "{run} is in two shards");
        }
    }
    assert_eq!(seen, run_folders(&one));
    assert_eq!(seen.len(), 100);

    let merged = dir.path().join("merged");
    let merged_junit = dir.path().join("merged.xml");
    let mut args = vec!["summarize"];
    args.extend(shards.iter().map(|s| path(s)));
    args.extend(["--out", path(&merged), "--junit", path(&merged_junit)]);
    args.extend(judged.iter().filter(|a| **a != "--report-only"));
    let summarized = umbmark(&args);
    assert_exit(&summarized, 1);
    for file in ["summary.json", "summary.md", "fleet.md", "trends.svg"] {
        same_file(&one.join(file), &merged.join(file));
    }
    same_file(&one_junit, &merged_junit);
    let verdicts = |o: &std::process::Output| -> BTreeSet<String> {
        text(&o.stdout)
            .lines()
            .filter(|l| l.starts_with("pass: ") || l.starts_with("FAIL: "))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(verdicts(&whole), verdicts(&summarized));
    assert_eq!(
        verdicts(&whole)
            .iter()
            .filter(|l| l.starts_with("FAIL: r3-") || l.starts_with("FAIL: r4-"))
            .count(),
        40,
        "{}",
        text(&whole.stdout)
    );

    // The fleet: five robots, twenty runs each, in time order.
    let fleet = std::fs::read_to_string(one.join("fleet.md")).unwrap();
    assert!(
        fleet.contains("5 robots, 100 runs; 0 runs name no robot"),
        "{fleet}"
    );
    for robot in 0..ROBOTS {
        let section = fleet
            .split(&format!("\n## r{robot}\n"))
            .nth(1)
            .unwrap_or_else(|| panic!("no section for r{robot}:\n{fleet}"));
        let day0 = section
            .find(&format!("| r{robot}-day00 | 2026-01-01T"))
            .unwrap();
        let day19 = section
            .find(&format!("| r{robot}-day19 | 2026-01-20T"))
            .unwrap();
        assert!(day0 < day19, "{section}");
    }
    let svg = std::fs::read_to_string(one.join("trends.svg")).unwrap();
    for robot in 0..ROBOTS {
        assert!(
            svg.contains(&format!(">\nr{robot}\n</text>")),
            "r{robot} is not in the legend"
        );
    }
}

#[test]
fn a_robot_whose_calibration_moved_since_its_baseline_fails() {
    let dir = tempfile::tempdir().unwrap();
    let before = recordings(&dir.path().join("before"), 10);
    let old = dir.path().join("old");
    let output = umbmark(&[
        "calibrate",
        path(&before),
        "--report-only",
        "--out",
        path(&old),
    ]);
    assert_exit(&output, 0);
    // A month later, r2's wheels wore: E_d moved by 0.003.
    let after = dir.path().join("after");
    std::fs::create_dir_all(&after).unwrap();
    for robot in 0..ROBOTS {
        let moved = if robot == 2 { 0.003 } else { 0.0 };
        simulated(
            &after,
            &format!("r{robot}-day40.mcap"),
            &square(robot, 40, e_d(robot) + moved),
        );
    }
    let new = dir.path().join("new");
    let junit = dir.path().join("drift.xml");
    let output = umbmark(&[
        "check",
        path(&after),
        "--report-only",
        "--out",
        path(&new),
        "--baseline",
        path(&old.join("summary.json")),
        "--max-ed-drift",
        "0.001",
        "--junit",
        path(&junit),
    ]);
    assert_exit(&output, 1);
    let stdout = text(&output.stdout);
    let failed: Vec<&str> = stdout.lines().filter(|l| l.starts_with("FAIL: ")).collect();
    assert_eq!(failed.len(), 1, "{stdout}");
    let line = failed[0];
    for part in [
        "robot r2: E_d moved by +0.00",
        "(r2-day01, 2026-01-02T",
        "(r2-day40, 2026-02-10T",
        "more than max_ed_drift = 0.001",
    ] {
        assert!(line.contains(part), "{part:?} is not in {line:?}");
    }
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.starts_with("pass: robot r"))
            .count(),
        4,
        "{stdout}"
    );
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(
        xml.contains(r#"classname="r2""#) && xml.contains(r#"failures="1""#),
        "{xml}"
    );

    // A drift threshold without a baseline is refused before any work.
    let output = umbmark(&[
        "check",
        path(&after),
        "--out",
        path(&new),
        "--max-ed-drift",
        "0.001",
    ]);
    assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("--baseline"),
        "{}",
        text(&output.stderr)
    );
}

#[test]
fn summarize_refuses_a_run_found_twice_and_a_folder_without_runs() {
    let dir = tempfile::tempdir().unwrap();
    let bags = recordings(&dir.path().join("bags"), 2);
    let out = dir.path().join("out");
    assert_exit(
        &umbmark(&[
            "calibrate",
            path(&bags),
            "--report-only",
            "--out",
            path(&out),
        ]),
        0,
    );
    let copy = dir.path().join("copy");
    std::fs::create_dir_all(copy.join("r0-day00")).unwrap();
    std::fs::copy(
        out.join("r0-day00/run.json"),
        copy.join("r0-day00/run.json"),
    )
    .unwrap();
    let merged = dir.path().join("merged");
    let output = umbmark(&["summarize", path(&out), path(&copy), "--out", path(&merged)]);
    assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("run r0-day00 is in both") && stderr.contains("copy"),
        "{stderr}"
    );
    let output = umbmark(&["summarize", path(&bags), "--out", path(&merged)]);
    assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("no run folder"),
        "{}",
        text(&output.stderr)
    );
    assert!(!merged.exists(), "nothing is written");
    // A run folder alone is a batch of one.
    let output = umbmark(&[
        "summarize",
        path(&out.join("r0-day00")),
        "--out",
        path(&merged),
    ]);
    assert_exit(&output, 0);
    assert!(merged.join("summary.json").is_file());
}

/// The fenced code blocks of `lang` in `doc`, in order.
fn blocks(doc: &str, lang: &str) -> Vec<String> {
    let fence = format!("```{lang}\n");
    doc.split(&fence)
        .skip(1)
        .map(|rest| rest.split("```").next().unwrap().to_string())
        .collect()
}

/// A doc of `docs/`, its `/data/` paths moved under `data`.
fn doc(name: &str, data: &Path) -> String {
    std::fs::read_to_string(crate::common::root().join("docs").join(name))
        .unwrap()
        .replace("/data/", &format!("{}/", data.display()))
}

/// Runs `script` with `sh -c` once per entry of `envs`, all at once (as the
/// engine's workers would), with the `umbmark` binary on the `PATH`.
fn run_at_once(shell: &str, script: &str, envs: &[Vec<(&str, String)>]) {
    let bin = Path::new(env!("CARGO_BIN_EXE_umbmark")).parent().unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let children: Vec<_> = envs
        .iter()
        .map(|env| {
            std::process::Command::new(shell)
                .args(["-c", script])
                .env("PATH", &path)
                .envs(env.iter().map(|(k, v)| (k, v)))
                .output()
                .unwrap()
        })
        .collect();
    for output in children {
        assert!(
            output.status.success(),
            "{script}: {}",
            text(&output.stderr)
        );
    }
}

/// The merge step of a doc: its `umbmark summarize` line.
fn merge_step(doc: &str) -> String {
    blocks(doc, "sh")
        .iter()
        .flat_map(|b| b.lines().map(str::to_string).collect::<Vec<_>>())
        .find(|l| l.starts_with("umbmark summarize"))
        .expect("the doc merges with umbmark summarize")
}

/// Each engine's example in `docs/`, run in its local form (N processes
/// at once), gives the summary of one machine.
#[test]
fn the_docs_shard_examples_give_the_summary_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let bags = recordings(&root.join("recordings"), 12);
    let engines = ["kubernetes.md", "slurm.md", "gnu-parallel.md"];
    for engine in engines {
        let data = root.join(engine.trim_end_matches(".md"));
        std::fs::create_dir_all(&data).unwrap();
        // The same recordings under each engine's /data/bags.
        std::os::unix::fs::symlink(&bags, data.join("bags")).unwrap();
        let doc = doc(engine, &data);
        // One machine, the same inputs (the summary names them).
        let one = data.join("one");
        let input = data.join("bags");
        assert_exit(
            &umbmark(&[
                "calibrate",
                path(&input),
                "--report-only",
                "--out",
                path(&one),
            ]),
            0,
        );
        match engine {
            "kubernetes.md" => {
                let job: serde_yaml_ng::Value =
                    serde_yaml_ng::from_str(&blocks(&doc, "yaml")[0]).unwrap();
                let completions = job["spec"]["completions"].as_u64().unwrap();
                let container = &job["spec"]["template"]["spec"]["containers"][0];
                assert_eq!(container["command"][0], "sh");
                let script = container["args"][0].as_str().unwrap();
                let envs: Vec<_> = (0..completions)
                    .map(|k| vec![("JOB_COMPLETION_INDEX", k.to_string())])
                    .collect();
                run_at_once("sh", script, &envs);
            }
            "slurm.md" => {
                let script = &blocks(&doc, "bash")[0];
                let array = script
                    .lines()
                    .find_map(|l| l.strip_prefix("#SBATCH --array="))
                    .unwrap();
                let (first, last) = array.split_once('-').unwrap();
                let ids: Vec<u32> = (first.parse().unwrap()..=last.parse().unwrap()).collect();
                let envs: Vec<_> = ids
                    .iter()
                    .map(|k| {
                        vec![
                            ("SLURM_ARRAY_TASK_ID", k.to_string()),
                            ("SLURM_ARRAY_TASK_COUNT", ids.len().to_string()),
                        ]
                    })
                    .collect();
                run_at_once("bash", script, &envs);
            }
            _ => {
                let line = blocks(&doc, "sh")[0].trim().to_string();
                let (command, values) = line.split_once(" ::: ").unwrap();
                let command = command
                    .strip_prefix("parallel --jobs 4 ")
                    .expect("parallel --jobs 4 COMMAND ::: VALUES");
                // GNU parallel's {} is each value; the jobs run at once.
                let values: Vec<&str> = values.split_whitespace().collect();
                assert_eq!(values.len(), 4);
                let scripts: Vec<String> =
                    values.iter().map(|v| command.replace("{}", v)).collect();
                std::thread::scope(|s| {
                    for script in &scripts {
                        s.spawn(|| run_at_once("sh", script, &[vec![]]));
                    }
                });
            }
        }
        run_at_once("sh", &merge_step(&doc), &[vec![]]);
        for file in ["summary.json", "summary.md", "fleet.md", "trends.svg"] {
            same_file(&one.join(file), &data.join("out").join(file));
        }
    }
}
