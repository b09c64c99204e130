"""umbmark against a real S3-compatible server (s3s-fs) on 127.0.0.1.

Run by .ci/s3-checks, which installs the server and the Python packages:

    python tests/s3/check_s3.py UMBMARK S3S_FS

Writes its recordings with the Python `mcap` writer (a camera-heavy
recording whose camera chunks are apart from the encoders', as recorders
that buffer per channel write them, and one without any index), serves
them from s3s-fs, and checks that umbmark

- calibrates from the server the same as from the local file, after
  fetching a few percent of the heavy recording (report.json's `fetched`);
- streams an object without an index once (every byte fetched once);
- writes its outputs to the server, the same bytes as to a local folder;
- merges shards written to the server with `umbmark summarize`;
- fails in one clear line, exit 1, on a missing object, on wrong
  credentials, and when the connection is cut in the middle of an object.
"""

import json
import os
import random
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "fixtures" / "umbmark-clean.mcap"
ACCESS, SECRET = "umbmark-test", "umbmark-secret"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def copy_with_camera(source, destination, camera_hz=2.0, image_bytes=100_000, indexed=True):
    """`source`'s channels and metadata, then (when `camera_hz`) a camera
    channel of incompressible images over the same time, in chunks of its
    own; `indexed=False` writes no index and no summary."""
    with open(source, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
        messages = [(c, m) for _, c, m in reader.iter_messages()]
    rng = random.Random(7)
    with open(destination, "wb") as out:
        options = dict(chunk_size=1 << 20, compression=CompressionType.ZSTD)
        if not indexed:
            options.update(
                index_types=IndexType.NONE,
                repeat_channels=False,
                repeat_schemas=False,
                use_statistics=False,
                use_summary_offsets=False,
            )
        writer = Writer(out, **options)
        writer.start(profile="", library="check_s3.py")
        for m in metadata:
            writer.add_metadata(m.name, m.metadata)
        ids = {}
        for cid, channel in sorted(summary.channels.items()):
            schema = summary.schemas[channel.schema_id]
            sid = writer.register_schema(schema.name, schema.encoding, schema.data)
            ids[cid] = writer.register_channel(channel.topic, channel.message_encoding, sid)
        for channel, m in messages:
            writer.add_message(ids[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        if camera_hz:
            camera = writer.register_channel("/camera/image", "application/octet-stream", 0)
            start, end = messages[0][1].log_time, messages[-1][1].log_time
            t, step, seq = start, int(1e9 / camera_hz), 0
            while t <= end:
                writer.add_message(camera, t, rng.randbytes(image_bytes), t, seq)
                t += step
                seq += 1
        writer.finish()


class Server:
    """s3s-fs serving `root` on 127.0.0.1."""

    def __init__(self, binary, root):
        self.root = Path(root)
        self.port = free_port()
        self.process = subprocess.Popen(
            [binary, "--host", "127.0.0.1", "--port", str(self.port),
             "--access-key", ACCESS, "--secret-key", SECRET, str(root)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                time.sleep(0.1)
        raise SystemExit("s3s-fs did not start")

    def stop(self):
        self.process.terminate()
        self.process.wait(timeout=10)


class CuttingProxy:
    """Forwards to the server; cuts every response after `limit` bytes."""

    def __init__(self, port, limit=64 * 1024):
        self.target, self.limit = port, limit
        self.listener = socket.socket()
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(16)
        self.port = self.listener.getsockname()[1]
        threading.Thread(target=self.accept, daemon=True).start()

    def accept(self):
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target))
            threading.Thread(target=self.pipe, args=(client, upstream, None), daemon=True).start()
            threading.Thread(target=self.pipe, args=(upstream, client, self.limit), daemon=True).start()

    @staticmethod
    def pipe(source, sink, limit):
        sent = 0
        try:
            while True:
                data = source.recv(65536)
                if not data:
                    break
                if limit is not None and sent + len(data) > limit:
                    sink.sendall(data[: limit - sent])
                    break
                sink.sendall(data)
                sent += len(data)
        except OSError:
            pass
        for s in (source, sink):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()


def umbmark(binary, port, *args, secret=SECRET):
    env = dict(
        os.environ,
        AWS_ACCESS_KEY_ID=ACCESS,
        AWS_SECRET_ACCESS_KEY=secret,
        AWS_ENDPOINT_URL=f"http://127.0.0.1:{port}",
        AWS_ALLOW_HTTP="true",
        AWS_REGION="us-east-1",
    )
    return subprocess.run([binary, *args], env=env, capture_output=True, text=True, timeout=600)


def expect(result, code, what):
    if result.returncode != code:
        raise SystemExit(
            f"{what}: exit {result.returncode}, expected {code}\n"
            f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}"
        )


def figures(report_path):
    """report.json without what names where the input came from."""
    report = json.loads(Path(report_path).read_text())

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in ("input", "fetched")}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(report)


def same_tree(a, b, a_named, b_named):
    """The same files with the same bytes, but for where the outputs are
    named in run.json's summary text (`a_named` in a's, `b_named` in b's)."""
    files_a = sorted(p.relative_to(a) for p in Path(a).rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in Path(b).rglob("*") if p.is_file())
    if files_a != files_b:
        raise SystemExit(f"{a} and {b} hold different files: {files_a} / {files_b}")
    for f in files_a:
        x, y = (Path(a) / f).read_bytes(), (Path(b) / f).read_bytes()
        if f.name == "run.json":
            x = x.replace(a_named.encode(), b"OUT")
            y = y.replace(b_named.encode(), b"OUT")
        if x != y:
            raise SystemExit(f"{a}/{f} and {b}/{f} differ")
    return len(files_a)


def main():
    binary, s3s = sys.argv[1], sys.argv[2]
    work = Path(tempfile.mkdtemp(prefix="umbmark-s3-"))
    root = work / "s3"
    bucket = root / "bags"
    bucket.mkdir(parents=True)
    copy_with_camera(FIXTURE, bucket / "heavy.mcap")
    copy_with_camera(FIXTURE, bucket / "plain.mcap", camera_hz=0, indexed=False)
    fleet = bucket / "fleet"
    fleet.mkdir()
    for name in ("umbmark-clean", "umbmark-noisy", "umbmark-short", "umbmark-between-samples"):
        shutil.copy(ROOT / "fixtures" / f"{name}.mcap", fleet / f"{name}.mcap")
    server = Server(s3s, root)
    port = server.port
    try:
        # 1. The heavy recording from the server, report only: a few percent
        # fetched, the figures of the local file.
        out = work / "heavy-remote"
        r = umbmark(binary, port, "-v", "calibrate", "s3://bags/heavy.mcap", "--report-only", "--out", str(out))
        expect(r, 0, "calibrate s3://bags/heavy.mcap")
        report = json.loads((out / "heavy" / "report.json").read_text())
        fetched = report["sources"][0]["fetched"]
        share = fetched["fetched_bytes"] / fetched["size_bytes"]
        size = (bucket / "heavy.mcap").stat().st_size
        assert fetched["size_bytes"] == size, fetched
        assert share < 0.05, f"fetched {share:.1%} of the heavy recording"
        assert "fetched" in r.stderr and "bytes" in r.stderr, r.stderr
        local = work / "heavy-local"
        r = umbmark(binary, port, "calibrate", str(bucket / "heavy.mcap"), "--report-only", "--out", str(local))
        expect(r, 0, "calibrate the local heavy.mcap")
        assert figures(out / "heavy" / "report.json") == figures(local / "heavy" / "report.json")
        print(f"heavy: fetched {fetched['fetched_bytes']} of {size} bytes ({share:.2%}); same figures as the local file")

        # 2. An object without an index is streamed once.
        out = work / "plain"
        r = umbmark(binary, port, "calibrate", "s3://bags/plain.mcap", "--report-only", "--out", str(out))
        expect(r, 0, "calibrate s3://bags/plain.mcap")
        fetched = json.loads((out / "plain" / "report.json").read_text())["sources"][0]["fetched"]
        assert fetched["fetched_bytes"] == fetched["size_bytes"], fetched
        print(f"plain (no index): streamed once, {fetched['fetched_bytes']} bytes")

        # 3. Outputs to the server: the same bytes as to a local folder.
        r = umbmark(binary, port, "calibrate", "s3://bags/heavy.mcap", "--out", "s3://bags/out/")
        expect(r, 0, "calibrate to s3://bags/out/")
        assert "s3://bags/out/heavy/report.json" in r.stdout, r.stdout
        local = work / "heavy-to-local"
        r = umbmark(binary, port, "calibrate", "s3://bags/heavy.mcap", "--out", str(local))
        expect(r, 0, "calibrate to a local folder")
        n = same_tree(local / "heavy", bucket / "out" / "heavy", str(local), "s3://bags/out")
        leftovers = [p.name for p in (bucket / "out").rglob("*") if ".umbmark-" in p.name]
        assert not leftovers, f"temporary objects left: {leftovers}"
        print(f"outputs: {n} files in s3://bags/out/heavy/, byte for byte the local ones")
        r = umbmark(binary, port, "correct", "--calibration", "s3://bags/out/heavy/report.json",
                    "s3://bags/plain.mcap", "--out", "s3://bags/corrected/")
        expect(r, 0, "correct from and to the server")
        corrected = bucket / "corrected" / "plain" / "plain.umbmark.mcap"
        assert r.stdout.strip() == "s3://bags/corrected/plain/plain.umbmark.mcap", r.stdout
        with open(corrected, "rb") as f:
            topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
        assert "/umbmark/odometry/corrected" in topics, topics
        print("correct: the report and the recording read from the server, the copy written there")

        # 4. Shards on the server, merged there.
        for k in (0, 1):
            r = umbmark(binary, port, "calibrate", "s3://bags/fleet/", "--report-only",
                        "--shard", f"{k}/2", "--out", "s3://bags/fleet-out/")
            expect(r, 0, f"shard {k}/2")
        r = umbmark(binary, port, "summarize", "s3://bags/fleet-out/", "--out", "s3://bags/fleet-out/")
        expect(r, 0, "summarize s3://bags/fleet-out/")
        one = work / "fleet-one"
        r = umbmark(binary, port, "calibrate", "s3://bags/fleet/", "--report-only", "--out", str(one))
        expect(r, 0, "the fleet on one machine")
        for f in ("summary.json", "summary.md"):
            assert (one / f).read_bytes() == (bucket / "fleet-out" / f).read_bytes(), f
        print("shards: 2 shards on the server merge into the summary of one machine")

        # 5. Failures: one clear line, exit 1.
        r = umbmark(binary, port, "calibrate", "s3://bags/missing.mcap", "--out", str(work / "missing"))
        expect(r, 1, "a missing object")
        errors = [l for l in r.stderr.splitlines() if l.startswith("error")]
        assert len(errors) == 1 and "s3://bags/missing.mcap" in errors[0] and "no such object" in errors[0], r.stderr
        r = umbmark(binary, port, "calibrate", "s3://bags/heavy.mcap", "--out", str(work / "denied"), secret="wrong")
        expect(r, 1, "wrong credentials")
        errors = [l for l in r.stderr.splitlines() if l.startswith("error")]
        assert len(errors) == 1 and "s3://bags/heavy.mcap" in errors[0], r.stderr
        print(f"missing object and wrong credentials: {errors[0]}")
        proxy = CuttingProxy(port)
        started = time.monotonic()
        r = umbmark(binary, proxy.port, "calibrate", "s3://bags/heavy.mcap", "--out", str(work / "cut"))
        expect(r, 1, "a connection cut in the middle of the object")
        errors = [l for l in r.stderr.splitlines() if l.startswith("error")]
        assert len(errors) == 1 and "s3://bags/heavy.mcap" in errors[0], r.stderr
        assert not (work / "cut" / "heavy" / "report.json").exists(), "a report after a cut connection"
        print(f"cut connection: after {time.monotonic() - started:.1f} s of retries: {errors[0]}")
    finally:
        server.stop()
    shutil.rmtree(work)
    print("s3: all checks passed")


if __name__ == "__main__":
    main()
