"""Allocation check: ``tracemalloc`` over many consecutive filter calls (10^5 by default).

One filter per example runs an endless closed loop (the adaptive cruise behind the
sinusoid-on-ramp leader d = 2 + 2t + 0.5 sin t of ``benchmarks/long_run.py``, so it never
settles; the LMI example under its periodic u_ref past the paper's horizon). After
``warmup`` calls the traced size is taken as the baseline; it is sampled again at ten
checkpoints and at the end (each after ``gc.collect()``). Reported: growth end − baseline,
the part of it allocated outside this module (i.e. by the library and the solvers; the
harness's own few bytes — the result tuple of the last ``get_traced_memory`` — excluded),
the least-squares slope over the checkpoints [bytes per 10^4 calls], the peak, and the five
source lines whose traced size changed most between the baseline and the end snapshots.
"""

from __future__ import annotations

import gc
import math
import tracemalloc
from typing import Any

import numpy as np

from pcbf_rt.filter import SafetyFilter


def _filters(backend: str) -> dict[str, tuple[SafetyFilter, float, Any]]:
    from pcbf_rt.models import acc, lmi
    from pcbf_rt.signals import SinusoidRamp

    return {
        "acc_sinusoid_ramp_leader": (
            SafetyFilter(acc.make_model(SinusoidRamp(2.0, 2.0, 0.5, 1.0)), backend, 0.01),
            0.01, lambda t: 1.0),
        "lmi_double_integrator": (SafetyFilter(lmi.make_model(), backend, 0.005), 0.005,
                                  lambda t: 0.5 + math.cos(6.0 * t)),
    }


def check(flt: SafetyFilter, dt: float, u_ref: Any, calls: int, warmup: int = 1000
          ) -> dict[str, Any]:
    """Run ``calls`` consecutive closed-loop calls under tracemalloc and report growth.

    Args:
        flt: A fresh filter.
        dt: Its control period [s].
        u_ref: Reference input as a function of time.
        calls: Calls in total (≥ 10·warmup is sensible).
        warmup: Calls before the baseline is taken.

    Returns:
        The allocation record (sizes in bytes).
    """
    checkpoints = sorted({warmup + (calls - warmup) * j // 10 for j in range(1, 11)})
    marks = set(checkpoints)
    series = np.zeros((len(checkpoints), 2), dtype=np.int64)  # preallocated: no growth here
    x = np.zeros(2)
    bad = j = 0
    tracemalloc.start()
    base_snap = None
    base = 0
    for i in range(calls):
        if i == warmup:
            gc.collect()
            base = tracemalloc.get_traced_memory()[0]
            base_snap = tracemalloc.take_snapshot()
        u = float(flt(x, np.array([u_ref(i * dt)]), i * dt)[0])
        last = flt.last
        bad += last is None or last.status.value != "optimal"
        x = np.array([x[0] + x[1] * dt + 0.5 * u * dt * dt, x[1] + u * dt])
        if i + 1 in marks:
            gc.collect()
            series[j, 0], series[j, 1] = i + 1, tracemalloc.get_traced_memory()[0]
            j += 1
    gc.collect()
    end, peak = tracemalloc.get_traced_memory()
    end_snap = tracemalloc.take_snapshot()
    tracemalloc.stop()
    top = []
    outside = end - base
    if base_snap is not None:
        filt = [tracemalloc.Filter(False, tracemalloc.__file__)]
        diff = end_snap.filter_traces(filt).compare_to(base_snap.filter_traces(filt), "lineno")
        outside = sum(st.size_diff for st in diff if st.traceback[0].filename != __file__)
        for stat in diff[:5]:
            frame = stat.traceback[0]
            top.append({"where": f"{frame.filename.rsplit('/site-packages/', 1)[-1]}:"
                                 f"{frame.lineno}", "size_diff": stat.size_diff,
                        "count_diff": stat.count_diff, "size": stat.size})
    xs, ys = series[:, 0].astype(float), series[:, 1].astype(float)
    slope = float(np.polyfit(xs, ys, 1)[0] * 1e4) if xs.size >= 2 else math.nan
    return {"calls": calls, "warmup": warmup, "non_optimal_steps": int(bad),
            "traced_bytes_baseline": base, "traced_bytes_end": end, "traced_peak": peak,
            "growth_bytes": end - base, "growth_outside_harness_bytes": int(outside),
            "slope_bytes_per_1e4_calls": slope, "series": series.tolist(), "top_growth": top}


def run_alloc(plan: dict[str, Any]) -> dict[str, Any]:
    """Worker entry: every (example, backend) of the plan."""
    import os

    if plan.get("pin") is not None:
        os.sched_setaffinity(0, {int(plan["pin"])})
    out = []
    for backend in plan.get("backends", ["daqp"]):
        for name, (flt, dt, u_ref) in _filters(backend).items():
            rec = check(flt, dt, u_ref, int(plan["calls"]), int(plan.get("warmup", 1000)))
            out.append({"scenario": name, "method": f"pcbf_rt:{backend}", **rec})
    return {"alloc": out}
