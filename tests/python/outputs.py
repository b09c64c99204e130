#!/usr/bin/env python3
"""Records everything umbmark shows a user for the committed fixtures, and
compares two such records: the check that a change to how umbmark is built
changed nothing a user sees.

    outputs.py run UMBMARK_BINARY OUTDIR
    outputs.py compare OLD_OUTDIR NEW_OUTDIR

`run` (from the repository's root) calibrates every fixture (with its
write-back), runs `check` with thresholds and JUnit, `info --json` and
`correct`, and keeps their files, standard output, standard error and exit
codes under OUTDIR. `compare` reports every file that differs. JSON reports
are compared with `schema_version` left out and warnings and the reasons
of skipped stretches taken by their message (a string, or an object with a
`code` and a `message`); MCAP
files record by record, with the report attachment and the calibration
metadata compared as JSON the same way.

To compare with an earlier version: build it in a worktree
(`git worktree add /tmp/old COMMIT`, `cargo build` there), `run` both
binaries, then `compare`.

needs (compare of MCAP files that differ in bytes): mcap==1.6.0
"""
import json
import shutil
import subprocess
import sys
from pathlib import Path

FIXTURES = Path("fixtures")
THRESHOLDS = ["--max-e-max-syst-m", "0.2", "--max-ed-deviation", "0.001", "--min-laps-per-direction", "3"]


def jobs():
    """(name, arguments) of every command run; OUT is the job's folder."""
    simulated = sorted(p for p in FIXTURES.glob("umbmark-*.mcap") if p.name != "umbmark-bumps.mcap")
    independent = sorted(FIXTURES.glob("independent/*.mcap"))
    ros2 = [FIXTURES / "ros2" / n for n in ("short-pose-stamped", "short-odometry", "short-tf.mcap")]
    real = sorted(p for p in (FIXTURES / "real" / "optiodom").iterdir() if p.is_dir())
    for path in simulated + independent:
        yield f"calibrate-{path.stem}", ["calibrate", str(path), "--out", "OUT"]
    yield "calibrate-bumps", ["calibrate", str(FIXTURES / "umbmark-noisy.mcap"), "--bumps",
                              str(FIXTURES / "umbmark-bumps.mcap"), "--out", "OUT"]
    for path in ros2:
        yield f"calibrate-ros2-{path.stem}", ["calibrate", str(path), "--robot",
                                               str(FIXTURES / "ros2" / "robot.toml"), "--out", "OUT"]
    for path in real:
        yield f"calibrate-real-{path.name}", ["calibrate", str(path), "--group", path.name,
                                               "--report-only", "--out", "OUT"]
    yield "batch", ["calibrate"] + [str(p) for p in simulated] + ["--report-only", "--out", "OUT"]
    yield "check", ["check", str(FIXTURES / "umbmark-noisy.mcap"), str(FIXTURES / "umbmark-clean.mcap"),
                    "--report-only", "--out", "OUT", "--junit", "OUT/junit.xml"] + THRESHOLDS
    yield "info", ["info", "--json"] + [str(p) for p in simulated + independent + ros2]
    yield "info-text", ["info"] + [str(p) for p in simulated + independent + ros2]
    yield "correct", ["correct", "--calibration", "JOBS/calibrate-umbmark-noisy/umbmark-noisy/report.json",
                      str(FIXTURES / "umbmark-clean.mcap"), "--out", "OUT"]


def run(binary, outdir):
    outdir = Path(outdir).resolve()
    if outdir.exists():
        shutil.rmtree(outdir)
    outdir.mkdir(parents=True)
    for name, args in jobs():
        folder = outdir / name
        folder.mkdir()
        args = [a.replace("OUT", str(folder)).replace("JOBS", str(outdir)) for a in args]
        done = subprocess.run([binary] + args, capture_output=True)
        (folder / "stdout.txt").write_bytes(done.stdout.replace(str(outdir).encode(), b"<OUT>"))
        (folder / "stderr.txt").write_bytes(done.stderr.replace(str(outdir).encode(), b"<OUT>"))
        (folder / "exit.txt").write_text(f"{done.returncode}\n")
        print(f"{name}: exit {done.returncode}")
    # Reports name the folders they were written to: the record is the same
    # wherever it is made.
    for path in outdir.rglob("*"):
        if path.is_file() and path.suffix != ".mcap":
            path.write_bytes(path.read_bytes().replace(str(outdir).encode(), b"<OUT>"))


def normalised(value):
    """A report's JSON with schema_version left out, and warnings and skip
    reasons by their message."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if key == "schema_version":
                continue
            if key == "warnings" and isinstance(item, list):
                item = [w["message"] if isinstance(w, dict) else w for w in item]
            if key == "reason" and isinstance(item, dict) and "message" in item:
                item = item["message"]
            out[key] = normalised(item)
        return out
    if isinstance(value, list):
        return [normalised(v) for v in value]
    return value


def same_json(a, b):
    try:
        return normalised(json.loads(a)) == normalised(json.loads(b))
    except ValueError:
        return False


def mcap_records(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        messages = [(c.topic, s.name if s else "", m.log_time, m.publish_time, m.sequence, m.data)
                    for s, c, m in reader.iter_messages(log_time_order=False)]
        attachments = [(a.name, a.media_type, a.log_time, a.data) for a in reader.iter_attachments()]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
    return header, messages, attachments, metadata


def same_mcap(a, b):
    ha, ma, aa, da = mcap_records(a)
    hb, mb, ab, db = mcap_records(b)
    if (ha.profile, ha.library) != (hb.profile, hb.library) or ma != mb or len(aa) != len(ab):
        return False
    for x, y in zip(aa, ab):
        if x[:3] != y[:3] or not (x[3] == y[3] or (x[1] == "application/json" and same_json(x[3], y[3]))):
            return False
    for (na, va), (nb, vb) in zip(da, db):
        if na != nb or set(va) != set(vb):
            return False
        for key in va:
            if va[key] != vb[key] and not same_json(va[key], vb[key]):
                return False
    return len(da) == len(db)


def compare(old, new):
    old, new = Path(old), Path(new)
    names = sorted({p.relative_to(old) for p in old.rglob("*") if p.is_file()}
                   | {p.relative_to(new) for p in new.rglob("*") if p.is_file()})
    differ = []
    for name in names:
        a, b = old / name, new / name
        if not a.exists() or not b.exists():
            differ.append(f"{name}: only in {'new' if b.exists() else 'old'}")
            continue
        x, y = a.read_bytes(), b.read_bytes()
        if x == y:
            continue
        if name.suffix == ".json" and same_json(x, y):
            continue
        if name.suffix == ".mcap" and same_mcap(a, b):
            continue
        differ.append(f"{name}: differs")
    for line in differ:
        print(line)
    print(f"{len(names)} files, {len(differ)} differ")
    return not differ


def main():
    if len(sys.argv) == 4 and sys.argv[1] == "run":
        run(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(0 if compare(sys.argv[2], sys.argv[3]) else 1)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
