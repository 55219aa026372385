"""The performance targets, evaluated from one results document, and the engine's gap.

Every speed target is a ratio of p50s measured side by side in the same worker processes
(interleaved replays; ``per_repeat`` gives the ratio within each repetition):

* ``native_vs_floor``: ``pcbf_rt:native`` / the hand-written Python + ``daqp.Model`` floor
  ≤ 0.4, on every scenario with a floor (and the LMI variants against their floors);
* ``cbfpy_vs_native``: cbfpy's own filter call / native ≥ 20 (point robot);
* ``clarabel_sdp_vs_native``: Clarabel's own SDP API / native ≥ 40 (LMI);
* ``cvxpy_vs_native``: a cvxpy re-solve / native ≥ 400 (adaptive cruise, LMI);
* ``tail``: native p99 / p50 ≤ 3;

and, where those parts ran: ``marginal_per_piece`` (native p50 growth per barrier piece up to
the largest size measured ≤ 0.2 µs), ``compile_first`` (the whole constructor of the first
native filter of a new model ≤ 3 s), ``compile_cached`` (of a cached model ≤ 50 ms; a failed
build has no time and the target no verdict),
``alloc_growth`` (traced bytes grown from the allocation check's first checkpoint to its end
≤ 0) and ``alloc_c_heap`` (the C heap in use grown over the native engine's pass without
tracemalloc ≤ 0).
"""

from __future__ import annotations

import math
from typing import Any

NATIVE = "pcbf_rt:native"
VARIANTS = ("", ":norefine", ":nopredict")
FLOOR_LIMIT, CBFPY_LIMIT, SDP_LIMIT, CVXPY_LIMIT, TAIL_LIMIT = 0.4, 20.0, 40.0, 400.0, 3.0
PIECE_LIMIT_US, FIRST_LIMIT_S, CACHED_LIMIT_S = 0.2, 3.0, 0.05


def _p50(rec: dict[str, Any] | None) -> float:
    return math.nan if rec is None else float(rec["p50_us"])


def _ratio_runs(num: dict[str, Any] | None, den: dict[str, Any] | None) -> list[float]:
    """Per-repeat p50 ratios num/den (each repeat measured in one process, side by side)."""
    if num is None or den is None:
        return []
    a, b = num.get("p50_us_per_repeat", []), den.get("p50_us_per_repeat", [])
    return [x / y for x, y in zip(a, b, strict=False) if y > 0]


