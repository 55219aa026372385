"""Long-run stability of one filter in one process (10^6 consecutive calls by default).

Closed loop: the adaptive-cruise model following a leader on a sinusoid-on-ramp profile
(d = 2 + 2t + 0.5 sin t), so the scenario never ends. Reports:
- memory: tracemalloc's traced size after a warm-up and at the end, and its peak;
- latency drift: p50 of the first and of the last 10^4 filter calls;
- parameter accuracy: the filter's k against k recomputed from the recorded k̇ with the same
  retraction in extended precision (accumulated rounding), and min ρ over the run.

    python benchmarks/long_run.py [--calls 1000000] [--backend daqp] [--json PATH]
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
import tracemalloc

import numpy as np

from pcbf_rt import SafetyFilter
from pcbf_rt.bench.machine import describe
from pcbf_rt.models import acc
from pcbf_rt.signals import SinusoidRamp


def _loop(flt: SafetyFilter, calls: int, dt: float, on_step) -> None:
    x = np.array([0.0, 0.0])
    u_ref = np.array([1.0])
    for i in range(calls):
        t = i * dt
        t0 = time.perf_counter_ns()
        u = flt(x, u_ref, t)
        on_step(i, time.perf_counter_ns() - t0, flt.last)
        # exact plant step for the double integrator under held u
        x = np.array([x[0] + x[1] * dt + 0.5 * u[0] * dt * dt, x[1] + u[0] * dt])


def run(calls: int, backend: str = "daqp", window: int = 10_000) -> dict:
    """Run ``calls`` filter calls twice (timing pass, then memory pass) and report."""
    dt = 0.01
    problem = acc.make_model(SinusoidRamp(2.0, 2.0, 0.5, 1.0))
    window = min(window, calls // 4)
    first, last = np.empty(window), np.empty(window)
    state = {"k": None, "min_rho": np.inf, "bad": 0}

    # pass 1: latency (no tracemalloc, which slows every allocation) and parameter accuracy
    flt = SafetyFilter(problem, backend=backend, dt=dt)
    k_ext = np.array(flt.k, dtype=np.longdouble)

    def timing(i: int, ns: int, rec) -> None:
        nonlocal k_ext
        if i < window:
            first[i] = ns
        elif i >= calls - window:
            last[i - (calls - window)] = ns
        state["bad"] += rec.status.value != "optimal"
        state["min_rho"] = min(state["min_rho"], float(rec.rho.min()))
        # extended-precision replay of the model's retraction (p0 + ξa − ½ξb², v0 + ξb)
        da, db = np.longdouble(dt) * rec.kdot[0], np.longdouble(dt) * rec.kdot[1]
        k_ext = np.array([k_ext[0] + da - 0.5 * db * db, k_ext[1] + db])

    _loop(flt, calls, dt, timing)
    k_err = float(np.max(np.abs(np.asarray(flt.k, dtype=np.longdouble) - k_ext)))
    k_final = flt.k.tolist()

    # pass 2: memory, on a fresh filter
    flt = SafetyFilter(problem, backend=backend, dt=dt)
    warm = min(1000, calls // 10)
    marks = {}

    def memory(i: int, ns: int, rec) -> None:
        if i == warm:
            gc.collect()
            marks["base"] = tracemalloc.get_traced_memory()[0]

    tracemalloc.start()
    _loop(flt, calls, dt, memory)
    gc.collect()
    end, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "calls": calls, "backend": backend, "non_optimal_steps": state["bad"],
        "traced_bytes_after_warmup": marks["base"], "traced_bytes_end": end,
        "traced_peak": peak, "growth_bytes": end - marks["base"],
        "p50_first_us": float(np.median(first) / 1e3), "p50_last_us": float(np.median(last) / 1e3),
        "k_abs_error_vs_extended": k_err, "k_final": k_final, "min_rho": state["min_rho"],
        "t_final": calls * dt, "machine": describe(),
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--backend", default="daqp")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    out = run(args.calls, args.backend)
    text = json.dumps(out, indent=1)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
