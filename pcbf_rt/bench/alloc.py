"""Allocation check: ``tracemalloc`` over many consecutive filter calls (10^6 by default).

One filter per example and engine (:data:`METHODS`) runs an endless closed loop (the
adaptive cruise behind the sinusoid-on-ramp leader d = 2 + 2t + 0.5 sin t of
``benchmarks/long_run.py``, so it never settles; the LMI example under its periodic u_ref
past the paper's horizon). After ``warmup`` calls the traced size is taken as the baseline;
it is sampled again at ten checkpoints, the last at the end (each after ``gc.collect()``).
Reported: the growth end − baseline and the part of it allocated outside this module (by the
library and the solvers); the growth from the first checkpoint (a tenth of the way) to the
end, which is what must be zero — nothing may grow once the loop is warm, while the objects
replaced at every call (the last record) may differ by a few bytes from those alive at the
baseline; the least-squares slope over the checkpoints [bytes per 10^4 calls], the peak,
and the five source lines whose traced size changed most between the baseline and the end.

tracemalloc sees Python's allocations only. For the native engine a second pass of as many
calls, with tracemalloc off (its own tables live on the C heap), samples glibc's heap in use
(``mallinfo2``: ``uordblks + hblkhd``, which C allocations — the native step's, DAQP's —
would grow) after a baseline and at ten checkpoints (``c_heap_growth_bytes``; None where the
C library has no ``mallinfo2``).
"""

from __future__ import annotations

import ctypes
import gc
import math
import tracemalloc
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter import SafetyFilter

METHODS = ("pcbf_rt:native", "pcbf_rt:daqp")
"""The methods checked: DAQP on the native engine and on the Python engine."""


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _c_heap() -> Any:
    """A function returning glibc's heap bytes in use, or None without ``mallinfo2``."""
    try:
        fn = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):
        return None
    fn.restype = _Mallinfo2

    def in_use() -> int:
        info = fn()
        return int(info.uordblks + info.hblkhd)

    return in_use


def engine_filters(method: str) -> dict[str, tuple[SafetyFilter, float, Any]]:
    """The endless closed loops of the check (module doc) for ``method``'s engine.

    Args:
        method: ``pcbf_rt:native`` (DAQP, native engine) or ``pcbf_rt:<backend>`` (Python).
    """
    from pcbf_rt.models import acc, lmi
    from pcbf_rt.signals import SinusoidRamp

    backend = method.split(":")[1]
    kw: dict[str, Any] = ({"backend": "daqp", "engine": "native"} if backend == "native"
                          else {"backend": backend, "engine": "python"})
    return {
        "acc_sinusoid_ramp_leader": (
            SafetyFilter(acc.make_model(SinusoidRamp(2.0, 2.0, 0.5, 1.0)), dt=0.01, **kw),
            0.01, lambda t: 1.0),
        "lmi_double_integrator": (SafetyFilter(lmi.make_model(), dt=0.005, **kw), 0.005,
                                  lambda t: 0.5 + math.cos(6.0 * t)),
    }


def _calls(flt: SafetyFilter, dt: float, u_ref: Any, i0: int, i1: int, x: FloatArray
           ) -> tuple[FloatArray, int]:
    """Calls i0 … i1 − 1 of the closed loop from state x.

    Returns:
        The state after them and the number of non-optimal steps.
    """
    bad = 0
    for i in range(i0, i1):
        u = float(flt(x, np.array([u_ref(i * dt)]), i * dt)[0])
        last = flt.last
        bad += last is None or last.status.value != "optimal"
        x = np.array([x[0] + x[1] * dt + 0.5 * u * dt * dt, x[1] + u * dt])
    return x, bad


