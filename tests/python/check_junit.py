#!/usr/bin/env python3
"""Reads the JUnit XML of `umbmark check` with an independent JUnit parser
(junitparser): one test case per run and threshold, failures where a
threshold is exceeded.

usage: check_junit.py UMBMARK_BINARY
"""
import subprocess
import sys
import tempfile
from pathlib import Path

from junitparser import Failure, JUnitXml

ROOT = Path(__file__).resolve().parents[2]


def main(binary):
    with tempfile.TemporaryDirectory() as out:
        junit = Path(out) / "junit.xml"
        run = subprocess.run(
            [binary, "check", str(ROOT / "fixtures/umbmark-noisy.mcap"), str(ROOT / "fixtures/umbmark-clean.mcap"),
             "--report-only", "--out", out, "--junit", str(junit),
             "--max-e-max-syst-m", "0.4", "--max-e-max-syst-after-m", "0.05", "--min-laps-per-direction", "5"],
            capture_output=True, text=True)
        assert run.returncode == 1, (run.returncode, run.stdout, run.stderr)
        xml = JUnitXml.fromfile(str(junit))
        cases = [case for suite in xml for case in suite]
        assert len(cases) == 6, [c.name for c in cases]
        failed = [(c.classname, c.name) for c in cases if any(isinstance(r, Failure) for r in c.result)]
        # The noisy run's E_max,syst (453 mm) exceeds 0.4 m; everything else passes.
        assert failed == [("umbmark-noisy", "max_e_max_syst_m")], failed
        print(f"junit: {len(cases)} test cases read, failures {failed}")


if __name__ == "__main__":
    main(sys.argv[1])
