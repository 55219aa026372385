"""The Markdown tables of a results document (pcbf_rt.bench.tables), on constructed records."""

from __future__ import annotations

import math
from typing import Any

import pytest

from pcbf_rt.bench import tables


def cells(line: str) -> list[str]:
    """The cells of a Markdown table row, stripped."""
    assert line.startswith("|") and line.endswith("|"), line
    return [c.strip() for c in line[1:-1].split("|")]


def check_shape(lines: list[str]) -> list[dict[str, str]]:
    """Header, separator and every row have the header's columns; rows keyed by header."""
    rows = [ln for ln in lines if ln.startswith("|")]
    head, sep, body = cells(rows[0]), cells(rows[1]), rows[2:]
    assert len(sep) == len(head) and all(set(c) <= set("-:") and c for c in sep)
    out = []
    for ln in body:
        row = cells(ln)
        assert len(row) == len(head), ln
        out.append(dict(zip(head, row, strict=True)))
    return out


@pytest.mark.parametrize(("value", "text"), [
    (None, "–"), (math.nan, "–"), (0.0, "0"), (math.inf, "∞"), (7, "7"),
    (3.14159, "3.14"), (0.0123456, "0.0123"), (12.0, "12"), (999.4, "999"),
    (1000.0, "1,000"), (1234.6, "1,235"), (12_345_678.9, "12,345,679"), (-2500.0, "-2,500"),
    (0.00099, "9.9e-04"), (1.5e-7, "1.5e-07"), (-0.5, "-0.5")])
def test_fmt_gives_three_significant_digits_separators_and_a_dash_for_none(
        value: Any, text: str) -> None:
    assert tables.fmt(value) == text


def test_fmt_digits_sets_the_significant_digits_below_a_thousand() -> None:
    assert tables.fmt(3.14159, 5) == "3.1416"
    assert tables.fmt(3.14159, 1) == "3"
    assert tables.fmt(31415.9, 1) == "31,416"  # from a thousand on: whole numbers


def result(scenario: str, method: str, **extra: Any) -> dict[str, Any]:
    rec = {"scenario": scenario, "method": method, "n": 1200, "p50_us": 4.0, "p90_us": 5.0,
           "p99_us": 9.5, "p999_us": 30.0, "max_us": 1500.0, "mean_us": 4.5,
           "miss_1khz": 0.0025, "miss_10khz": 0.5, "non_optimal": 2, "failures": 1}
    return {**rec, **extra}


def test_results_table_has_a_row_per_method_of_the_scenario_only() -> None:
    recs = [result("a", "pcbf_rt:native", c_step_p50_us=1.25, c_step_p99_us=2.0,
                   p50_over_floor=0.31, max_abs_du_ref=0.0),
            result("b", "floor:daqp"), result("a", "floor:daqp", max_abs_du_sdp=2.5e-5)]
    rows = check_shape(tables.results_table(recs, "a"))
    assert [r["method"] for r in rows] == ["`pcbf_rt:native`", "`floor:daqp`"]
    native, floor = rows
    assert native["n"] == "1200" and native["max µs"] == "1,500"
    assert native["C step p50 / p99 µs"] == "1.25 / 2"
    assert native["miss 1 kHz"] == "0.25 %" and native["miss 10 kHz"] == "50 %"
    assert native["p50 / floor"] == "0.31" and native["non-opt. / failed"] == "2 / 1"
    assert floor["C step p50 / p99 µs"] == "–" and floor["p50 / floor"] == "–"
    assert floor["max abs u − u_SDP"] == "2.5e-05"
    assert check_shape(tables.results_table(recs, "c")) == []


def test_results_table_shows_a_nan_miss_rate_as_a_dash() -> None:
    rows = check_shape(tables.results_table([result("a", "m", miss_1khz=math.nan)], "a"))
    assert rows[0]["miss 1 kHz"] == "–"


def tgt(**kw: Any) -> dict[str, Any]:
    base = {"scenario": "s", "description": "d", "value": 0.3, "limit": 0.4,
            "per_repeat": [0.3, 0.35], "met": True, "missed_by_factor": None,
            "margin_factor": 4 / 3}
    return {**base, **kw}