def target(name: str, scenario: str, value: float | None, runs: list[float], limit: float,
           at_most: bool, text: str) -> dict[str, Any]:
    """One target record: met, and by which factor it is missed or met.

    ``missed_by_factor`` (missed) and ``margin_factor`` (met) are value/limit for an upper
    limit and limit/value for a lower one (for a zero limit: the value itself).
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return {"scenario": scenario, "target": name, "description": text, "value": None,
                "limit": limit, "kind": "at_most" if at_most else "at_least", "met": None,
                "missed_by_factor": None, "margin_factor": None, "per_repeat": runs}
    met = value <= limit if at_most else value >= limit
    if limit == 0:
        factor = float(value)
    elif at_most:
        factor = value / limit
    else:
        factor = limit / value if value else math.inf
    return {"scenario": scenario, "target": name, "description": text, "value": value,
            "limit": limit, "kind": "at_most" if at_most else "at_least", "met": bool(met),
            "missed_by_factor": None if met else factor,
            "margin_factor": 1.0 / factor if met and limit and factor > 0 else None,
            "per_repeat": runs}


def _latency(recs: dict[str, dict[str, Any]], sc: str) -> list[dict[str, Any]]:
    out = []
    for v in VARIANTS:
        lib, floor = recs.get(NATIVE + v), recs.get(f"floor:daqp{v}")
        if lib is not None and floor is not None:
            out.append(target("native_vs_floor", sc + v, _p50(lib) / _p50(floor),
                              _ratio_runs(lib, floor), FLOOR_LIMIT, True,
                              f"{NATIVE}{v} p50 / floor:daqp{v} p50 ≤ {FLOOR_LIMIT}"))
    lib = recs.get(NATIVE)
    assert lib is not None
    peers = [("cbfpy", "cbfpy_vs_native", CBFPY_LIMIT),
             ("sdp:clarabel", "clarabel_sdp_vs_native", SDP_LIMIT),
             *((cv, "cvxpy_vs_native", CVXPY_LIMIT)
               for cv in ("cvxpy:OSQP", "cvxpy:CLARABEL", "cvxpy:SCS"))]
    for method, name, limit in peers:
        if method in recs:
            out.append(target(name, sc, _p50(recs[method]) / _p50(lib),
                              _ratio_runs(recs[method], lib), limit, False,
                              f"{method} p50 / {NATIVE} p50 ≥ {limit:g}"))
    for v in VARIANTS:
        rec = recs.get(NATIVE + v)
        if rec is None:
            continue
        tail = [p99 / p50 for p99, p50 in zip(rec.get("p99_us_per_repeat", []),
                                              rec.get("p50_us_per_repeat", []), strict=False)]
        out.append(target("tail", sc + v, float(rec["p99_us"]) / _p50(rec), tail, TAIL_LIMIT,
                          True, f"{NATIVE}{v} p99 / p50 ≤ {TAIL_LIMIT:g}"))
    return out


def _parts(doc: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    marg = (doc.get("marginal") or {}).get("per_backend", {}).get("native")
    if marg is not None:
        out.append(target("marginal_per_piece", "synthetic pieces", marg["average"], [],
                          PIECE_LIMIT_US, True,
                          f"native p50 growth per barrier piece, pieces {marg['sizes'][0]} → "
                          f"{marg['largest']} [µs] ≤ {PIECE_LIMIT_US}"))
    elif doc.get("scaling"):
        out.append(target("marginal_per_piece", "synthetic pieces", None, [], PIECE_LIMIT_US,
                          True, "native p50 growth per barrier piece [µs]: not measured "
                                "(fewer than two native sizes built)"))
    for m in (doc.get("compile") or {}).get("models", []):
        why = f" (an error: {m['error']})" if m.get("error") else ""
        out.append(target("compile_first", m["model"], m.get("first_constructor_s"), [],
                          FIRST_LIMIT_S, True,
                          f"the first SafetyFilter(..., engine=\"native\") of a new model "
                          f"(the whole constructor) [s] ≤ {FIRST_LIMIT_S:g}{why}"))
        out.append(target("compile_cached", m["model"], m.get("cached_constructor_s"), [],
                          CACHED_LIMIT_S, True,
                          f"the same constructor with the model cached [s] ≤ "
                          f"{CACHED_LIMIT_S:g}{why}"))
    for a in doc.get("alloc") or []:
        where = f"{a['scenario']} {a['method']}"
        first = a["series"][0][0] if a.get("series") else a["warmup"]
        out.append(target("alloc_growth", where,
                          float(a.get("growth_after_first_checkpoint_bytes", math.nan)), [],
                          0.0, True, f"traced bytes grown from call {first:,} to "
                                     f"{a['calls']:,} ≤ 0"))
        if a.get("c_heap_growth_bytes") is not None:
            out.append(target("alloc_c_heap", where, float(a["c_heap_growth_bytes"]), [], 0.0,
                              True, f"C heap bytes in use grown over {a['c_heap_calls']:,} calls "
                                    f"(tracemalloc off) ≤ 0"))
    return out


def evaluate(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """Every target the document has the measurements for (module doc)."""
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for rec in doc["results"]:
        by.setdefault(rec["scenario"], {})[rec["method"]] = rec
    out = []
    for sc, recs in by.items():
        if NATIVE in recs:
            out += _latency(recs, sc)
    return out + _parts(doc)


def gaps(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """Per scenario: the native call, its step timed inside C, DAQP alone, the engines.

    Fields [µs]: ``call`` (p50/p99 from Python), ``c_step`` (p50/p99 inside C),
    ``c_solve_p50`` (the step's solve loop inside C), ``daqp`` (p50/p99 of DAQP alone per
    step), ``python_side_p50`` (call − C step), ``beyond_daqp_p50`` (C step − DAQP alone);
    ``solves_per_step``; ``python_engine_p50`` and ``python_over_native``.
    """
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for rec in doc["results"]:
        by.setdefault(rec["scenario"], {})[rec["method"]] = rec
    daqp = {d["scenario"]: d for d in doc.get("daqp_alone", [])}
    out = []
    for sc, recs in by.items():
        nat = recs.get(NATIVE)
        if nat is None or "c_step_p50_us" not in nat:
            continue
        d, py = daqp.get(sc), recs.get("pcbf_rt:daqp")
        out.append({
            "scenario": sc, "call_p50": nat["p50_us"], "call_p99": nat["p99_us"],
            "c_step_p50": nat["c_step_p50_us"], "c_step_p99": nat["c_step_p99_us"],
            "c_solve_p50": nat["c_solve_p50_us"],
            "daqp_p50": None if d is None else d["p50_us"],
            "daqp_p99": None if d is None else d["p99_us"],
            "solves_per_step": None if d is None else d["solves_per_step"],
            "python_side_p50": nat["p50_us"] - nat["c_step_p50_us"],
            "beyond_daqp_p50": None if d is None else nat["c_step_p50_us"] - d["p50_us"],
            "python_engine_p50": None if py is None else py["p50_us"],
            "python_over_native": None if py is None else py["p50_us"] / nat["p50_us"]})
    return out
