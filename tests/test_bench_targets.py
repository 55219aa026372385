"""The performance targets and the native engine's gap table (pcbf_rt.bench.targets)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from pcbf_rt.bench import targets


def test_an_upper_limit_is_met_at_the_limit_and_missed_just_above_it() -> None:
    at = targets.target("tail", "s", 3.0, [], 3.0, True, "p99 / p50 ≤ 3")
    assert at["met"] is True and at["margin_factor"] == 1.0 and at["missed_by_factor"] is None
    above = targets.target("tail", "s", 3.3, [], 3.0, True, "p99 / p50 ≤ 3")
    assert above["met"] is False and above["margin_factor"] is None
    assert above["missed_by_factor"] == pytest.approx(1.1)  # value / limit
    below = targets.target("tail", "s", 1.5, [], 3.0, True, "")
    assert below["margin_factor"] == pytest.approx(2.0) and below["kind"] == "at_most"


def test_a_lower_limit_is_met_at_the_limit_and_missed_just_below_it() -> None:
    at = targets.target("cvxpy_vs_native", "s", 400.0, [], 400.0, False, "")
    assert at["met"] is True and at["margin_factor"] == 1.0 and at["kind"] == "at_least"
    below = targets.target("cvxpy_vs_native", "s", 320.0, [], 400.0, False, "")
    assert below["met"] is False and below["missed_by_factor"] == pytest.approx(1.25)
    above = targets.target("cvxpy_vs_native", "s", 1200.0, [], 400.0, False, "")
    assert above["margin_factor"] == pytest.approx(3.0)  # value / limit
    zero = targets.target("cbfpy_vs_native", "s", 0.0, [], 20.0, False, "")
    assert zero["met"] is False and zero["missed_by_factor"] == math.inf


def test_a_zero_limit_is_met_by_zero_and_missed_by_the_value_itself() -> None:
    zero = targets.target("alloc_growth", "w", 0.0, [], 0.0, True, "")
    assert zero["met"] is True and zero["margin_factor"] is None
    shrink = targets.target("alloc_growth", "w", -64.0, [], 0.0, True, "")
    assert shrink["met"] is True
    grown = targets.target("alloc_growth", "w", 512.0, [], 0.0, True, "")
    assert grown["met"] is False and grown["missed_by_factor"] == 512.0


@pytest.mark.parametrize("value", [None, math.nan])
def test_a_value_not_measured_has_no_verdict_and_no_factors(value: float | None) -> None:
    t = targets.target("compile_cached", "m", value, [0.1], 0.05, True, "text")
    assert t["met"] is None and t["value"] is None
    assert t["missed_by_factor"] is None and t["margin_factor"] is None
    assert (t["limit"], t["per_repeat"], t["description"]) == (0.05, [0.1], "text")


def rec(scenario: str, method: str, p50: float, p99: float | None = None,
        per: list[float] | None = None) -> dict[str, Any]:
    p99 = 2 * p50 if p99 is None else p99
    per = [p50] if per is None else per
    return {"scenario": scenario, "method": method, "p50_us": p50, "p99_us": p99,
            "p50_us_per_repeat": per, "p99_us_per_repeat": [p99] * len(per)}


def by_key(doc: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    out = {}
    for t in targets.evaluate(doc):
        if t["target"] == "cvxpy_vs_native":
            continue  # one per cvxpy solver that ran: the tests list these in order
        key = (t["target"], t["scenario"])
        assert key not in out, key
        out[key] = t
    return out


def test_each_lmi_variant_is_compared_with_its_own_floor_and_has_its_own_tail() -> None:
    doc = {"results": [
        rec("lmi", "pcbf_rt:native", 8.0, 24.0), rec("lmi", "floor:daqp", 40.0),
        rec("lmi", "pcbf_rt:native:norefine", 6.0, 30.0),
        rec("lmi", "floor:daqp:norefine", 10.0),
        rec("lmi", "pcbf_rt:native:nopredict", 7.0),  # no floor of this variant measured
        rec("lmi", "sdp:clarabel", 240.0), rec("lmi", "cvxpy:CLARABEL", 4000.0),
        rec("lmi", "cvxpy:SCS", 1600.0)]}
    by = by_key(doc)
    assert by[("native_vs_floor", "lmi")]["value"] == pytest.approx(0.2)
    assert by[("native_vs_floor", "lmi:norefine")]["value"] == pytest.approx(0.6)
    assert not by[("native_vs_floor", "lmi:norefine")]["met"]
    assert ("native_vs_floor", "lmi:nopredict") not in by
    assert by[("tail", "lmi")]["met"] and by[("tail", "lmi")]["value"] == 3.0  # at the limit
    assert by[("tail", "lmi:norefine")]["value"] == 5.0
    assert by[("tail", "lmi:nopredict")]["value"] == 2.0
    sdp = by[("clarabel_sdp_vs_native", "lmi")]
    assert sdp["value"] == 30.0 and not sdp["met"] and sdp["limit"] == targets.SDP_LIMIT
    cvx = [t for t in targets.evaluate(doc) if t["target"] == "cvxpy_vs_native"]
    assert [t["value"] for t in cvx] == [500.0, 200.0]  # CLARABEL met, SCS missed
    assert [t["met"] for t in cvx] == [True, False]


def test_speed_ratios_per_repeat_pair_the_repeats_and_skip_a_zero_denominator() -> None:
    doc = {"results": [rec("s", "pcbf_rt:native", 2.0, per=[2.0, 3.0, 2.5]),
                       rec("s", "floor:daqp", 8.0, per=[8.0, 0.0, 5.0]),
                       rec("s", "cbfpy", 50.0, per=[50.0, 60.0])]}
    by = by_key(doc)
    assert by[("native_vs_floor", "s")]["per_repeat"] == pytest.approx([0.25, 0.5])
    cbfpy = by[("cbfpy_vs_native", "s")]
    assert cbfpy["per_repeat"] == pytest.approx([25.0, 20.0]) and cbfpy["met"]
    assert by[("tail", "s")]["per_repeat"] == pytest.approx([2.0, 4 / 3, 1.6])


def test_a_scenario_without_the_native_engine_has_no_latency_targets() -> None:
    doc = {"results": [rec("s", "pcbf_rt:daqp", 10.0, 90.0), rec("s", "floor:daqp", 8.0),
                       rec("t", "pcbf_rt:native", 2.0)]}
    assert {t["scenario"] for t in targets.evaluate(doc)} == {"t"}
    assert targets.evaluate({"results": []}) == []


def test_alloc_targets_need_no_growth_after_the_first_checkpoint_and_of_the_c_heap() -> None:
    alloc = [{"scenario": "loop", "method": "pcbf_rt:native", "calls": 10_000, "warmup": 100,
              "series": [[1100, 800], [2100, 800]], "growth_after_first_checkpoint_bytes": 0,
              "c_heap_growth_bytes": 4096, "c_heap_calls": 5000},
             {"scenario": "loop", "method": "pcbf_rt:daqp", "calls": 10_000, "warmup": 100,
              "growth_after_first_checkpoint_bytes": 48}]
    by = by_key({"results": [], "alloc": alloc})
    native = by[("alloc_growth", "loop pcbf_rt:native")]
    assert native["met"] is True and "from call 1,100 to 10,000" in native["description"]
    heap = by[("alloc_c_heap", "loop pcbf_rt:native")]
    assert heap["met"] is False and heap["missed_by_factor"] == 4096.0
    daqp = by[("alloc_growth", "loop pcbf_rt:daqp")]
    assert daqp["missed_by_factor"] == 48.0 and "from call 100 to" in daqp["description"]
    assert ("alloc_c_heap", "loop pcbf_rt:daqp") not in by
    unmeasured = by_key({"results": [], "alloc": [{**alloc[1], "method": "m"}][:1]})
    assert unmeasured[("alloc_growth", "loop m")]["met"] is False
    del alloc[1]["growth_after_first_checkpoint_bytes"]
    assert by_key({"results": [], "alloc": alloc[1:]})[
        ("alloc_growth", "loop pcbf_rt:daqp")]["met"] is None


def test_the_piece_target_has_no_verdict_when_scaling_ran_without_two_native_sizes() -> None:
    by = by_key({"results": [], "scaling": [{"axis": "pieces", "size": 1}], "marginal": {}})
    t = by[("marginal_per_piece", "synthetic pieces")]
    assert t["met"] is None and "not measured" in t["description"]
    assert by_key({"results": []}) == {}  # no scaling sweep: no piece target at all
    met = by_key({"results": [], "marginal": {"per_backend": {"native": {
        "average": targets.PIECE_LIMIT_US, "sizes": [1, 256], "largest": 256}}}})
    assert met[("marginal_per_piece", "synthetic pieces")]["met"] is True


def test_compile_targets_are_judged_at_their_limits_and_name_the_build_error() -> None:
    models = [{"model": "a", "first_constructor_s": targets.FIRST_LIMIT_S,
               "cached_constructor_s": targets.CACHED_LIMIT_S * 1.5, "error": None}]
    by = by_key({"results": [], "compile": {"models": models}})
    assert by[("compile_first", "a")]["met"] is True
    cached = by[("compile_cached", "a")]
    assert cached["met"] is False and cached["missed_by_factor"] == pytest.approx(1.5)
    assert "error" not in cached["description"]
    bad = by_key({"results": [], "compile": {"models": [
        {"model": "b", "first_constructor_s": None, "error": "cc: not found"}]}})
    assert bad[("compile_first", "b")]["met"] is None
    assert "(an error: cc: not found)" in bad[("compile_first", "b")]["description"]


def native(scenario: str, p50: float, c_step: float | None) -> dict[str, Any]:
    r = rec(scenario, "pcbf_rt:native", p50, 3 * p50)
    if c_step is not None:
        r |= {"c_step_p50_us": c_step, "c_step_p99_us": 2 * c_step,
              "c_solve_p50_us": c_step / 2}
    return r


def test_gaps_split_the_native_call_into_python_side_c_step_and_daqp_alone() -> None:
    doc = {"results": [native("a", 4.0, 1.0), rec("a", "pcbf_rt:daqp", 16.0),
                       native("b", 5.0, 2.0), native("c", 3.0, None)],
           "daqp_alone": [{"scenario": "a", "p50_us": 0.75, "p99_us": 1.25,
                           "solves_per_step": 1.5}]}
    a, b = targets.gaps(doc)  # c: no C-timed step, no row
    assert a == {"scenario": "a", "call_p50": 4.0, "call_p99": 12.0, "c_step_p50": 1.0,
                 "c_step_p99": 2.0, "c_solve_p50": 0.5, "daqp_p50": 0.75, "daqp_p99": 1.25,
                 "solves_per_step": 1.5, "python_side_p50": 3.0, "beyond_daqp_p50": 0.25,
                 "python_engine_p50": 16.0, "python_over_native": 4.0}
    assert b["scenario"] == "b" and b["python_side_p50"] == 3.0
    assert (b["daqp_p50"], b["beyond_daqp_p50"], b["python_over_native"]) == (None,) * 3