def test_targets_table_says_met_with_its_margin_missed_by_a_factor_or_not_measured() -> None:
    rows = check_shape(tables.targets_table([
        tgt(), tgt(margin_factor=None),
        tgt(value=1.0, met=False, missed_by_factor=2.5, margin_factor=None),
        tgt(value=1024.0, limit=0.0, met=False, missed_by_factor=1024.0, margin_factor=None),
        tgt(value=None, met=None, margin_factor=None, per_repeat=[])]))
    assert [(r["met"], r["by"]) for r in rows] == [
        ("yes", "1.33× to spare"), ("yes", "–"), ("**no**", "missed 2.50×"),
        ("**no**", "missed 1,024 B"), ("not measured", "–")]
    assert rows[0]["per repeat"] == "0.3, 0.35" and rows[0]["limit"] == "0.4"
    assert rows[3]["limit"] == "0" and rows[4]["measured"] == "–"
    assert rows[4]["per repeat"] == ""


def test_gap_table_shows_missing_daqp_and_python_engine_as_dashes() -> None:
    full = {"scenario": "s", "call_p50": 3.5, "call_p99": 7.0, "c_step_p50": 1.0,
            "c_step_p99": 1.5, "c_solve_p50": 0.8, "daqp_p50": 0.75, "daqp_p99": 1.2,
            "solves_per_step": 1.0, "python_side_p50": 2.5, "beyond_daqp_p50": 0.25,
            "python_engine_p50": 14.0, "python_over_native": 4.0}
    part = {**full, "scenario": "t", "daqp_p50": None, "daqp_p99": None,
            "solves_per_step": None, "beyond_daqp_p50": None, "python_engine_p50": None,
            "python_over_native": None}
    rows = check_shape(tables.gap_table([full, part]))
    assert rows[0]["call p50 / p99"] == "3.5 / 7" and rows[0]["Python / native"] == "4"
    assert rows[1]["DAQP alone p50 / p99"] == "– / –" and rows[1]["C step − DAQP"] == "–"
    assert rows[1]["call − C step"] == "2.5"


def alloc_rec(**kw: Any) -> dict[str, Any]:
    base = {"scenario": "loop", "method": "pcbf_rt:native", "calls": 1_000_000,
            "traced_bytes_baseline": 840, "traced_bytes_end": 1664, "traced_peak": 4408,
            "growth_bytes": 824, "growth_outside_harness_bytes": 16,
            "growth_after_first_checkpoint_bytes": 0, "slope_bytes_per_1e4_calls": 0.0,
            "non_optimal_steps": 0, "top_growth": []}
    return {**base, **kw}


def test_alloc_table_rows_and_the_three_largest_traced_differences() -> None:
    top = [{"where": f"f.py:{i}", "size_diff": 100 * (5 - i), "count_diff": 1}
           for i in range(5)]
    lines = tables.alloc_table([
        alloc_rec(c_heap_growth_bytes=4096, c_heap_calls=200_000, top_growth=top),
        alloc_rec(method="pcbf_rt:daqp", growth_bytes=-8)])
    rows = check_shape(lines)
    assert rows[0]["calls"] == "1,000,000" and rows[0]["peak B"] == "4,408"
    assert rows[0]["C heap growth B (calls)"] == "4,096 (200,000)"
    assert rows[1]["C heap growth B (calls)"] == "–" and rows[1]["growth B"] == "-8"
    notes = [ln for ln in lines if "Largest traced differences" in ln]
    assert len(notes) == 2
    assert "f.py:0 +500 B (+1 blocks); f.py:1 +400 B" in notes[0] and "f.py:3" not in notes[0]
    assert notes[1].endswith("`pcbf_rt:daqp`: none.")


def scal(size: int, backend: str, p50: float, **kw: Any) -> dict[str, Any]:
    return {"axis": "pieces", "size": size, "backend": backend, "rows": 6 + size, "n_z": 4,
            "p50_us": p50, "p99_us": 2 * p50, "solver_p50_us": p50 / 4, "non_optimal": 0,
            **kw}


