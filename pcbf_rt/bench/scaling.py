"""Scaling benchmark: the filter call's p50/p99 as the QP grows, engines and backends.

For every axis of :mod:`pcbf_rt.bench.synthetic` and every size (by default those within
:data:`DEFAULT_MAX`; with ``extended`` every size of ``synthetic.SIZES``), each backend gets a
fresh filter, ``warmup`` untimed steps, a reset, and one timed closed-loop replay of ``steps``
calls (the backends of one size run back to back in one process). ``native`` is DAQP on the
native engine, the others run on the Python engine. Both the whole call and the solver's share
(``StepRecord.solve_time``: update, solve, refinement re-solves; for ``native`` the solve loop
timed inside C) are recorded, and for ``native`` the whole step timed inside C. A model whose
native build fails is recorded with the error. The *crossover* of an axis is the smallest
size from which OSQP's p50 is below every dense backend's (DAQP on either engine, ProxSuite,
PIQP) at that and every larger size measured. The *marginal cost* of a barrier piece
(:func:`marginal`) is the growth of the p50 per added piece.
"""

from __future__ import annotations

import gc
import os
import time
from typing import Any

import numpy as np

from pcbf_rt.bench.methods import native_indices
from pcbf_rt.bench.stats import summarize
from pcbf_rt.bench.synthetic import AXES, SIZES
from pcbf_rt.filter import SafetyFilter

BACKENDS = ("native", "daqp", "proxsuite", "piqp", "osqp")
"""Dense backends first (``native``: DAQP on the native engine), then the sparse one."""
DENSE = ("native", "daqp", "proxsuite", "piqp")
DEFAULT_MAX = {"pieces": 256, "params": 32, "lmi": 8}
"""The largest size per axis measured by default; the sizes past it are measured with
``extended`` (to look further for a crossover)."""


def sizes_of(axis: str, extended: bool) -> list[int]:
    """The sizes of ``axis`` a sweep measures (``synthetic.SIZES``, cut at the default max)."""
    return [s for s in SIZES[axis] if extended or s <= DEFAULT_MAX[axis]]


def _replay(flt: SafetyFilter, u_ref: Any, n_x: int, dt: float, steps: int,
            lat: np.ndarray, solve: np.ndarray, c_step: np.ndarray) -> int:
    pc = time.perf_counter_ns
    nat = flt._native
    out = None if nat is None else nat.out
    step_ns, solve_s = native_indices()
    x = np.zeros(n_x)
    bad = 0
    for i in range(steps):
        t = i * dt
        ur = u_ref(t)
        t0 = pc()
        u = flt(x, ur, t)
        lat[i] = pc() - t0
        if out is not None:
            c_step[i], solve[i] = out[step_ns], out[solve_s] * 1e9
        rec = flt.last
        assert rec is not None
        if out is None:
            solve[i] = rec.solve_time * 1e9
        bad += rec.status.value != "optimal"
        x = x + dt * u
    return bad


def _filter(problem: Any, backend: str, dt: float) -> SafetyFilter:
    if backend == "native":
        return SafetyFilter(problem, backend="daqp", dt=dt, engine="native")
    return SafetyFilter(problem, backend=backend, dt=dt, engine="python")


def run_scaling(plan: dict[str, Any]) -> dict[str, Any]:
    """Worker entry: every (axis, size, backend) of the plan, raw latencies in [ns]."""
    if plan.get("pin") is not None:
        os.sched_setaffinity(0, {int(plan["pin"])})
    steps, warmup = int(plan["steps"]), int(plan["warmup"])
    out: list[dict[str, Any]] = []
    for axis in plan.get("axes", list(AXES)):
        sizes = list(plan.get("sizes", {}).get(axis, sizes_of(axis, bool(plan.get("extended")))))
        for size in sizes:
            syn = AXES[axis](size)
            filters = {}
            for b in plan.get("backends", BACKENDS):
                try:
                    filters[b] = _filter(syn.problem, b, syn.dt)
                except Exception as exc:  # a native build that fails is a result
                    out.append({"axis": axis, "size": size, "backend": b,
                                "extended": size > DEFAULT_MAX[axis],
                                "error": f"{type(exc).__name__}: {exc}"})
            lat, solve = np.zeros(steps, dtype=np.int64), np.zeros(steps)
            c_step = np.zeros(steps)
            for flt in filters.values():
                _replay(flt, syn.u_ref, syn.n_x, syn.dt, warmup, lat, solve, c_step)
                flt.reset()
            for backend, flt in filters.items():
                gc.collect()
                bad = _replay(flt, syn.u_ref, syn.n_x, syn.dt, steps, lat, solve, c_step)
                qp = flt.qp
                rec = {"axis": axis, "size": size, "backend": backend,
                       "extended": size > DEFAULT_MAX[axis], "rows": qp.n_rows,
                       "n_z": qp.n_z, "nnz": int(qp.pattern.sum()),
                       "non_optimal": bad, "latencies_ns": lat.tolist(),
                       "solve_ns": solve.astype(np.int64).tolist()}
                if flt._native is not None:
                    rec["c_step_ns"] = c_step.astype(np.int64).tolist()
                out.append(rec)
    return {"scaling": out}


