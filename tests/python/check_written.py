#!/usr/bin/env python3
"""Checks the MCAP files `umbmark calibrate` writes, with independent readers.

For each recording in fixtures/ (and fixtures/independent/):
1. every input schema, channel, message (data, log time, publish time,
   sequence), attachment and metadata record is in the output, unchanged;
2. every new message decodes from the schema data in the file alone
   (mcap-protobuf-support) and equals its decoding with the official
   Foxglove classes (foxglove-schemas-protobuf); schema names are exact;
3. at each lap's end the raw and corrected odometry are as far from the
   ground truth as the report states, and (where slip does not scatter the
   laps more than their systematic error) the corrected one is closer;
4. the output passes `pymcap-cli doctor`.

usage: check_written.py UMBMARK_BINARY
"""
import json
import math
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import rest

LINE_STRIP, LINE_LOOP = LinePrimitive.LINE_STRIP, LinePrimitive.LINE_LOOP

ROOT = Path(__file__).resolve().parents[2]
FAILURES = []
NEW = {
    "/umbmark/odometry/raw": ("foxglove.PoseInFrame", PoseInFrame),
    "/umbmark/odometry/corrected": ("foxglove.PoseInFrame", PoseInFrame),
    "/umbmark/laps": ("foxglove.SceneUpdate", SceneUpdate),
    "/umbmark/calibration": ("umbmark.Calibration", None),
}


def check(condition, message):
    if not condition:
        FAILURES.append(message)
        print("FAIL:", message)


