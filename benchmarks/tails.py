"""Worst solver call against the median, per shipped scenario and backend (deadlines).

"No single call on any shipped scenario may exceed 50× its p50 for solver reasons": this
replays every config in ``configs/`` with each backend (library defaults), GC off, and reports
per-step *solver* time (``StepRecord.solve_time``: the backend's solves including refinement
and any fallback) p50, max and max/p50, plus the worst step's iteration count and status.

    python benchmarks/tails.py [--repeat 3] [--pin CPU] [--markdown PATH] [--json PATH]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
from pathlib import Path

import numpy as np

from pcbf_rt import config
from pcbf_rt.bench.machine import describe, load_average
from pcbf_rt.bench.report import machine_lines

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ("daqp", "osqp", "proxsuite", "piqp")


def measure(path: Path, backend: str, repeat: int) -> dict:
    """Replay ``repeat`` times; keep each step's smallest solver time across repeats."""
    runs = []
    traj = None
    for _ in range(repeat):
        traj = config.load(path, backend=backend).run(backend=backend)
        runs.append(traj.solve_us[:-1])
    assert traj is not None
    us = np.min(np.vstack(runs), axis=0)  # per step: the least-disturbed measurement
    worst = int(np.argmax(us))
    return {"config": path.stem, "backend": backend, "steps": int(us.size),
            "p50_us": float(np.median(us)), "max_us": float(us.max()),
            "ratio": float(us.max() / np.median(us)),
            "worst_step_iterations": int(traj.iterations[worst]),
            "worst_step_status": traj.status[worst],
            "relaxed_steps": int(sum(s != "optimal" for s in traj.status[:-1]))}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pin", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--markdown", default=None)
    args = ap.parse_args(argv)
    if args.pin is not None:
        os.sched_setaffinity(0, {args.pin})
    gc.disable()
    machine = describe()  # CPU, cores, Python, NumPy/BLAS, solver versions, git, load
    rows = [measure(p, b, args.repeat) for p in sorted((ROOT / "configs").glob("*.toml"))
            for b in BACKENDS]
    machine["load_average_end"] = load_average()
    lines = ["| config | backend | p50 µs | max µs | max/p50 | worst step (iterations, status) "
             "| relaxed steps |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        flag = " **> 50×**" if r["ratio"] > 50 else ""
        lines.append(f"| {r['config']} | {r['backend']} | {r['p50_us']:.1f} | "
                     f"{r['max_us']:.0f} | {r['ratio']:.1f}{flag} | "
                     f"{r['worst_step_iterations']}, {r['worst_step_status']} | "
                     f"{r['relaxed_steps']} |")
    table = "\n".join(lines)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "results": rows}, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(
            "# Worst solver call vs median per shipped scenario\n\n"
            + "\n".join(machine_lines(machine)) + "\n\n"
            + f"Per step the smallest solver time over {args.repeat} replays (GC off).\n\n"
            + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
