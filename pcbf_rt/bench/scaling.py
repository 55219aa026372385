"""Scaling benchmark: the filter call's p50/p99 as the QP grows, dense backends against OSQP.

For every axis of :mod:`pcbf_rt.bench.synthetic` and every size (by default those within
:data:`DEFAULT_MAX`; with ``extended`` every size of ``synthetic.SIZES``), each backend gets a
fresh
filter, ``warmup`` untimed steps, a reset, and one timed closed-loop replay of ``steps``
calls (the backends of one size run back to back in one process). Both the whole call and
the solver's share (``StepRecord.solve_time``: update, solve, refinement re-solves) are
recorded. The *crossover* of an axis is the smallest size from which OSQP's p50 is below
every dense backend's (DAQP, ProxSuite, PIQP) at that and every larger size measured.
"""

from __future__ import annotations

import gc
import os
import time
from typing import Any

import numpy as np

from pcbf_rt.bench.stats import summarize
from pcbf_rt.bench.synthetic import AXES, SIZES
from pcbf_rt.filter import SafetyFilter

BACKENDS = ("daqp", "proxsuite", "piqp", "osqp")
"""Dense backends first, then the sparse one."""
DENSE = ("daqp", "proxsuite", "piqp")
DEFAULT_MAX = {"pieces": 64, "params": 32, "lmi": 8}
"""The largest size per axis measured by default; the sizes past it are measured with
``extended`` (to look further for a crossover)."""


def sizes_of(axis: str, extended: bool) -> list[int]:
    """The sizes of ``axis`` a sweep measures (``synthetic.SIZES``, cut at the default max)."""
    return [s for s in SIZES[axis] if extended or s <= DEFAULT_MAX[axis]]


def _replay(flt: SafetyFilter, u_ref: Any, n_x: int, dt: float, steps: int,
            lat: np.ndarray, solve: np.ndarray) -> int:
    pc = time.perf_counter_ns
    x = np.zeros(n_x)
    bad = 0
    for i in range(steps):
        t = i * dt
        ur = u_ref(t)
        t0 = pc()
        u = flt(x, ur, t)
        lat[i] = pc() - t0
        rec = flt.last
        assert rec is not None
        solve[i] = rec.solve_time * 1e9
        bad += rec.status.value != "optimal"
        x = x + dt * u
    return bad


def run_scaling(plan: dict[str, Any]) -> dict[str, Any]:
    """Worker entry: every (axis, size, backend) of the plan, raw latencies in [ns]."""
    if plan.get("pin") is not None:
        os.sched_setaffinity(0, {int(plan["pin"])})
    steps, warmup = int(plan["steps"]), int(plan["warmup"])
    out = []
    for axis in plan.get("axes", list(AXES)):
        sizes = list(plan.get("sizes", {}).get(axis, sizes_of(axis, bool(plan.get("extended")))))
        for size in sizes:
            syn = AXES[axis](size)
            filters = {b: SafetyFilter(syn.problem, backend=b, dt=syn.dt)
                       for b in plan.get("backends", BACKENDS)}
            lat, solve = np.zeros(steps, dtype=np.int64), np.zeros(steps)
            for flt in filters.values():
                _replay(flt, syn.u_ref, syn.n_x, syn.dt, warmup, lat, solve)
                flt.reset()
            for backend, flt in filters.items():
                gc.collect()
                bad = _replay(flt, syn.u_ref, syn.n_x, syn.dt, steps, lat, solve)
                qp = flt.qp
                out.append({"axis": axis, "size": size, "backend": backend,
                            "extended": size > DEFAULT_MAX[axis], "rows": qp.n_rows,
                            "n_z": qp.n_z, "nnz": int(qp.pattern.sum()),
                            "non_optimal": bad, "latencies_ns": lat.tolist(),
                            "solve_ns": solve.astype(np.int64).tolist()})
    return {"scaling": out}


def pool(raw: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Pool the repeats' raw records into one summary per (axis, size, backend)."""
    merged: dict[tuple[str, int, str], dict[str, Any]] = {}
    for part in raw:
        for rec in part:
            key = (rec["axis"], rec["size"], rec["backend"])
            m = merged.setdefault(key, {**{k: v for k, v in rec.items()
                                           if k not in ("latencies_ns", "solve_ns",
                                                        "non_optimal")},
                                        "lat": [], "solve": [], "non_optimal": 0,
                                        "p50_us_per_repeat": []})
            m["lat"] += rec["latencies_ns"]
            m["solve"] += rec["solve_ns"]
            m["non_optimal"] += rec["non_optimal"]
            m["p50_us_per_repeat"].append(float(np.median(rec["latencies_ns"])) / 1e3)
    out = []
    for m in merged.values():
        call, solve = summarize(m.pop("lat")), summarize(m.pop("solve"))
        out.append({**m, "n": call["n"], "p50_us": call["p50_us"], "p99_us": call["p99_us"],
                    "mean_us": call["mean_us"], "solver_p50_us": solve["p50_us"],
                    "solver_p99_us": solve["p99_us"]})
    return out


def crossovers(records: list[dict[str, Any]], key: str = "p50_us") -> dict[str, Any]:
    """Per axis: the crossover size (or None) and OSQP / best-dense p50 ratio per size."""
    out: dict[str, Any] = {}
    for axis in dict.fromkeys(r["axis"] for r in records):
        sizes = sorted({r["size"] for r in records if r["axis"] == axis})
        ratios = []
        for size in sizes:
            at = {r["backend"]: r for r in records if r["axis"] == axis and r["size"] == size}
            dense = [at[b] for b in DENSE if b in at]
            if "osqp" not in at or not dense:
                continue
            best = min(dense, key=lambda r: r[key])
            ratios.append({"size": size, "osqp": at["osqp"][key], "best_dense": best["backend"],
                           "best_dense_value": best[key],
                           "osqp_over_best_dense": at["osqp"][key] / best[key]})
        cross = None
        for i, r in enumerate(ratios):
            if all(q["osqp_over_best_dense"] < 1.0 for q in ratios[i:]):
                cross = r["size"]
                break
        out[axis] = {"crossover_size": cross, "metric": key, "per_size": ratios}
    return out
