"""The measuring worker: one process times every call of whole closed-loop replays.

Run by the harness as ``python -m pcbf_rt.bench.measure PLAN.json OUT.json`` (one process per
repetition, so repeats do not share caches, allocator state or JIT-free warm-up luck). Per
scenario the worker

1. sets every method up (not timed) and replays ``warmup`` steps of the scenario with each
   (not timed), then resets it;
2. runs whole replays until each method has ``min_calls`` timed calls, starting no new
   replay of a method once it has used ``budget`` seconds (at least one replay each);
3. runs those replays round-robin over the methods (round r replays every method that still
   needs one), so slow drifts of a shared machine hit all methods alike; every filter call is
   timed with ``time.perf_counter_ns``; ``gc.collect()`` runs before each replay, and with
   ``gc: false`` the collector is off during the replays;
4. then, untimed, for the LMI scenario: max |u − u_SDP| on the same states (an exact
   Clarabel SDP solved on each step's own data after the call);
5. where ``pcbf_rt:native`` ran: DAQP alone on the replay's QPs
   (:mod:`pcbf_rt.bench.daqp_alone`).

A native call's step is also timed inside C (``OUT_STEP_NS``, and its solve loop
``OUT_SOLVE_TIME``), read after the timed call.

A feedback reference u_ref(t, x) and the plant step are computed between the timed calls.
"""

from __future__ import annotations

import gc
import json
import math
import os
import sys
import time
from typing import Any

import numpy as np

from pcbf_rt.bench.machine import load_average, source_digest
from pcbf_rt.bench.methods import NATIVE, Method, make, native_indices
from pcbf_rt.bench.scenarios import BenchScenario, all_scenarios
from pcbf_rt.constraints.base import FloatArray

ENV_KEYS = ("OSQP_ALGEBRA_BACKEND", "XLA_FLAGS", "OPENBLAS_NUM_THREADS", "JAX_ENABLE_X64",
            "JAX_PLATFORMS")
"""Environment variables a worker records (those a method's process may set)."""


def timer_overhead_ns(samples: int = 20_000) -> float:
    """Median cost of one ``perf_counter_ns`` stamp on this machine [ns]."""
    pc = time.perf_counter_ns
    diffs = np.empty(samples)
    for i in range(samples):
        a = pc()
        diffs[i] = pc() - a
    return float(np.median(diffs))


def replay(method: Method, sc: BenchScenario, refs: list[FloatArray] | None, steps: int,
           lat: np.ndarray, us: np.ndarray, ws: list[FloatArray] | None = None,
           inner: np.ndarray | None = None) -> tuple[int, int]:
    """One closed-loop replay from the scenario's x0, timing every ``method.step`` call.

    Args:
        method: The method (already reset).
        sc: The scenario.
        refs: u_ref per step (None: the scenario's feedback reference, computed untimed).
        steps: Calls to make (≤ len(refs)).
        lat: Output latencies [ns], shape (≥ steps,).
        us: Output inputs u, shape (≥ steps, m).
        ws: Measured inputs per step (None without measured inputs).
        inner: For a native method, output times measured inside C [ns], shape (≥ steps, 2):
            the whole step (``OUT_STEP_NS``) and its solve loop (``OUT_SOLVE_TIME``).

    Returns:
        (failures, non_optimal): calls that raised (u = 0 applied) and calls the method did
        not solve as intended (the library's relaxed, hold or unsafe steps).
    """
    step, ok, plant, dt = method.step, method.ok, sc.plant, sc.dt
    predicted = method.predicted if sc.predicted else None
    native = method.native_out if inner is not None else None
    step_ns, solve_s = native_indices()
    u_ref = sc.u_ref
    pc = time.perf_counter_ns
    x = np.array(sc.x0, dtype=np.float64)
    m = us.shape[1]
    failures = non_optimal = 0
    for i in range(steps):
        t = i * dt
        ur = refs[i] if refs is not None else np.asarray(u_ref(t, x), dtype=np.float64)
        t0 = pc()
        try:
            out = step(x, ur, t) if ws is None else step(x, ur, t, ws[i])
        except Exception:  # a baseline that fails a step is counted, the replay goes on
            out = None
        lat[i] = pc() - t0
        if native is not None:
            inner[i, 0] = native[step_ns]  # type: ignore[index]
            inner[i, 1] = native[solve_s] * 1e9  # type: ignore[index]
        if out is None:
            failures += 1
            us[i] = 0.0
        else:
            us[i] = out[:m]
            if not ok():
                non_optimal += 1
        x = predicted() if predicted is not None and out is not None else plant(x, us[i])
    return failures, non_optimal


