"""Smoke run of the Python comparison bench (benches/bench_python.py --quick): it must finish and
print its table, including a numpy row for every workload; no timing is asserted."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benches" / "bench_python.py"


def test_bench_quick_runs_and_prints_the_table() -> None:
    done = subprocess.run(
        [sys.executable, str(BENCH), "--quick"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    header = "| workload | implementation | semantics | time per call | throughput |"
    assert any(line.startswith(header) for line in lines), done.stdout
    rows = [line for line in lines if line.startswith("| W")]
    for workload in ("| W1 ", "| W2 ", "| W3 F_", "| W3 PushCube", "| W3 PrefixMonitor"):
        implementations = {row.split("|")[2].strip() for row in rows if row.startswith(workload)}
        assert {"video2stl", "numpy"} <= implementations, (workload, implementations)
    # the numpy implementation agrees with the kernel wherever it reports a difference
    for row in rows:
        diff = row.split("|")[7].strip()
        if diff != "-":
            assert float(diff) < 1e-9, row
