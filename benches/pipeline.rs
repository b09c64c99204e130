//! The performance harness: generates large recordings, then runs
//! side by side the bare streaming read (the `mcap` crate's reader iterating
//! every message), the bare copy (every record read and written again with
//! the same compression), and `umbmark calibrate` with and without the MCAP
//! write-back; prints the ratios and peak memory.
//!
//! First, on one recording of 20 laps at 1 kHz, the ratios the targets are
//! set in: `calibrate` on all threads and on one against the bare read and
//! copy, against the Python readers decoding the same channels (when
//! `.ci/python-checks` has installed them), and peak memory; then the table
//! of every recording.
//!
//! Run with `cargo bench --bench pipeline` (`-- --quick` for small files,
//! `-- --headline` for the first table only).
//! The recordings are cached in `target/bench-data/`.

use std::{
    collections::BTreeMap,
    io::{BufReader, BufWriter, Read},
    path::{Path, PathBuf},
    process::Command,
    time::{Duration, Instant},
};

use umbmark::{
    output,
    simulate::{SimConfig, simulate},
};

fn data_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn binary() -> PathBuf {
    // The release binary, built by `cargo bench` alongside this harness.
    let status = Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "--bin", "umbmark"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .unwrap();
    assert!(status.success());
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/release/umbmark")
}

/// A recording of `laps` laps with 1 kHz encoders and 100 Hz ground truth.
fn long_recording(name: &str, laps: usize) -> PathBuf {
    let path = data_dir().join(format!("{name}.mcap"));
    if !path.exists() {
        let half = laps / 2;
        let config = SimConfig {
            laps: format!("{half}cw,{half}ccw"),
            e_d: 1.0015,
            e_b: 1.012,
            encoder_hz: 1000.0,
            ground_truth_hz: 100.0,
            ground_truth_noise_m: 0.0003,
            slip_per_leg: 0.0005,
            ..SimConfig::default()
        };
        eprintln!("generating {} ({laps} laps at 1 kHz)...", path.display());
        let simulation = simulate(&config).unwrap();
        simulation.write(&path).unwrap();
    }
    path
}

/// A recording where a camera channel holds over 90% of the bytes: the
/// laps of a simulation plus 100 kB incompressible images at 10 Hz. With
/// `segregated`, images and the other channels go to different chunks (as
/// recorders that buffer per channel write them), so the index tells which
/// chunks the calibration can leave closed.
fn heavy_recording(segregated: bool) -> PathBuf {
    let name = if segregated {
        "heavy-segregated"
    } else {
        "heavy-interleaved"
    };
    let path = data_dir().join(format!("{name}.mcap"));
    if path.exists() {
        return path;
    }
    eprintln!("generating {}...", path.display());
    let simulation = simulate(&SimConfig {
        laps: "2cw,2ccw".into(),
        encoder_hz: 1000.0,
        ground_truth_hz: 100.0,
        ..SimConfig::default()
    })
    .unwrap();
    let plain = data_dir().join(format!("{name}-plain.mcap"));
    simulation.write(&plain).unwrap();
    let file = std::fs::File::create(&path).unwrap();
    let mut out = output::mcap_options().create(BufWriter::new(file)).unwrap();
    let image_schema = out.add_schema("Image", "jsonschema", b"{}").unwrap();
    let camera = out
        .add_channel(
            image_schema,
            "/camera/image",
            "application/octet-stream",
            &BTreeMap::new(),
        )
        .unwrap();
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut image = vec![0_u8; 100_000];
    let start = simulation.encoders[0].time_ns as u64;
    let mut next_image = start;
    let mut channels = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    let mut second = start / 1_000_000_000;
    let mut pending_images = Vec::new();
    let mut flush_images = |out: &mut mcap::Writer<BufWriter<std::fs::File>>,
                            times: &mut Vec<u64>,
                            image: &mut Vec<u8>| {
        for &t in times.iter() {
            for byte in image.iter_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *byte = state as u8;
            }
            out.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: camera,
                    sequence: 0,
                    log_time: t,
                    publish_time: t,
                },
                image,
            )
            .unwrap();
        }
        times.clear();
    };
    for message in
        mcap::io::MessageReader::new(BufReader::new(std::fs::File::open(&plain).unwrap()))
    {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        let schema_id = *schemas.entry(schema.name.clone()).or_insert_with(|| {
            out.add_schema(&schema.name, &schema.encoding, &schema.data)
                .unwrap()
        });
        let channel_id = *channels
            .entry(message.channel.topic.clone())
            .or_insert_with(|| {
                out.add_channel(
                    schema_id,
                    &message.channel.topic,
                    &message.channel.message_encoding,
                    &BTreeMap::new(),
                )
                .unwrap()
            });
        while next_image <= message.log_time {
            pending_images.push(next_image);
            next_image += 100_000_000;
        }
        if segregated {
            if message.log_time / 1_000_000_000 != second {
                second = message.log_time / 1_000_000_000;
                out.flush().unwrap();
                flush_images(&mut out, &mut pending_images, &mut image);
                out.flush().unwrap();
            }
        } else {
            flush_images(&mut out, &mut pending_images, &mut image);
        }
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: message.sequence,
                log_time: message.log_time,
                publish_time: message.publish_time,
            },
            &message.data,
        )
        .unwrap();
    }
    flush_images(&mut out, &mut pending_images, &mut image);
    for record in umbmark::input::summarize(&plain).unwrap().metadata {
        out.write_metadata(&mcap::records::Metadata {
            name: record.0,
            metadata: record.1,
        })
        .unwrap();
    }
    out.finish().unwrap();
    std::fs::remove_file(plain).unwrap();
    path
}

