"""benchmarks/model_share.py intercepts the model's callables it claims to time.

A benchmark, not a timed test: only that every wrapped callable was reached (a refactor that
bound them elsewhere would silently read 0) and that the parts fit inside their phases.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import model_share


def test_model_callables_are_timed_inside_their_phases() -> None:
    out = model_share.measure(1)
    rows, guard, phase = out["model_in_rows_us"], out["model_in_guard_us"], out["phase_p50_us"]
    assert out["calls"] == 500
    assert 0.0 < rows["p50_with_wrappers"] < phase["rows"], out
    assert 0.0 < guard["p50_with_wrappers"] < phase["guard"], out
    assert out["wrapper_cost_ns"] > 0.0 and out["machine"]["versions"]["daqp"], out
