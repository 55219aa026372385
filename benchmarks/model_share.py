"""How much of the LMI example's filter call is the model's own code (issue: the breakdown).

The filter's phase stamps (``pcbf_rt.bench.breakdown``) put the model's callables inside the
phases that call them: R(k) and ∂R/∂k (``evaluate2`` of the three LMIs) and the ellipse
piece's value and row (``fill_alone``) inside ``rows``, λ_min(R(k⁺)) (``value2``) inside
``guard``. This replays the §4.2 scenario with those callables wrapped by a timer and reports,
per call, the time spent in them (p50 and mean, µs, the wrapper's own cost subtracted) next to
the phases' p50. The adaptive cruise is not measured: its model fuses value, Jacobian and rows
into one kernel (``pcbf_rt.models.acc_kernel``), so there is no model/row split to time.

    python benchmarks/model_share.py [--repeat 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt.bench.breakdown import segment_samples
from pcbf_rt.bench.machine import describe
from pcbf_rt.bench.scenarios import all_scenarios
from pcbf_rt.filter import SafetyFilter

_clock = time.perf_counter_ns


def _timed(f: Callable[..., Any], box: list[int]) -> Callable[..., Any]:
    def w(*a: Any) -> Any:
        t0 = _clock()
        r = f(*a)
        box[0] += _clock() - t0
        return r
    return w


def _wrapper_cost_ns() -> float:
    """ns a wrapped call costs over the plain call (a trivial function, 10⁵ calls)."""
    box = [0]
    f = _timed(lambda a, b: a, box)
    g = lambda a, b: a  # noqa: E731
    n = 100_000
    t0 = _clock()
    for _ in range(n):
        g(1, 2)
    t1 = _clock()
    for _ in range(n):
        f(1, 2)
    return ((_clock() - t1) - (t1 - t0)) / n


def measure(repeat: int) -> dict[str, Any]:
    """Replay the §4.2 scenario ``repeat`` times with the model's callables timed."""
    sc = all_scenarios()["lmi_double_integrator"]
    problem = sc.problem()
    rows_ns, guard_ns = [0], [0]
    lmi_blocks = [b for b in problem.blocks if b.name == "lmi"]
    for c in lmi_blocks[0].constraints:  # bound into the block's float plan at compile time
        c.evaluate2 = _timed(c.evaluate2, rows_ns)  # type: ignore[method-assign]
    flt = SafetyFilter(problem, "daqp", dt=sc.dt)
    piece = flt.block("barrier").pieces[0]
    piece.fill_alone = _timed(piece.fill_alone, rows_ns)  # type: ignore[method-assign]
    for c in flt.block("lmi").constraints:
        c.value2 = _timed(c.value2, guard_ns)  # type: ignore[method-assign]
    cost = _wrapper_cost_ns()
    step, phases = segment_samples(flt)
    refs = sc.references()
    per_rows: list[int] = []
    per_guard: list[int] = []
    for _ in range(repeat):
        flt.reset()
        x = np.zeros(2)
        for i, u in enumerate(refs):
            rows_ns[0] = guard_ns[0] = 0
            uu = step(x, u, i * sc.dt)
            per_rows.append(rows_ns[0])
            per_guard.append(guard_ns[0])
            x = sc.plant(x, float(uu[0]))
    raw_rows, raw_guard = np.array(per_rows) / 1e3, np.array(per_guard) / 1e3
    # 4 wrapped calls in rows (3 evaluate2, fill_alone), 3 in the guard (value2)
    rows, guard = raw_rows - 4e-3 * cost, raw_guard - 3e-3 * cost
    return {
        "scenario": sc.name, "calls": len(per_rows), "wrapper_cost_ns": cost,
        "model_in_rows_us": {"p50": float(np.median(rows)), "mean": float(rows.mean()),
                             "p50_with_wrappers": float(np.median(raw_rows))},
        "model_in_guard_us": {"p50": float(np.median(guard)), "mean": float(guard.mean()),
                              "p50_with_wrappers": float(np.median(raw_guard))},
        "phase_p50_us": {p: float(np.median(v)) / 1e3 for p, v in phases.items()},
        "machine": describe(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    out = measure(args.repeat)
    print(f"{out['scenario']}: model in rows {out['model_in_rows_us']['p50']:.2f} µs p50 of the "
          f"rows phase's {out['phase_p50_us']['rows']:.2f}; model in guard "
          f"{out['model_in_guard_us']['p50']:.2f} of {out['phase_p50_us']['guard']:.2f}; "
          f"whole call {out['phase_p50_us']['total']:.2f} (wrapped; wrapper "
          f"{out['wrapper_cost_ns']:.0f} ns per call subtracted)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
