//! The chunks of indexed recordings read apart and decoded on all cores:
//! the same report and the same written copy whatever the number of
//! threads, and the same report as the streaming read of the same messages
//! without an index.

use std::{
    collections::BTreeMap,
    io::BufWriter,
    path::{Path, PathBuf},
    process::Command,
};

use umbmark::simulate::SimConfig;

use crate::common::{self, text};

/// Copies every message and metadata record of `from` into `to`, written
/// with `options`.
fn rewrite(from: &Path, to: &Path, options: mcap::WriteOptions) {
    let bytes = std::fs::read(from).unwrap();
    let mut out = options
        .create(BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    let mut channels = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let id = *channels.entry(message.channel.id).or_insert_with(|| {
            let schema = message.channel.schema.as_ref().unwrap();
            let schema_id = out
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .unwrap();
            out.add_channel(
                schema_id,
                &message.channel.topic,
                &message.channel.message_encoding,
                &message.channel.metadata,
            )
            .unwrap()
        });
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: message.sequence,
                log_time: message.log_time,
                publish_time: message.publish_time,
            },
            &message.data,
        )
        .unwrap();
    }
    let summary = umbmark::input::summarize(from).unwrap();
    for (name, metadata) in summary.metadata {
        out.write_metadata(&mcap::records::Metadata { name, metadata })
            .unwrap();
    }
    out.finish().unwrap();
}

/// `calibrate` of `input` into `out` on `threads` threads, `-vv`: the
/// report, the annotated copy and stderr.
fn calibrate(input: &Path, out: &Path, threads: usize) -> (String, Vec<u8>, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_umbmark"))
        .env("RAYON_NUM_THREADS", threads.to_string())
        .args(["-vv", "calibrate", input.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    common::assert_exit(&output, 0);
    let stem = input.file_stem().unwrap().to_str().unwrap();
    let folder = out.join(stem);
    let report = std::fs::read_to_string(folder.join("report.json")).unwrap();
    let copy: PathBuf = std::fs::read_dir(&folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("an annotated copy");
    let dir = input.parent().unwrap().to_str().unwrap();
    (
        report
            .replace(dir, "DIR")
            .replace(out.to_str().unwrap(), "OUT"),
        std::fs::read(copy).unwrap(),
        text(&output.stderr),
    )
}

#[test]
fn indexed_chunks_decoded_in_parallel_give_what_the_streaming_read_gives() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "2cw,2ccw".into(),
        e_d: 1.002,
        e_b: 1.01,
        encoder_hz: 500.0,
        ground_truth_noise_m: 0.0005,
        ..SimConfig::default()
    };
    let (_, simulated) = common::simulated(dir.path(), "simulated.mcap", &config);
    // Small chunks, so that each window of the read holds several.
    let small_chunks = || umbmark::output::mcap_options().chunk_size(Some(16 << 10));
    let indexed_dir = dir.path().join("indexed");
    let streamed_dir = dir.path().join("streamed");
    std::fs::create_dir_all(&indexed_dir).unwrap();
    std::fs::create_dir_all(&streamed_dir).unwrap();
    let indexed = indexed_dir.join("run.mcap");
    let streamed = streamed_dir.join("run.mcap");
    rewrite(&simulated, &indexed, small_chunks());
    rewrite(
        &simulated,
        &streamed,
        small_chunks()
            .emit_summary_records(false)
            .emit_summary_offsets(false)
            .emit_chunk_indexes(false)
            .emit_statistics(false),
    );
    let chunks = mcap::read::Summary::read(&std::fs::read(&indexed).unwrap())
        .unwrap()
        .unwrap()
        .chunk_indexes
        .len();
    assert!(chunks > 20, "{chunks} chunks");

    let runs: Vec<_> = [1, 2, 5]
        .iter()
        .map(|&threads| {
            calibrate(
                &indexed,
                &dir.path().join(format!("out-{threads}")),
                threads,
            )
        })
        .collect();
    for (report, copy, stderr) in &runs {
        assert!(
            stderr.contains(&format!(
                "{chunks} of {chunks} chunks hold the wanted channels"
            )),
            "{stderr}"
        );
        assert_eq!(report, &runs[0].0);
        assert!(copy == &runs[0].1, "the copies differ");
    }
    let (report, _, stderr) = calibrate(&streamed, &dir.path().join("out-streamed"), 2);
    assert!(!stderr.contains("read by the chunk index"), "{stderr}");
    assert_eq!(report, runs[0].0);
}