/// The bare streaming read: the `mcap` crate's reader over every message.
fn bare_read(path: &Path) -> Duration {
    let started = Instant::now();
    let mut bytes = 0_usize;
    for message in mcap::io::MessageReader::new(BufReader::with_capacity(
        1 << 20,
        std::fs::File::open(path).unwrap(),
    )) {
        bytes += message.unwrap().data.len();
    }
    std::hint::black_box(bytes);
    started.elapsed()
}

/// The bare copy: every record read and written again, same compression.
fn bare_copy(path: &Path) -> Duration {
    let out = data_dir().join("copy.mcap");
    let started = Instant::now();
    let mut writer = output::mcap_options()
        .create(BufWriter::with_capacity(
            1 << 20,
            std::fs::File::create(&out).unwrap(),
        ))
        .unwrap();
    let mut reader = mcap::sans_io::LinearReader::new();
    let mut file = std::fs::File::open(path).unwrap();
    while let Some(event) = reader.next_event() {
        match event.unwrap() {
            mcap::sans_io::LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).unwrap();
                reader.notify_read(n);
            }
            mcap::sans_io::LinearReadEvent::Record { opcode, data } => {
                use mcap::records::Record;
                match mcap::parse_record(opcode, data).unwrap() {
                    Record::Schema { header, data } => {
                        writer
                            .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                            .unwrap();
                    }
                    Record::Channel(c) => {
                        writer
                            .add_channel_with_id(
                                c.id,
                                c.schema_id,
                                &c.topic,
                                &c.message_encoding,
                                &c.metadata,
                            )
                            .unwrap();
                    }
                    Record::Message { header, data } => {
                        writer.write_to_known_channel(&header, &data).unwrap()
                    }
                    Record::Metadata(m) => writer.write_metadata(&m).unwrap(),
                    _ => {}
                }
            }
        }
    }
    writer.finish().unwrap();
    let elapsed = started.elapsed();
    std::fs::remove_file(out).unwrap();
    elapsed
}

/// Runs the binary; returns the wall time and its peak resident memory (MiB).
fn run(binary: &Path, args: &[&str], threads: Option<usize>) -> (Duration, f64) {
    let mut command = Command::new(binary);
    command.args(args).stdout(std::process::Stdio::null());
    if let Some(threads) = threads {
        command.env("RAYON_NUM_THREADS", threads.to_string());
    }
    let started = Instant::now();
    // Reaped by wait4 below, which also gives its peak memory.
    #[allow(clippy::zombie_processes)]
    let child = command.spawn().unwrap();
    let mut status = 0;
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on our own child with valid pointers.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    let elapsed = started.elapsed();
    assert_eq!(pid, child.id() as i32);
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{args:?} failed"
    );
    (elapsed, usage.ru_maxrss as f64 / 1024.0)
}

