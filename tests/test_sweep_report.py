"""What a sweep reports (pcbf_rt/sweep/report.py): summary.json and the two figures.

The summary is built from a real sweep plan and table rows written out here, so every count,
ranking and ratio is known exactly. The figures are checked as files: valid PNGs of the size
their figure size and DPI give (7 × 5 in and 10 × 4 in at 110 dpi).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import pytest

from pcbf_rt.sweep.engine import SweepRun
from pcbf_rt.sweep.report import WORST, summary, write_figures, write_summary
from pcbf_rt.sweep.spec import SweepPlan, parse_sweep

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PNG = b"\x89PNG\r\n\x1a\n"


def _plan(grid: dict[str, list[Any]], **sweep: Any) -> SweepPlan:
    data: dict[str, Any] = {"base": "acc_sudden_stop", "grid": grid}
    if sweep:
        data["sweep"] = sweep
    return parse_sweep(data, "s.toml", CONFIGS)


def _row(case: int, status: str, min_h: float | None, *, mu: float = 0.1,
         backend: str = "daqp", steps: int = 30, p50: float = 10.0, p99: float = 20.0,
         error: str = "") -> dict[str, Any]:
    row = {"case": case, "key": f"k{case:02d}", "model.mu": mu, "filter.backend": backend,
           "status": status, "error": error, "violations": int(status == "fail"),
           "unsafe_steps": 0, "non_optimal": 0, "steps": steps, "solve_us.p50": p50,
           "solve_us.p99": p99}
    if min_h is not None:
        row["min_h"] = min_h
    return row


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


ROWS = [_row(0, "pass", 0.5, mu=0.1), _row(1, "fail", -0.25, mu=0.2),
        _row(2, "error", None, mu=0.3, error="ModelError: boom", steps=0),
        _row(3, "pass", math.nan, mu=0.4), _row(4, "pass", 0.01, mu=0.5)]


def test_the_summary_counts_ranks_and_times_the_rows() -> None:
    plan = _plan({"model.mu": [0.1, 0.2, 0.3, 0.4, 0.5]}, description="five gains")
    run = SweepRun(cases=5, ran=4, skipped=1, duplicates=0, lost=0, wall_s=2.0,
                   validate_s=0.12345, engine="serial", workers=1, rows=ROWS, redraws=(3, 1))
    out = summary(plan, run)
    assert (out["sweep"], out["description"], out["file"], out["varied"], out["cases"]) == (
        "s", "five gains", "s.toml", ["model.mu"], 5)
    assert out["base"] == str(CONFIGS / "acc_sudden_stop.toml")
    assert (out["rows"], out["passed"], out["failed"], out["errors"]) == (5, 3, 1, 1)
    assert (out["ran"], out["skipped"], out["duplicates"], out["lost"]) == (4, 1, 0, 0)
    assert out["interrupted"] is False
    assert out["redraws"] == {"safe_set": 3, "require": 1}
    assert out["steps"] == 4 * 30 and out["min_h"] == -0.25  # NaN and missing min_h ignored
    assert [w["case"] for w in out["worst"]] == [1, 4, 0, 2, 3]  # by min h, unknown last
    assert out["worst"][0] == {"case": 1, "key": "k01", "status": "fail", "min_h": -0.25,
                               "violations": 1, "unsafe_steps": 0, "non_optimal": 0,
                               "values": {"model.mu": 0.2}}
    assert out["failing"] == [
        {"case": 1, "key": "k01", "status": "fail", "error": "", "values": {"model.mu": 0.2}},
        {"case": 2, "key": "k02", "status": "error", "error": "ModelError: boom",
         "values": {"model.mu": 0.3}}]
    assert (out["engine"], out["workers"], out["validate_s"], out["wall_s"]) == (
        "serial", 1, 0.123, 2.0)
    assert out["cases_per_s"] == 2.0  # 4 cases run in 2 s
    assert out["machine"]["cores"] >= 1 and len(out["machine"]["load_average_end"]) == 3


def test_the_worst_list_is_cut_and_a_run_without_time_has_no_rate() -> None:
    rows = [_row(i, "pass", float(i)) for i in range(WORST + 5)]
    out = summary(_plan({"model.mu": [0.1]}), SweepRun(cases=15, rows=rows))
    assert [w["case"] for w in out["worst"]] == list(range(WORST))
    assert out["failing"] == [] and out["cases_per_s"] is None and out["min_h"] == 0.0
    empty = summary(_plan({"model.mu": [0.1]}), SweepRun(cases=1))
    assert (empty["rows"], empty["steps"], empty["min_h"], empty["worst"]) == (0, 0, None, [])


def test_the_summary_file_is_indented_utf8_json(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    write_summary({"unit": "µs", "where": tmp_path, "n": 1}, path)
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and '  "unit": "µs"' in text  # not escaped, two-space indent
    assert json.loads(text) == {"unit": "µs", "where": str(tmp_path), "n": 1}


@pytest.mark.parametrize("grid", [
    {"model.mu": [0.1, 0.2, 0.3, 0.4, 0.5]},  # one numeric axis: y is min h
    {"model.mu": [0.1, 0.2, 0.3, 0.4, 0.5], "filter.backend": ["daqp", "osqp"]},  # categories
])
def test_both_figures_are_written_for_cases_that_ran(tmp_path: Path, grid: dict) -> None:
    plan = _plan(grid)
    rows = [*ROWS, _row(5, "pass", 0.3, mu=50.0, backend="osqp", p50=1e3, p99=5e3)]
    paths = write_figures(plan, rows, tmp_path)
    assert paths == [tmp_path / "map.png", tmp_path / "latency_ecdf.png"]
    assert _png_size(paths[0]) == (770, 550) and _png_size(paths[1]) == (1100, 440)


def test_no_figure_without_a_case_that_ran(tmp_path: Path) -> None:
    plan = _plan({"model.mu": [0.1]})
    assert write_figures(plan, [_row(0, "error", None, error="x")], tmp_path) == []
    assert write_figures(plan, [], tmp_path) == []
    assert list(tmp_path.iterdir()) == []
