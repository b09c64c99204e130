#!/usr/bin/env python3
"""Checks umbmark's files with independent readers.

1. Every recording `umbmark simulate` wrote into fixtures/ decodes with the
   Python `mcap` reader, `mcap-protobuf-support` (from the schema data in the
   file alone) and the official `foxglove-schemas-protobuf` classes, and holds
   what the input contract says: the WheelEncoders fields by name and number,
   PoseInFrame ground truth, the umbmark.robot record, a chunked zstd file
   with summary and indexes.
2. `umbmark calibrate`'s lap errors and figures agree with a computation
   done here from the decoded messages (midpoint dead reckoning over the
   lap's encoder samples, the rest poses as the median of the ground truth
   over each rest the report names, in the frame of its first sample).

usage: check_recordings.py UMBMARK_BINARY
"""
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import rest

ROOT = Path(__file__).resolve().parents[2]
FAILURES = []


def check(condition, message):
    if not condition:
        FAILURES.append(message)
        print("FAIL:", message)


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def read(path):
    encoders, poses = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if schema.name == "umbmark.WheelEncoders":
                fields = {f.name: (f.number, f.type) for f in decoded.DESCRIPTOR.fields}
                check(fields == {"timestamp": (1, 11), "left_ticks": (2, 3), "right_ticks": (3, 3)},
                      f"{path.name}: WheelEncoders fields {fields}")
                t = decoded.timestamp.seconds * 1_000_000_000 + decoded.timestamp.nanos
                check(t == message.log_time, f"{path.name}: encoder timestamp {t} != log time {message.log_time}")
                encoders.append((t, decoded.left_ticks, decoded.right_ticks))
            elif schema.name == "foxglove.PoseInFrame":
                official = PoseInFrame.FromString(message.data)
                check(official.frame_id == "world", f"{path.name}: frame_id {official.frame_id!r}")
                q = official.pose.orientation
                check(abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1) < 1e-12, f"{path.name}: quaternion norm")
                check(decoded.pose.position.x == official.pose.position.x, f"{path.name}: decoders disagree")
                t = official.timestamp.seconds * 1_000_000_000 + official.timestamp.nanos
                poses.append((t, (official.pose.position.x, official.pose.position.y, yaw(q))))
            check(channel.message_encoding == "protobuf" and schema.encoding == "protobuf",
                  f"{path.name}: {channel.topic} encodings")
    check(summary is not None and summary.statistics is not None, f"{path.name}: summary with statistics")
    check(bool(summary.chunk_indexes), f"{path.name}: chunk indexes")
    check(all(c.compression == "zstd" for c in summary.chunk_indexes), f"{path.name}: zstd chunks")
    check(bool(summary.metadata_indexes), f"{path.name}: metadata indexes")
    robot = metadata.get("umbmark.robot", {})
    for key in ("wheelbase_m", "wheel_diameter_m", "ticks_per_rev", "square_side_m"):
        check(key in robot and float(robot[key]) > 0, f"{path.name}: umbmark.robot {key} = {robot.get(key)!r}")
    check("umbmark.truth" in metadata, f"{path.name}: umbmark.truth record")
    check(len(encoders) > 1000 and len(poses) > 100, f"{path.name}: {len(encoders)} encoder samples, {len(poses)} poses")
    return encoders, poses, robot


def tick_delta(a, b, bits):
    d = b - a
    if bits:
        m = 1 << bits
        d = (d + m // 2) % m - m // 2
    return d


def lap_error(encoders, poses, robot, lap):
    start, end = lap["start_time_ns"], lap["end_time_ns"]
    b = float(robot["wheelbase_m"])
    m_per_tick = math.pi * float(robot["wheel_diameter_m"]) / float(robot["ticks_per_rev"])
    bits = int(robot["counter_bits"]) if "counter_bits" in robot else None
    window = [s for s in encoders if start <= s[0] <= end]
    x = y = th = 0.0
    for (_, l0, r0), (_, l1, r1) in zip(window, window[1:]):
        dl, dr = tick_delta(l0, l1, bits) * m_per_tick, tick_delta(r0, r1, bits) * m_per_tick
        d, dth = (dl + dr) / 2, (dr - dl) / b
        x, y, th = x + d * math.cos(th + dth / 2), y + d * math.sin(th + dth / 2), th + dth
    ax, ay, ath = rest.absolute(poses, lap)
    return ax - x, ay - y, math.atan2(math.sin(ath - th), math.cos(ath - th))


def check_calibration(binary, path, encoders, poses, robot):
    with tempfile.TemporaryDirectory() as out:
        run = subprocess.run([binary, "calibrate", str(path), "--out", out], capture_output=True, text=True)
        check(run.returncode == 0, f"{path.name}: calibrate exit {run.returncode}: {run.stderr}")
        report = json.loads((Path(out) / path.stem / "report.json").read_text())
    cg = {"cw": [0, 0, 0], "ccw": [0, 0, 0]}
    for lap in report["laps"]:
        ex, ey, eth = lap_error(encoders, poses, robot, lap)
        e = lap["error"]
        check(abs(ex - e["x_m"]) < 1e-9 and abs(ey - e["y_m"]) < 1e-9 and abs(eth - e["theta_rad"]) < 1e-9,
              f"{path.name} lap {lap['index']}: here ({ex}, {ey}, {eth}), umbmark {e}")
        acc = cg[lap["direction"]]
        acc[0] += ex
        acc[1] += ey
        acc[2] += 1
    side, b = float(robot["square_side_m"]), float(robot["wheelbase_m"])
    xcw, xccw = cg["cw"][0] / cg["cw"][2], cg["ccw"][0] / cg["ccw"][2]
    alpha = (xcw + xccw) / (-4 * side) * 180 / math.pi
    beta = (xcw - xccw) / (-4 * side) * 180 / math.pi
    radius = (side / 2) / math.sin(math.radians(beta) / 2)
    e_d, e_b = (radius + b / 2) / (radius - b / 2), 90 / (90 - alpha)
    u = report["umbmark"]
    check(abs(u["e_d"] - e_d) < 1e-9 and abs(u["e_b"] - e_b) < 1e-9,
          f"{path.name}: E_d, E_b here {e_d}, {e_b}; umbmark {u['e_d']}, {u['e_b']}")
    print(f"{path.name}: {len(report['laps'])} laps agree; E_d {e_d:.7f}, E_b {e_b:.7f}")


def main(binary):
    fixtures = sorted((ROOT / "fixtures").glob("umbmark-*.mcap"))
    check(len(fixtures) >= 3, f"fixtures found: {fixtures}")
    for path in fixtures:
        encoders, poses, robot = read(path)
        print(f"{path.name}: decodes; {len(encoders)} encoder samples, {len(poses)} poses")
        if "bumps" not in path.name:
            check_calibration(binary, path, encoders, poses, robot)
    if FAILURES:
        print(f"{len(FAILURES)} failures")
        sys.exit(1)
    print("all checks passed")


if __name__ == "__main__":
    main(sys.argv[1])
