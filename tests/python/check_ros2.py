#!/usr/bin/env python3
"""Checks umbmark on ROS 2 recordings with independent ROS 2 readers.

1. The fixtures in fixtures/ros2/ (written by `rosbags`) open with the
   `rosbags` reader, and `umbmark calibrate`'s lap errors and E_d, E_b agree
   with a computation done here from messages decoded by
   `mcap-ros2-support`: wheel angles to distances, midpoint dead reckoning,
   the ground truth (PoseStamped, Odometry, or TF composed with /tf_static)
   where the robot stands at each lap's start and end.
2. The `nav_msgs/msg/Odometry` messages umbmark writes (/umbmark/odom,
   /umbmark/odom_raw) decode with `mcap-ros2-support` from the schema in the
   file, and equal the Foxglove odometry channels; the written file passes
   `pymcap-cli doctor`.
3. The robot-like bags of fixtures/ros2/robot/ (read with the `rosbags`
   reader, compressed ones included): umbmark's lap errors agree with the
   joint positions dead-reckoned here (the odometry-only bag too: its wheel
   travel is the encoders'), with the joint velocities integrated here for
   the velocity-only bag; and the controller.yaml umbmark writes, given to
   the diff_drive_controller odometry of make_robot_bags.py, gives the
   after-correction lap errors of the report.

usage: check_ros2.py UMBMARK_BINARY
"""
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

import rest

ROOT = Path(__file__).resolve().parents[2]
FIX = ROOT / "fixtures" / "ros2"
FAILURES = []


def check(condition, message):
    if not condition:
        FAILURES.append(message)
        print("FAIL:", message)


def messages(path):
    """(schema name, topic, log time, decoded message) of a recording: a
    rosbag2 folder through the `rosbags` reader and typestore, a single MCAP
    file through `mcap-ros2-support`."""
    if path.is_dir():
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        with Reader(path) as bag:
            for connection, timestamp, data in bag.messages():
                yield connection.msgtype, connection.topic, timestamp, typestore.deserialize_cdr(data, connection.msgtype)
        return
    factory = DecoderFactory()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            yield schema.name, channel.topic, message.log_time, factory.decoder_for(channel.message_encoding, schema)(message.data)


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def rotate(q, v):
    w, x, y, z = qmul(qmul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))
    return (x, y, z)


def compose(a, b):
    """(translation, quaternion) a * b."""
    ta, qa = a
    tb, qb = b
    r = rotate(qa, tb)
    return ((ta[0] + r[0], ta[1] + r[1], ta[2] + r[2]), qmul(qa, qb))


def yaw(q):
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def stamp_ns(header, log_time):
    t = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
    return t or log_time


def read(path):
    joints, poses = [], []
    static = {}
    for schema_name, topic, log_time, decoded in messages(path):
        if schema_name == "sensor_msgs/msg/JointState":
            names = list(decoded.name)
            left, right = names.index("wheel_left_joint"), names.index("wheel_right_joint")
            joints.append((stamp_ns(decoded.header, log_time), decoded.position[left], decoded.position[right]))
        elif schema_name == "geometry_msgs/msg/PoseStamped":
            p, q = decoded.pose.position, decoded.pose.orientation
            poses.append((stamp_ns(decoded.header, log_time), (p.x, p.y, yaw((q.w, q.x, q.y, q.z)))))
        elif schema_name == "nav_msgs/msg/Odometry":
            p, q = decoded.pose.pose.position, decoded.pose.pose.orientation
            poses.append((stamp_ns(decoded.header, log_time), (p.x, p.y, yaw((q.w, q.x, q.y, q.z)))))
        elif schema_name == "tf2_msgs/msg/TFMessage":
            for t in decoded.transforms:
                tr, r = t.transform.translation, t.transform.rotation
                edge = ((tr.x, tr.y, tr.z), (r.w, r.x, r.y, r.z))
                if topic == "/tf_static":
                    static[t.child_frame_id] = (t.header.frame_id, edge)
                elif t.header.frame_id == "world" and t.child_frame_id == "mocap_marker":
                    parent, marker_from_base = static["base_link"]
                    assert parent == "mocap_marker"
                    (x, y, _), q = compose(edge, marker_from_base)
                    poses.append((stamp_ns(t.header, log_time), (x, y, yaw(q))))
    return joints, poses


