"""The on-demand benchmarks still run (tiny sizes; the figures themselves are not asserted)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO


@pytest.mark.parametrize(
    "args",
    [
        ["benchmarks/bench_decision.py", "--repeat", "20"],
        ["benchmarks/bench_prefix.py", "--episodes", "4"],
        ["benchmarks/bench_concurrency.py", "--delay", "0.01", "--levels", "2"],
        ["benchmarks/bench_core.py", "--episodes", "6"],
        ["benchmarks/bench_vab.py", "--episodes", "3"],
        ["benchmarks/bench_server.py", "--seconds", "1", "--connections", "4"],
        ["benchmarks/bench_fuzz.py", "--cases", "300"],
        ["benchmarks/bench_soak.py", "--requests", "300", "--warmup", "50", "--concurrency", "8"],
        "benchmarks/bench_executors.py --episodes 4 --step-ms 2 --workers 2 --executors async process".split(),
        "benchmarks/bench_replicas.py --episodes 8 --calls 3 --fast-ms 5 --slow-ms 20 --outage-at 0.05 --outage-s 0.1".split(),
    ],
    ids=lambda a: a[0],
)
@pytest.mark.slow
def test_benchmark_runs(args):
    proc = subprocess.run(
        [sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