def test_scaling_table_has_a_column_per_backend_and_a_row_per_axis_and_size() -> None:
    from pcbf_rt.bench import scaling

    recs = [scal(1, "native", 2.0, c_step_p50_us=0.5), scal(1, "daqp", 8.0),
            scal(1, "osqp", 40.0),
            {"axis": "pieces", "size": 2, "backend": "native", "error": "BuildError: cc"},
            scal(2, "daqp", 9.0, non_optimal=3), scal(2, "osqp", 4.5),
            scal(512, "daqp", 90.0, extended=True)]
    cross = {"p50_us": scaling.crossovers(recs),
             "solver_p50_us": scaling.crossovers(recs, "solver_p50_us")}
    lines = tables.scaling_table(recs, cross)
    head = cells(lines[0])
    assert head[3:6] == ["native p50 / p99 µs", "daqp p50 / p99 µs", "osqp p50 / p99 µs"]
    rows = check_shape(lines)
    assert [(r["axis"], r["size"]) for r in rows] == [
        ("pieces", "1"), ("pieces", "2"), ("pieces", "512 (ext.)")]
    one, two, big = rows
    assert one["rows × n_z"] == "7 × 4" and one["native C step p50 µs"] == "0.5"
    assert one["OSQP / best dense (call p50)"] == "20 (native)"
    assert one["solver share of p50 (native, daqp)"] == "25 %, 25 %"
    assert two["native p50 / p99 µs"] == "not built" and two["native C step p50 µs"] == "–"
    assert two["OSQP / best dense (call p50)"] == "0.5 (daqp)"
    assert two["non-optimal steps"] == "daqp 3" and one["non-optimal steps"] == "0"
    assert big["osqp p50 / p99 µs"] == "–" and big["OSQP / best dense (call p50)"] == "–"


def test_marginal_lines_are_one_bullet_per_backend_with_its_sizes() -> None:
    marg = {"per_backend": {
        "native": {"average": 0.05, "fit": 0.04, "last": 0.06, "sizes": [1, 16, 256],
                   "largest": 256, "c_step_average": 0.02},
        "daqp": {"average": 0.5, "fit": 0.45, "last": 0.55, "sizes": [2, 4], "largest": 4}}}
    lines = tables.marginal_lines(marg)
    assert len(lines) == 2 and all(ln.startswith("- marginal cost per piece") for ln in lines)
    assert "`native`: 0.05 µs on average from 1 to 256 pieces" in lines[0]
    assert "C step 0.02" in lines[0] and "C step" not in lines[1]
    assert "from 2 to 4 pieces" in lines[1]
    assert tables.marginal_lines({}) == []


def test_compile_table_has_a_row_per_model_with_its_error() -> None:
    ok = {"model": "acc", "rows": 9, "n_z": 3, "first_constructor_s": 0.25,
          "first_native_s": 0.21, "first_model_build_s": 0.2, "cached_constructor_s": 0.05,
          "cached_native_s": 0.012, "python_constructor_s": 0.025,
          "model_object_bytes": 27_296, "error": None}
    bad = {**ok, "model": "lmi", "rows": None, "cached_constructor_s": None,
           "cached_native_s": None, "model_object_bytes": None, "error": "cc timed out"}
    lines = tables.compile_table({"runtime_build_s": 0.738, "runtime_compiled": True,
                                  "models": [ok, bad]})
    assert "0.74 s (compiled: True)." in lines[0] and "builtin" not in lines[0]
    with_builtin = tables.compile_table({"runtime_build_s": 0.738, "runtime_compiled": True,
                                         "call_builtin_s": 0.254, "call_builtin_error": None,
                                         "models": [ok]})
    assert with_builtin[0].endswith("The call's builtin (once per interpreter): 0.25 s.")
    missing = tables.compile_table({"runtime_build_s": 0.738, "runtime_compiled": True,
                                    "call_builtin_s": 0.001, "models": [ok],
                                    "call_builtin_error": "no Python.h"})
    assert missing[0].endswith("0.00 s (no Python.h).")
    rows = check_shape(lines)
    assert rows[0]["rows × n_z"] == "9 × 3" and rows[0]["model object kB"] == "27"
    assert rows[0]["error"] == "" and rows[1]["error"] == "cc timed out"
    assert rows[1]["rows × n_z"] == "–" and rows[1]["cached: constructor s"] == "–"


def test_summary_table_is_methods_by_scenarios_with_a_dash_where_not_measured() -> None:
    recs = [{"scenario": "a", "method": "m1", "p50_us": 3.0, "p99_us": 7.5},
            {"scenario": "b", "method": "m2", "p50_us": 1500.0, "p99_us": 2000.0},
            {"scenario": "b", "method": "m1", "p50_us": 4.0, "p99_us": 8.0}]
    lines = tables.summary_table(recs)
    assert cells(lines[0]) == ["method", "a", "b"]
    rows = check_shape(lines)
    assert rows == [{"method": "`m1`", "a": "3 / 7.5", "b": "4 / 8"},
                    {"method": "`m2`", "a": "–", "b": "1,500 / 2,000"}]