def lap_error(joints, poses, lap, b, radius):
    start, end = lap["start_time_ns"], lap["end_time_ns"]
    window = [j for j in joints if start <= j[0] <= end]
    x = y = th = 0.0
    for (_, l0, r0), (_, l1, r1) in zip(window, window[1:]):
        dl, dr = (l1 - l0) * radius, (r1 - r0) * radius
        d, dth = (dl + dr) / 2, (dr - dl) / b
        x, y, th = x + d * math.cos(th + dth / 2), y + d * math.sin(th + dth / 2), th + dth
    ax, ay, ath = rest.absolute(poses, lap)
    return ax - x, ay - y, math.atan2(math.sin(ath - th), math.cos(ath - th))


def robot():
    values = {}
    for line in (FIX / "robot.toml").read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = (part.strip() for part in line.split("=", 1))
            values[key] = float(value)
    return values


def check_written(written):
    factory = DecoderFactory()
    odom, foxglove = {}, {}
    with open(written, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic in ("/umbmark/odom", "/umbmark/odom_raw"):
                check(schema.name == "nav_msgs/msg/Odometry" and schema.encoding == "ros2msg"
                      and channel.message_encoding == "cdr", f"{written.name}: {channel.topic} schema")
                m = factory.decoder_for(channel.message_encoding, schema)(message.data)
                odom[(channel.topic, stamp_ns(m.header, 0))] = (m.pose.pose.position.x, m.pose.pose.position.y)
            elif channel.topic in ("/umbmark/odometry/corrected", "/umbmark/odometry/raw"):
                from mcap_protobuf.decoder import DecoderFactory as Protobuf
                m = Protobuf().decoder_for("protobuf", schema)(message.data)
                t = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
                foxglove[(channel.topic, t)] = (m.pose.position.x, m.pose.position.y)
    pairs = {"/umbmark/odom": "/umbmark/odometry/corrected", "/umbmark/odom_raw": "/umbmark/odometry/raw"}
    check(len(odom) == len(foxglove) and len(odom) > 1000, f"{written.name}: {len(odom)} vs {len(foxglove)} odometry messages")
    for (topic, t), xy in odom.items():
        other = foxglove.get((pairs[topic], t))
        if other is None or math.dist(xy, other) > 1e-12:
            check(False, f"{written.name}: {topic} at {t} differs from the Foxglove channel")
            break
    print(f"{written.name}: {len(odom)} nav_msgs/msg/Odometry messages decode and match")


def robot_bag_messages(name):
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(FIX / "robot" / name) as bag:
        for connection, timestamp, data in bag.messages():
            yield connection.topic, timestamp, typestore.deserialize_cdr(data, connection.msgtype)


def robot_bag(name):
    """Wheel angles (from positions, or velocities integrated with the
    trapezoidal rule) and the motion-capture poses of a robot-like bag."""
    joints, poses, last = [], [], None
    for topic, log_time, m in robot_bag_messages(name):
        if topic == "/joint_states":
            names = list(m.name)
            left, right = names.index("left_wheel_joint"), names.index("right_wheel_joint")
            t = stamp_ns(m.header, log_time)
            if len(m.position):
                joints.append((t, m.position[left], m.position[right]))
            else:
                v = (m.velocity[left], m.velocity[right])
                if last is None:
                    angles = (0.0, 0.0)
                else:
                    dt = (t - last[0]) * 1e-9
                    angles = tuple(a + 0.5 * (p + q) * dt for a, p, q in zip(last[2], last[1], v))
                last = (t, v, angles)
                joints.append((t, *angles))
        elif topic in ("/mocap/pose", "/mocap/pose_cov"):
            pose = m.pose.pose if topic == "/mocap/pose_cov" else m.pose
            p, q = pose.position, pose.orientation
            poses.append((stamp_ns(m.header, log_time), (p.x, p.y, yaw((q.w, q.x, q.y, q.z)))))
    return joints, poses


def controller_after(joints, poses, lap, robot_file, multipliers):
    """A lap's return error with the controller's odometry of
    make_robot_bags.py run with the multipliers of controller.yaml."""
    sys.path.insert(0, str(FIX))
    from make_robot_bags import DiffDriveOdometry
    b, radius = robot_file["wheelbase_m"], robot_file["wheel_diameter_m"] / 2
    odometry = DiffDriveOdometry(b * multipliers["wheel_separation_multiplier"],
                                 radius * multipliers["left_wheel_radius_multiplier"],
                                 radius * multipliers["right_wheel_radius_multiplier"])
    for t, left, right in joints:
        if lap["start_time_ns"] <= t <= lap["end_time_ns"]:
            odometry.update_from_position(left, right)
    ax, ay, ath = rest.absolute(poses, lap)
    th = odometry.heading
    return ax - odometry.x, ay - odometry.y, math.atan2(math.sin(ath - th), math.cos(ath - th))


def check_robot_bags(binary):
    robot_toml = FIX / "robot" / "controller.toml"
    params = {}
    for line in robot_toml.read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = (part.strip() for part in line.split("=", 1))
            params[key] = float(value)
    b, radius = params["wheelbase_m"], params["wheel_diameter_m"] / 2
    positions = robot_bag("full")
    for name in ("full", "file-compressed", "velocities", "odometry"):
        joints, poses = positions if name in ("file-compressed", "odometry") else robot_bag(name)
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([binary, "calibrate", str(FIX / "robot" / name), "--robot", str(robot_toml),
                                  "--out", out, "--report-only"], capture_output=True, text=True)
            check(run.returncode == 0, f"robot/{name}: calibrate exit {run.returncode}: {run.stderr}")
            report = json.loads((Path(out) / name / "report.json").read_text())
            yaml = YAML(typ="safe").load((Path(out) / name / "controller.yaml").read_text())
        multipliers = yaml["diff_drive_controller"]["ros__parameters"]
        check(len(report["laps"]) == 4, f"robot/{name}: {len(report['laps'])} laps")
        for lap in report["laps"]:
            ex, ey, eth = lap_error(joints, poses, lap, b, radius)
            e = lap["error"]
            check(abs(ex - e["x_m"]) < 1e-6 and abs(ey - e["y_m"]) < 1e-6 and abs(eth - e["theta_rad"]) < 1e-6,
                  f"robot/{name} lap {lap['index']}: here ({ex}, {ey}, {eth}), umbmark {e}")
            ax, ay, ath = controller_after(joints, poses, lap, params, multipliers)
            a = lap["error_after"]
            check(abs(ax - a["x_m"]) < 1e-6 and abs(ay - a["y_m"]) < 1e-6 and abs(ath - a["theta_rad"]) < 1e-6,
                  f"robot/{name} lap {lap['index']} with controller.yaml: here ({ax}, {ay}, {ath}), umbmark {a}")
        print(f"robot/{name}: {len(report['laps'])} laps agree, before and with controller.yaml")


def main(binary):
    check_robot_bags(binary)
    params = robot()
    b, radius = params["wheelbase_m"], params["wheel_diameter_m"] / 2
    for name in ("short-pose-stamped", "short-odometry", "short-tf.mcap"):
        path = FIX / name
        joints, poses = read(path)
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([binary, "calibrate", str(path), "--robot", str(FIX / "robot.toml"), "--out", out],
                                 capture_output=True, text=True)
            check(run.returncode == 0, f"{name}: calibrate exit {run.returncode}: {run.stderr}")
            stem = Path(name).stem
            report = json.loads((Path(out) / stem / "report.json").read_text())
            written = Path(out) / stem / f"{stem}.umbmark.mcap"
            check_written(written)
            doctor = subprocess.run([str(Path(sys.executable).parent / "pymcap-cli"), "doctor", str(written)],
                                    capture_output=True, text=True)
            check(doctor.returncode == 0, f"{written.name}: pymcap-cli doctor: {doctor.stdout[-2000:]}")
        sums = {"cw": [0.0, 0], "ccw": [0.0, 0]}
        for lap in report["laps"]:
            ex, ey, eth = lap_error(joints, poses, lap, b, radius)
            e = lap["error"]
            check(abs(ex - e["x_m"]) < 1e-6 and abs(ey - e["y_m"]) < 1e-6 and abs(eth - e["theta_rad"]) < 1e-6,
                  f"{name} lap {lap['index']}: here ({ex}, {ey}, {eth}), umbmark {e}")
            sums[lap["direction"]][0] += ex
            sums[lap["direction"]][1] += 1
        side = params["square_side_m"]
        xcw, xccw = sums["cw"][0] / sums["cw"][1], sums["ccw"][0] / sums["ccw"][1]
        alpha = (xcw + xccw) / (-4 * side) * 180 / math.pi
        beta = (xcw - xccw) / (-4 * side) * 180 / math.pi
        r = (side / 2) / math.sin(math.radians(beta) / 2)
        e_d, e_b = (r + b / 2) / (r - b / 2), 90 / (90 - alpha)
        u = report["umbmark"]
        check(abs(u["e_d"] - e_d) < 1e-7 and abs(u["e_b"] - e_b) < 1e-7,
              f"{name}: E_d, E_b here {e_d}, {e_b}; umbmark {u['e_d']}, {u['e_b']}")
        print(f"{name}: {len(report['laps'])} laps agree; E_d {e_d:.7f}, E_b {e_b:.7f}")
    if FAILURES:
        print(f"{len(FAILURES)} failures")
        sys.exit(1)
    print("all checks passed")


if __name__ == "__main__":
    main(sys.argv[1])