def check(flt: SafetyFilter, dt: float, u_ref: Any, calls: int, warmup: int = 1000,
          c_heap_calls: int = 0) -> dict[str, Any]:
    """Run ``calls`` consecutive closed-loop calls under tracemalloc and report growth.

    Args:
        flt: A fresh filter.
        dt: Its control period [s].
        u_ref: Reference input as a function of time.
        calls: Calls in total (≥ 10·warmup is sensible).
        warmup: Calls before the baseline is taken.
        c_heap_calls: Calls of a second pass, without tracemalloc (whose own tables live on
            the C heap), that samples glibc's heap in use at the same kind of checkpoints
            (0: none).

    Returns:
        The allocation record (sizes in bytes).
    """
    checkpoints = sorted({warmup + (calls - warmup) * j // 10 for j in range(1, 11)})
    series = np.zeros((len(checkpoints), 2), dtype=np.int64)  # preallocated: no growth here
    tracemalloc.start()
    x, bad = _calls(flt, dt, u_ref, 0, warmup, np.zeros(2))
    gc.collect()
    base = tracemalloc.get_traced_memory()[0]
    base_snap = tracemalloc.take_snapshot()
    done = warmup
    for j, mark in enumerate(checkpoints):
        x, b = _calls(flt, dt, u_ref, done, mark, x)
        bad, done = bad + b, mark
        gc.collect()
        series[j] = mark, tracemalloc.get_traced_memory()[0]
    gc.collect()
    end, peak = tracemalloc.get_traced_memory()
    end_snap = tracemalloc.take_snapshot()
    tracemalloc.stop()
    filt = [tracemalloc.Filter(False, tracemalloc.__file__)]
    diff = end_snap.filter_traces(filt).compare_to(base_snap.filter_traces(filt), "lineno")
    outside = sum(st.size_diff for st in diff if st.traceback[0].filename != __file__)
    top = [{"where": f"{st.traceback[0].filename.rsplit('/site-packages/', 1)[-1]}:"
                     f"{st.traceback[0].lineno}", "size_diff": st.size_diff,
            "count_diff": st.count_diff, "size": st.size} for st in diff[:5]]
    xs, ys = series[:, 0].astype(float), series[:, 1].astype(float)
    slope = float(np.polyfit(xs, ys, 1)[0] * 1e4) if xs.size >= 2 else math.nan
    half = series[len(series) // 2 - 1] if len(series) >= 2 else series[0]
    rec = {"calls": calls, "warmup": warmup, "non_optimal_steps": int(bad),
           "traced_bytes_baseline": base, "traced_bytes_end": end, "traced_peak": peak,
           "growth_bytes": end - base, "growth_outside_harness_bytes": int(outside),
           "growth_second_half_bytes": int(end - half[1]),
           "growth_after_first_checkpoint_bytes": int(series[-1, 1] - series[0, 1]),
           "slope_bytes_per_1e4_calls": slope, "series": series.tolist(), "top_growth": top,
           "c_heap_calls": 0, "c_heap_growth_bytes": None, "c_heap_series": []}
    heap = _c_heap()
    if c_heap_calls > 0 and heap is not None:
        c_series = np.zeros((10, 2), dtype=np.int64)
        gc.collect()
        c_base = heap()
        for j in range(10):
            stop = done + c_heap_calls * (j + 1) // 10
            x, b = _calls(flt, dt, u_ref, done + c_heap_calls * j // 10, stop, x)
            bad += b
            gc.collect()
            c_series[j] = stop, heap()
        rec.update(c_heap_calls=c_heap_calls, c_heap_growth_bytes=int(c_series[-1, 1] - c_base),
                   c_heap_series=c_series.tolist(), non_optimal_steps=int(bad))
    return rec


def run_alloc(plan: dict[str, Any]) -> dict[str, Any]:
    """Worker entry: every (example, backend) of the plan."""
    import os

    if plan.get("pin") is not None:
        os.sched_setaffinity(0, {int(plan["pin"])})
    out = []
    for method in plan.get("methods", list(METHODS)):
        for name, (flt, dt, u_ref) in engine_filters(method).items():
            calls = int(plan["calls"])
            rec = check(flt, dt, u_ref, calls, int(plan.get("warmup", 1000)),
                        calls if flt._native is not None else 0)
            out.append({"scenario": name, "method": method, "engine": flt.engine, **rec})
    return {"alloc": out}