def run_scenario(sc: BenchScenario, names: list[str], plan: dict[str, Any]) -> dict[str, Any]:
    """Measure every method of ``names`` on ``sc`` (steps 1–3 of the module doc)."""
    steps = sc.steps if plan.get("max_steps") is None else min(sc.steps, plan["max_steps"])
    refs, ws = sc.references(steps), sc.inputs(steps)
    methods = [make(n, sc) for n in names]
    lat_buf, u_buf = np.zeros(steps, dtype=np.int64), np.zeros((steps, sc.n_u))
    in_buf = np.zeros((steps, 2))
    warm = min(plan["warmup"], steps)
    est: dict[str, float] = {}
    for m in methods:
        t0 = time.perf_counter_ns()
        replay(m, sc, refs, max(warm, 1), lat_buf, u_buf, ws)
        est[m.name] = (time.perf_counter_ns() - t0) / max(warm, 1)
        m.reset()
    wanted = math.ceil(plan["min_calls"] / steps)
    budget_ns = plan["budget"] * 1e9
    spent = {m.name: 0 for m in methods}
    n_rep = {m.name: 0 for m in methods}
    lat: dict[str, list[np.ndarray]] = {m.name: [] for m in methods}
    inner: dict[str, list[np.ndarray]] = {m.name: [] for m in methods}
    first_u: dict[str, np.ndarray] = {}
    counts = {m.name: [0, 0] for m in methods}
    gc_enabled = plan["gc"]
    for r in range(max(wanted, 1)):
        for m in methods:
            if r > 0 and (r >= wanted or spent[m.name] >= budget_ns):
                continue
            m.reset()
            gc.collect()
            if not gc_enabled:
                gc.disable()
            t0 = time.perf_counter_ns()
            try:
                f, no = replay(m, sc, refs, steps, lat_buf, u_buf, ws,
                               in_buf if m.native_out is not None else None)
            finally:
                gc.enable()
            spent[m.name] += time.perf_counter_ns() - t0
            n_rep[m.name] += 1
            lat[m.name].append(lat_buf.copy())
            if m.native_out is not None:
                inner[m.name].append(in_buf.copy())
            counts[m.name][0] += f
            counts[m.name][1] += no
            if r == 0:
                first_u[m.name] = u_buf.copy()
    runs = [{"scenario": sc.name, "method": m.name, "steps": steps, "replays": n_rep[m.name],
             "warmup": warm, "est_us": est[m.name] / 1e3,
             "latencies_ns": np.concatenate(lat[m.name]).tolist(),
             "u": first_u[m.name].tolist(), "failures": counts[m.name][0],
             "non_optimal": counts[m.name][1], "info": m.info,
             **_inner_fields(inner[m.name])} for m in methods]
    out: dict[str, Any] = {"runs": runs, "accuracy": [], "daqp_alone": []}
    if plan.get("daqp_alone") and any(m.name == NATIVE for m in methods):
        from pcbf_rt.bench.daqp_alone import measure_scenario

        native_u = first_u[NATIVE]
        out["daqp_alone"].append(measure_scenario(sc, refs, ws, steps, native_u,
                                                  plan["min_calls"], plan["budget"]))
    if plan.get("accuracy") and sc.example == "lmi":
        for m in methods:
            if m.filter is not None:
                out["accuracy"].append(_accuracy(m, sc, refs, steps))
    return out


def _inner_fields(parts: list[np.ndarray]) -> dict[str, Any]:
    """The C-timed step and solve loop of a native method's replays [ns] (empty otherwise)."""
    if not parts:
        return {}
    both = np.concatenate(parts)
    return {"c_step_ns": both[:, 0].astype(np.int64).tolist(),
            "c_solve_ns": both[:, 1].astype(np.int64).tolist()}


def _accuracy(m: Method, sc: BenchScenario, refs: list[FloatArray] | None, steps: int
              ) -> dict[str, Any]:
    """Max |u − u_SDP| along the method's own replay, u_SDP solved on each step's data."""
    from pcbf_rt.backends.base import SolverOptions
    from pcbf_rt.sdp import SdpBackend

    flt = m.filter
    assert flt is not None
    shadow = SdpBackend("clarabel", SolverOptions(verify_tol=0.0))
    shadow.setup(flt.qp)
    m.reset()
    assert refs is not None
    diffs, misses = [], 0
    x = np.array(sc.x0, dtype=np.float64)
    for i in range(steps):
        u = flt(x, refs[i], i * sc.dt).copy()
        if shadow.solve().value == "solved":
            diffs.append(abs(float(u[0]) - float(shadow.z[0])))
        else:
            misses += 1
        x = sc.plant(x, u)
    arr = np.asarray(diffs)
    return {"scenario": sc.name, "method": m.name, "steps": steps, "sdp_failures": misses,
            "max_abs_du_sdp": float(arr.max()) if arr.size else None,
            "mean_abs_du_sdp": float(arr.mean()) if arr.size else None}


def run_plan(plan: dict[str, Any]) -> dict[str, Any]:
    """Execute a worker plan (scenario → method names) and return the raw measurements."""
    if plan.get("pin") is not None:
        os.sched_setaffinity(0, {int(plan["pin"])})
    scenarios = all_scenarios()
    out: dict[str, Any] = {"repeat": plan.get("repeat", 0), "pid": os.getpid(),
                           "process": plan.get("process", "main"),
                           "affinity": sorted(os.sched_getaffinity(0)), "gc": plan["gc"],
                           "env": {k: os.environ.get(k) for k in ENV_KEYS},
                           "load_before": load_average(),
                           "timer_overhead_ns": timer_overhead_ns(),
                           "runs": [], "accuracy": [], "daqp_alone": []}
    t0 = time.perf_counter()
    for name, methods in plan["methods"].items():
        part = run_scenario(scenarios[name], methods, plan)
        for key in ("runs", "accuracy", "daqp_alone"):
            out[key] += part[key]
    out["wall_s"] = time.perf_counter() - t0
    out["load_after"] = load_average()
    return out


def main(argv: list[str] | None = None) -> int:
    """Worker entry point: ``PLAN.json OUT.json``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m pcbf_rt.bench.measure PLAN.json OUT.json", file=sys.stderr)
        return 2
    digest = source_digest()  # first: the library code this process measures
    with open(args[0]) as fh:
        plan = json.load(fh)
    kind = plan.get("kind", "latency")
    if kind == "latency":
        result = run_plan(plan)
    elif kind == "alloc":
        from pcbf_rt.bench.alloc import run_alloc

        result = run_alloc(plan)
    elif kind == "compile":
        from pcbf_rt.bench.compile_time import run_compile

        result = run_compile(plan)
    else:
        from pcbf_rt.bench.scaling import run_scaling

        result = run_scaling(plan)
    result["source_digest"] = digest
    with open(args[1], "w") as fh:
        json.dump(result, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