def records(path):
    """Messages (with their channel and schema), attachments and metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            messages.append((
                channel.topic, channel.message_encoding, tuple(sorted(channel.metadata.items())),
                schema.name if schema else "", schema.encoding if schema else "", bytes(schema.data) if schema else b"",
                message.log_time, message.publish_time, message.sequence, bytes(message.data)))
        attachments = [(a.name, a.media_type, a.log_time, a.create_time, bytes(a.data)) for a in reader.iter_attachments()]
        metadata = [(m.name, tuple(sorted(m.metadata.items()))) for m in reader.iter_metadata()]
    return messages, attachments, metadata


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def check_output(binary, inputs, bumps=(), closer=True):
    with tempfile.TemporaryDirectory() as out:
        args = [binary, "calibrate", *map(str, inputs), "--out", out]
        if bumps:
            args += ["--bumps", *map(str, bumps)]
        run = subprocess.run(args, capture_output=True, text=True)
        check(run.returncode == 0, f"{inputs[0].name}: calibrate exit {run.returncode}: {run.stderr}")
        folder = Path(out) / inputs[0].stem
        report = json.loads((folder / "report.json").read_text())
        for source in [*inputs, *bumps]:
            written = folder / f"{source.stem}.umbmark.mcap"
            check_copy(source, written)
            check_new_messages(source, written, report, closer)
            doctor = subprocess.run([str(Path(sys.executable).parent / "pymcap-cli"), "doctor", str(written)],
                                    capture_output=True, text=True)
            check(doctor.returncode == 0, f"{written.name}: pymcap-cli doctor: {doctor.stdout[-2000:]}")


def check_copy(source, written):
    name = written.name
    in_messages, in_attachments, in_metadata = records(source)
    out_messages, out_attachments, out_metadata = records(written)
    kept = [m for m in out_messages if m[0] not in NEW]
    check(Counter(kept) == Counter(in_messages), f"{name}: input messages changed ({len(in_messages)} in, {len(kept)} kept)")
    check(Counter(a for a in out_attachments if a[0] != "umbmark-report.json") == Counter(in_attachments),
          f"{name}: attachments")
    check(Counter(m for m in out_metadata if m[0] != "umbmark.calibration") == Counter(in_metadata), f"{name}: metadata")
    check(any(a[0] == "umbmark-report.json" and a[1] == "application/json" for a in out_attachments),
          f"{name}: report attachment")
    check(any(m[0] == "umbmark.calibration" for m in out_metadata), f"{name}: calibration record")
    times = [m[6] for m in out_messages]
    check(times == sorted(times), f"{name}: messages not in log-time order")
    print(f"{name}: {len(in_messages)} input messages, {len(in_attachments)} attachments and "
          f"{len(in_metadata)} metadata records unchanged; {len(out_messages) - len(kept)} new messages")


def check_new_messages(source, written, report, closer):
    name = written.name
    odometry = {"/umbmark/odometry/raw": {}, "/umbmark/odometry/corrected": {}}
    truth = []
    scene_ids = set()
    lap_ellipses = {}
    factory = DecoderFactory()
    with open(written, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        check(all(c.compression == "zstd" for c in summary.chunk_indexes) and summary.chunk_indexes,
              f"{name}: zstd chunks with indexes")
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding != "protobuf":
                continue
            decoded = factory.decoder_for(channel.message_encoding, schema)(message.data)
            if channel.topic in NEW:
                schema_name, official_class = NEW[channel.topic]
                check(schema.name == schema_name and schema.encoding == "protobuf"
                      and channel.message_encoding == "protobuf", f"{name}: {channel.topic} schema {schema.name}")
                if official_class is not None:
                    official = official_class.FromString(message.data)
                    check(MessageToDict(decoded) == MessageToDict(official), f"{name}: {channel.topic} decodings differ")
                if channel.topic in odometry:
                    t = decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos
                    odometry[channel.topic][t] = (decoded.pose.position.x, decoded.pose.position.y)
                elif channel.topic == "/umbmark/laps":
                    scene_ids.update(e.id for e in decoded.entities)
                    for e in decoded.entities:
                        if e.id.startswith("lap-"):
                            paths = [l for l in e.lines if l.type == LINE_STRIP]
                            check(len(paths) == 3 and all(len(l.points) > 10 for l in paths), f"{name}: {e.id} paths")
                            loops = [l for l in e.lines if l.type == LINE_LOOP]
                            if loops:
                                lap_ellipses[int(e.id[4:])] = [(p.x, p.y) for p in loops[-1].points]
                else:
                    e_d = report["umbmark"]["e_d"] if report["umbmark"] else 0.0
                    drive_e_d = (report["drive"]["errors"] or {}).get("e_d", 0.0)
                    check(abs(decoded.e_d - e_d) < 1e-15
                          and abs(decoded.drive_e_d - drive_e_d) < 1e-15
                          and abs(decoded.wheelbase_m - report["correction"]["wheelbase_m"]) < 1e-15,
                          f"{name}: calibration message")
            elif schema.name == "foxglove.PoseInFrame" and channel.topic not in NEW:
                t = decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos
                q = decoded.pose.orientation
                truth.append((t, (decoded.pose.position.x, decoded.pose.position.y, yaw(q))))
    laps = [lap for lap in report["laps"] if lap["input"] == str(source)]
    for lap in laps:
        # The ellipse drawn at the lap's end is the report's, centred on the
        # corrected odometry's end.
        ellipse = lap.get("ellipse_95")
        if ellipse is None:
            continue
        points = lap_ellipses.get(lap["index"])
        check(points is not None, f"{name}: no ellipse at lap {lap['index']}'s end")
        if points is None:
            continue
        centre = (sum(p[0] for p in points) / len(points), sum(p[1] for p in points) / len(points))
        radii = [math.dist(p, centre) for p in points]
        check(abs(max(radii) - ellipse["semi_major_m"]) < 1e-9 * max(1.0, ellipse["semi_major_m"])
              and abs(min(radii) - ellipse["semi_minor_m"]) < 1e-9 * max(1.0, ellipse["semi_major_m"]),
              f"{name}: lap {lap['index']} ellipse axes {max(radii)}, {min(radii)} against {ellipse}")
        end = lap["end_time_ns"]
        if end in odometry["/umbmark/odometry/corrected"]:
            check(math.dist(centre, odometry["/umbmark/odometry/corrected"][end]) < 1e-6,
                  f"{name}: lap {lap['index']} ellipse not at the corrected odometry's end")
    centres = {"centres-of-gravity"} if report["umbmark"] else set()
    check(scene_ids >= {f"lap-{lap['index']}" for lap in laps} | centres, f"{name}: scene entities {scene_ids}")
    raw, corrected = odometry["/umbmark/odometry/raw"], odometry["/umbmark/odometry/corrected"]
    if not report["umbmark"]:
        check_drive_odometry(name, truth, raw, corrected)
    for lap in laps:
        end = lap["end_time_ns"]
        check(end in raw and end in corrected, f"{name}: no odometry at lap {lap['index']}'s end")
        if end not in raw:
            continue
        gt = rest.rest_pose(truth, end, lap["rest_after_ns"])[:2]
        d_raw = math.dist(raw[end], gt)
        d_corrected = math.dist(corrected[end], gt)
        e, a = lap["error"], lap["error_after"]
        check(abs(d_raw - math.hypot(e["x_m"], e["y_m"])) < 1e-6, f"{name}: lap {lap['index']} raw {d_raw} vs report")
        check(abs(d_corrected - math.hypot(a["x_m"], a["y_m"])) < 1e-6,
              f"{name}: lap {lap['index']} corrected {d_corrected} vs report")
        if closer and not lap["bumps"]:
            check(d_corrected < d_raw, f"{name}: lap {lap['index']} corrected {d_corrected} not closer than {d_raw}")
    closer_note = ", corrected closer to the truth" if closer else ""
    ellipses = sum(1 for lap in laps if lap.get("ellipse_95") is not None and lap["index"] in lap_ellipses)
    print(f"{name}: {len(laps)} laps: odometry ends agree with the report{closer_note}; "
          f"{ellipses} end ellipses match the report's")


def check_drive_odometry(name, truth, raw, corrected):
    """Without laps, the odometry written back runs from the first
    ground-truth pose over the whole drive: the corrected one (the
    drive-wide calibration's) must stay closer to the truth than the raw."""
    import bisect
    times = sorted(raw)
    check(times == sorted(corrected) and len(times) > 100, f"{name}: odometry streams")

    def at(stream, t):
        i = bisect.bisect_right(times, t) - 1
        return stream[times[max(i, 0)]]

    samples = truth[:: max(1, len(truth) // 200)]
    d_raw = sum(math.dist(at(raw, t), pose[:2]) for t, pose in samples) / len(samples)
    d_corrected = sum(math.dist(at(corrected, t), pose[:2]) for t, pose in samples) / len(samples)
    check(d_corrected < 0.5 * d_raw, f"{name}: corrected odometry {d_corrected} m from the truth, raw {d_raw} m")
    print(f"{name}: no laps; over the drive the raw odometry is {d_raw:.3f} m from the truth on average, "
          f"the corrected {d_corrected:.3f} m")


def main(binary):
    f = ROOT / "fixtures"
    for name in ("umbmark-clean.mcap", "umbmark-short.mcap", "umbmark-between-samples.mcap",
                 "independent/independent-chunked.mcap", "independent/independent-unindexed.mcap",
                 "independent/independent-between-samples.mcap", "independent/independent-drive.mcap"):
        check_output(binary, [f / name])
    # Slip scatters these laps by more than the systematic error of some of
    # them (as in the paper's own runs): the distances must match the report,
    # not every lap get closer.
    check_output(binary, [f / "umbmark-noisy.mcap"], bumps=[f / "umbmark-bumps.mcap"], closer=False)
    check_output(binary, [f / "umbmark-carried.mcap"], closer=False)
    if FAILURES:
        print(f"{len(FAILURES)} failures")
        sys.exit(1)
    print("all checks passed")


if __name__ == "__main__":
    main(sys.argv[1])