fn best<T>(n: usize, mut f: impl FnMut() -> (Duration, T)) -> (Duration, T) {
    (0..n).map(|_| f()).min_by_key(|(d, _)| *d).unwrap()
}

fn mib(path: &Path) -> f64 {
    std::fs::metadata(path).unwrap().len() as f64 / (1 << 20) as f64
}

/// Generates the recordings in a child process, so this process stays
/// small: a child spawned from it starts with its peak resident memory,
/// which would otherwise show as the measured binary's.
fn generate_apart() {
    let status = Command::new(std::env::current_exe().unwrap())
        .args(std::env::args().skip(1))
        .arg("--generate")
        .status()
        .unwrap();
    assert!(status.success(), "generating the recordings failed");
}

/// The Python interpreter with the `mcap` readers: `UMBMARK_BENCH_PYTHON`,
/// else the virtualenv `.ci/python-checks` installs.
fn python() -> Option<PathBuf> {
    std::env::var_os("UMBMARK_BENCH_PYTHON")
        .map(PathBuf::from)
        .or_else(|| {
            Some(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/ci-python/bin/python"))
        })
        .filter(|p| p.exists())
}

/// The Python readers decoding every encoder and ground-truth message.
fn python_decode(python: &Path, path: &Path) -> Duration {
    let output = Command::new(python)
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/python_decode.py"))
        .arg(path)
        .args(["/wheel_encoders", "/ground_truth"])
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let printed = String::from_utf8(output.stdout).unwrap();
    let seconds: f64 = printed.split_whitespace().nth(1).unwrap().parse().unwrap();
    Duration::from_secs_f64(seconds)
}

/// The ratios the targets are set in, on one recording, side by side: all
/// threads and one, against the bare read and copy, the Python readers,
/// and the peak memory.
fn headline_ratios(binary: &Path, path: &Path, out: &str, runs: usize) {
    let file = path.to_str().unwrap();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (read, ()) = best(runs, || (bare_read(path), ()));
    let (copy, ()) = best(runs, || (bare_copy(path), ()));
    let report_only = ["calibrate", file, "--report-only", "--out", out];
    let write_back = ["calibrate", file, "--out", out];
    let (report_all, rss_all) = best(runs, || run(binary, &report_only, None));
    let (report_one, rss_one) = best(runs, || run(binary, &report_only, Some(1)));
    let (full_all, rss_full) = best(runs, || run(binary, &write_back, None));
    let (full_one, _) = best(runs, || run(binary, &write_back, Some(1)));
    println!(
        "{} ({:.0} MiB), {threads} threads; bare read {:.3} s, bare copy {:.3} s",
        path.file_name().unwrap().to_string_lossy(),
        mib(path),
        read.as_secs_f64(),
        copy.as_secs_f64()
    );
    println!();
    println!("| | seconds | ratio | target |");
    println!("|---|---:|---:|---:|");
    let row = |label: &str, time: Duration, base: Duration, target: &str| {
        println!(
            "| {label} | {:.3} | {:.2} | {target} |",
            time.as_secs_f64(),
            time.as_secs_f64() / base.as_secs_f64()
        );
    };
    row(
        "`calibrate --report-only` / bare read",
        report_all,
        read,
        "≤ 1.0",
    );
    row(
        "the same on one thread / bare read",
        report_one,
        read,
        "≤ 1.5",
    );
    row(
        "`calibrate` with write-back / bare copy",
        full_all,
        copy,
        "≤ 1.3",
    );
    row("the same on one thread / bare copy", full_one, copy, "");
    match python() {
        Some(python) => {
            let (decode, ()) = best(runs, || (python_decode(&python, path), ()));
            println!(
                "| Python readers, decode only (`benches/python_decode.py`) | {:.3} | umbmark {:.1} x faster | ≥ 40 x |",
                decode.as_secs_f64(),
                decode.as_secs_f64() / report_all.as_secs_f64()
            );
        }
        None => println!(
            "| Python readers | not measured: run `bash .ci/python-checks` (or set UMBMARK_BENCH_PYTHON) | | |"
        ),
    }
    println!(
        "| peak memory (MiB): report-only, one thread, write-back | {rss_all:.1}, {rss_one:.1}, {rss_full:.1} | | < 64 |"
    );
    println!();
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let generate = std::env::args().any(|a| a == "--generate");
    if !generate {
        generate_apart();
    }
    if std::env::args().any(|a| a == "--huge") {
        // Peak memory on a 1 GiB recording (600 laps at 1 kHz, about 7.5 hours).
        let path = long_recording("huge-600", 600);
        if generate {
            return;
        }
        let binary = binary();
        let out = data_dir().join("out");
        for args in [vec!["--report-only"], vec![]] {
            let mut all = vec![
                "calibrate",
                path.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ];
            all.extend(args.iter().copied());
            let (time, rss) = run(&binary, &all, Some(1));
            println!(
                "{} MiB, calibrate {args:?}: {:.1} s, peak RSS {rss:.1} MiB",
                mib(&path).round(),
                time.as_secs_f64()
            );
        }
        return;
    }
    let headline_laps = if quick { 4 } else { 20 };
    let headline = long_recording(&format!("headline-{headline_laps}"), headline_laps);
    let (medium_laps, long_laps) = if quick { (8, 16) } else { (40, 160) };
    let recordings = [
        (
            "medium",
            long_recording(&format!("medium-{medium_laps}"), medium_laps),
        ),
        (
            "long",
            long_recording(&format!("long-{long_laps}"), long_laps),
        ),
        ("heavy, interleaved chunks", heavy_recording(false)),
        ("heavy, camera in its own chunks", heavy_recording(true)),
    ];
    if generate {
        return;
    }
    let binary = binary();
    let out = data_dir().join("out");
    let out = out.to_str().unwrap();
    let runs = if quick { 1 } else { 3 };
    headline_ratios(&binary, &headline, out, runs);
    if std::env::args().any(|a| a == "--headline") {
        return;
    }
    println!(
        "| recording | size (MiB) | bare read (s) | calibrate --report-only (s) | ratio | peak RSS (MiB) | bare copy (s) | calibrate + write-back (s) | ratio | peak RSS (MiB) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (label, path) in &recordings {
        let file = path.to_str().unwrap();
        let (read, ()) = best(runs, || (bare_read(path), ()));
        let (report, report_rss) = best(runs, || {
            run(
                &binary,
                &["calibrate", file, "--report-only", "--out", out],
                Some(1),
            )
        });
        let (copy, ()) = best(runs, || (bare_copy(path), ()));
        let (full, full_rss) = best(runs, || {
            run(&binary, &["calibrate", file, "--out", out], Some(1))
        });
        println!(
            "| {label} | {:.0} | {:.3} | {:.3} | {:.2} | {:.1} | {:.3} | {:.3} | {:.2} | {:.1} |",
            mib(path),
            read.as_secs_f64(),
            report.as_secs_f64(),
            report.as_secs_f64() / read.as_secs_f64(),
            report_rss,
            copy.as_secs_f64(),
            full.as_secs_f64(),
            full.as_secs_f64() / copy.as_secs_f64(),
            full_rss
        );
    }
    // Two recordings: one after the other on one core, or both on two.
    let a = recordings[0].1.to_str().unwrap();
    let b_path = data_dir().join(format!(
        "{}-copy.mcap",
        recordings[0].1.file_stem().unwrap().to_string_lossy()
    ));
    if !b_path.exists() {
        std::fs::copy(&recordings[0].1, &b_path).unwrap();
    }
    let b = b_path.to_str().unwrap();
    let (sequential, _) = best(runs, || {
        let (first, _) = run(
            &binary,
            &["calibrate", a, "--report-only", "--out", out],
            Some(1),
        );
        let (second, _) = run(
            &binary,
            &["calibrate", b, "--report-only", "--out", out],
            Some(1),
        );
        (first + second, 0.0)
    });
    let (together, _) = best(runs, || {
        run(
            &binary,
            &["calibrate", a, b, "--report-only", "--out", out],
            Some(2),
        )
    });
    println!();
    println!(
        "two recordings, --report-only: one after the other {:.3} s, together on two cores {:.3} s: {:.2} times faster",
        sequential.as_secs_f64(),
        together.as_secs_f64(),
        sequential.as_secs_f64() / together.as_secs_f64()
    );
}
