"""Shortened long-run stability check (10^4 calls; benchmarks/long_run.py runs 10^6).

Asserts memory and parameter accuracy only: latency drift is a benchmark figure, not a test.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import long_run


def test_ten_thousand_calls_no_growth_no_drift_in_k() -> None:
    out = long_run.run(10_000, "daqp", window=1000)
    assert out["non_optimal_steps"] == 0 and out["min_rho"] >= 0.0
    # the per-call record is freed: what tracemalloc still holds after 9,000 more calls is
    # bounded by a few kB of interpreter caches, not 9,000 records (~1 kB each)
    assert out["growth_bytes"] < 16_000, out
    # k after 10^4 retraction steps matches an extended-precision replay to rounding level
    assert out["k_abs_error_vs_extended"] < 1e-9, out
    # the results file records the machine and every version (results-file standard)
    machine = out["machine"]
    assert machine["cores"] >= 1 and machine["cpu_model"], machine
    assert machine["versions"]["daqp"] and machine["blas"]["numpy"] == np.__version__, machine
