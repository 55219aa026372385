"""Latency statistics, the per-(scenario, method) result records and the latency targets."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

DEADLINES_US = {"miss_1khz": 1000.0, "miss_10khz": 100.0}
"""Deadline-miss rates reported: the fraction of calls longer than the control period."""
FIELDS = ("scenario", "method", "n", "p50_us", "p90_us", "p99_us", "p999_us", "max_us",
          "mean_us")
"""The stable fields of every result record (more fields may follow them)."""


def summarize(ns: Sequence[int] | np.ndarray) -> dict[str, float | int]:
    """Percentiles, max, mean and deadline-miss rates of call latencies given in [ns].

    Args:
        ns: Latencies of the timed calls [ns].

    Returns:
        ``n``, ``p50_us`` … ``mean_us`` and the miss rates (fractions in [0, 1]).
    """
    us = np.asarray(ns, dtype=np.float64) / 1e3
    if us.size == 0:
        nan = math.nan
        return {"n": 0, "p50_us": nan, "p90_us": nan, "p99_us": nan, "p999_us": nan,
                "max_us": nan, "mean_us": nan, "miss_1khz": nan, "miss_10khz": nan}
    p50, p90, p99, p999 = np.percentile(us, [50.0, 90.0, 99.0, 99.9])
    out: dict[str, float | int] = {
        "n": int(us.size), "p50_us": float(p50), "p90_us": float(p90), "p99_us": float(p99),
        "p999_us": float(p999), "max_us": float(us.max()), "mean_us": float(us.mean())}
    for key, limit in DEADLINES_US.items():
        out[key] = float(np.mean(us > limit))
    return out


def _p50(rec: dict[str, Any] | None) -> float:
    return math.nan if rec is None else float(rec["p50_us"])


def _ratio_runs(num: dict[str, Any] | None, den: dict[str, Any] | None) -> list[float]:
    """Per-repeat p50 ratios num/den (each repeat measured in one process, side by side)."""
    if num is None or den is None:
        return []
    a, b = num.get("p50_us_per_repeat", []), den.get("p50_us_per_repeat", [])
    return [x / y for x, y in zip(a, b, strict=False) if y > 0]


def _target(name: str, scenario: str, value: float, runs: list[float], limit: float,
            at_most: bool, text: str) -> dict[str, Any]:
    met = value <= limit if at_most else value >= limit
    if math.isnan(value):
        factor = math.nan
    else:
        factor = value / limit if at_most else limit / value
    return {"scenario": scenario, "target": name, "description": text, "value": value,
            "limit": limit, "kind": "at_most" if at_most else "at_least", "met": bool(met),
            "missed_by_factor": None if met or math.isnan(factor) else factor,
            "per_repeat": runs}


def targets(results: list[dict[str, Any]], library: str = "pcbf_rt:daqp"
            ) -> list[dict[str, Any]]:
    """Evaluate the p50 targets per scenario from records measured together.

    Targets: library/floor ≤ 1.5; cvxpy re-solve/library ≥ 100; Clarabel's own SDP
    API/library ≥ 10 (LMI); library p99/p50 ≤ 3. ``value`` is the ratio of the pooled p50s;
    ``per_repeat`` the same ratio within each repeat (one process each).
    """
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for rec in results:
        by.setdefault(rec["scenario"], {})[rec["method"]] = rec
    out = []
    for sc, recs in by.items():
        lib = recs.get(library)
        if lib is None:
            continue
        floor = recs.get("floor:daqp")
        if floor is not None:
            out.append(_target("library_vs_floor", sc, _p50(lib) / _p50(floor),
                               _ratio_runs(lib, floor), 1.5, True,
                               f"{library} p50 / floor:daqp p50 ≤ 1.5"))
        for cv in ("cvxpy:OSQP", "cvxpy:CLARABEL", "cvxpy:SCS"):
            if cv in recs:
                out.append(_target("cvxpy_vs_library", sc, _p50(recs[cv]) / _p50(lib),
                                   _ratio_runs(recs[cv], lib), 100.0, False,
                                   f"{cv} p50 / {library} p50 ≥ 100"))
        if "sdp:clarabel" in recs:
            out.append(_target("clarabel_sdp_vs_library", sc,
                               _p50(recs["sdp:clarabel"]) / _p50(lib),
                               _ratio_runs(recs["sdp:clarabel"], lib), 10.0, False,
                               f"sdp:clarabel p50 / {library} p50 ≥ 10"))
        tail = [p99 / p50 for p99, p50 in zip(lib.get("p99_us_per_repeat", []),
                                              lib.get("p50_us_per_repeat", []), strict=False)]
        out.append(_target("tail", sc, float(lib["p99_us"]) / _p50(lib), tail, 3.0, True,
                           f"{library} p99 / p50 ≤ 3"))
    return out