def pool(raw: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Pool the repeats' raw records into one summary per (axis, size, backend)."""
    merged: dict[tuple[str, int, str], dict[str, Any]] = {}
    raw_keys = ("latencies_ns", "solve_ns", "c_step_ns", "non_optimal")
    for part in raw:
        for rec in part:
            key = (rec["axis"], rec["size"], rec["backend"])
            m = merged.setdefault(key, {**{k: v for k, v in rec.items() if k not in raw_keys},
                                        "lat": [], "solve": [], "c_step": [], "non_optimal": 0,
                                        "p50_us_per_repeat": []})
            if "error" in rec:
                continue
            m["lat"] += rec["latencies_ns"]
            m["solve"] += rec["solve_ns"]
            m["c_step"] += rec.get("c_step_ns", [])
            m["non_optimal"] += rec["non_optimal"]
            m["p50_us_per_repeat"].append(float(np.median(rec["latencies_ns"])) / 1e3)
    out = []
    for m in merged.values():
        lat, solve, c_step = m.pop("lat"), m.pop("solve"), m.pop("c_step")
        if not lat:  # every repeat failed to build it
            out.append(m)
            continue
        call, sol = summarize(lat), summarize(solve)
        rec = {**m, "n": call["n"], "p50_us": call["p50_us"], "p99_us": call["p99_us"],
               "mean_us": call["mean_us"], "solver_p50_us": sol["p50_us"],
               "solver_p99_us": sol["p99_us"]}
        if c_step:
            cs = summarize(c_step)
            rec.update(c_step_p50_us=cs["p50_us"], c_step_p99_us=cs["p99_us"])
        rec.pop("error", None)
        out.append(rec)
    return out


def marginal(records: list[dict[str, Any]], axis: str = "pieces") -> dict[str, Any]:
    """The p50's growth per added unit of ``axis`` for every backend [µs].

    ``average``: (p50 at the largest size − p50 at the smallest) / (largest − smallest);
    ``fit``: the least-squares slope over every size; ``last``: the slope between the two
    largest sizes; ``c_step_average``: the average from the C-timed step (native).
    """
    out: dict[str, Any] = {}
    for b in dict.fromkeys(r["backend"] for r in records if r["axis"] == axis):
        pts = sorted((r["size"], r["p50_us"], r.get("c_step_p50_us")) for r in records
                     if r["axis"] == axis and r["backend"] == b and "p50_us" in r)
        if len(pts) < 2:
            continue
        n, p = np.array([q[0] for q in pts], float), np.array([q[1] for q in pts])
        rec = {"sizes": [int(v) for v in n], "largest": int(n[-1]),
               "average": float((p[-1] - p[0]) / (n[-1] - n[0])),
               "fit": float(np.polyfit(n, p, 1)[0]),
               "last": float((p[-1] - p[-2]) / (n[-1] - n[-2]))}
        c_first, c_last = pts[0][2], pts[-1][2]
        if c_first is not None and c_last is not None:
            rec["c_step_average"] = float((c_last - c_first) / (n[-1] - n[0]))
        out[b] = rec
    return {"axis": axis, "per_backend": out}


def crossovers(records: list[dict[str, Any]], key: str = "p50_us") -> dict[str, Any]:
    """Per axis: the crossover size (or None) and OSQP / best-dense p50 ratio per size."""
    out: dict[str, Any] = {}
    for axis in dict.fromkeys(r["axis"] for r in records):
        sizes = sorted({r["size"] for r in records if r["axis"] == axis})
        ratios = []
        for size in sizes:
            at = {r["backend"]: r for r in records
                  if r["axis"] == axis and r["size"] == size and key in r}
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
