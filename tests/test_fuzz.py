"""The fuzzer over every family (CLI, API, sessions, .npz, surface files) ends clean.

A bounded run here (300 cases; ``LBCORE_FUZZ_CASES`` for more): every case must end in a
valid result or a one-line refusal, with no crash, hang or traceback and no worker over
1 GB. The fuzzer runs its cases in worker processes of its own, so a crash is caught.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_generated_inputs_end_in_a_result_or_one_line():
    cases = os.environ.get("LBCORE_FUZZ_CASES", "300")
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "fuzz.py"), "--cases", cases,
                          "--seed", "3", "--workers", "2", "--memory-mb", "1024"],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    table = run.stdout
    assert "surface" in table and "traceback" in table
    rows = [line.split() for line in table.splitlines() if line.startswith("all ")]
    ok, refused, traceback, crash, hang = (int(v) for v in rows[0][1:6])
    assert ok + refused == int(cases) and traceback == crash == hang == 0
    assert ok > 0 and refused > 0  # both kinds of ending were exercised
