"""Latency of the rover-in-clutter QP on every backend, and its growth with the number of discs.

    python benchmarks/rover_latency.py [--steps 4000] [--curve-steps 1500]
                                       [--out benchmarks/results]

Methods: DAQP on the native engine, and DAQP, OSQP, ProxSuite and PIQP on the Python engine.
All five filters drive their own closed loop of ``configs/rover_clutter.toml`` (each its own
rover, RK4 plant), interleaved step by step in one process with the order rotated every step;
each call is timed around ``flt(x, u_ref, t)`` (``time.perf_counter_ns``). Reported per
method: p50 / p99 / max of the call, steps not ``optimal``, min clearance to the discs and the
final distance to the goal.

The curve: the same, for N = 1, 2, 4, 8, 15, 30 discs, over the first ``--curve-steps``
steps. Its fields come from one 30-disc field drawn from the config's seed in a box twice as
tall (the config's box holds no more than 15 discs at its spacing); a field of N discs keeps
the N discs nearest the start–goal segment, so every N sees the discs the rover meets.

Writes ``rover-latency.json`` (machine, versions, every number), ``rover-latency.md`` and
``rover-latency.png``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt import SafetyFilter
from pcbf_rt.backends.base import SolverOptions
from pcbf_rt.bench.machine import describe, load_average
from pcbf_rt.config import Scenario, load
from pcbf_rt.models import rover
from pcbf_rt.models.rover_reference import goal_reference
from pcbf_rt.models.rover_spec import CLEAR, field_of

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "rover_clutter.toml"
METHODS = (("daqp (native)", "daqp", "native"), ("daqp", "daqp", "python"),
           ("osqp", "osqp", "python"), ("proxsuite", "proxsuite", "python"),
           ("piqp", "piqp", "python"))
"""(name, backend, engine)."""
SIZES = (1, 2, 4, 8, 15, 30)


def _filters(sc: Scenario, field: rover.Field) -> list[SafetyFilter]:
    p = sc.params
    s = sc.data["filter"]["solver"]
    options = SolverOptions(eps=s["eps"], max_iter=s["max_iter"], time_limit=s["time_limit"])
    out = []
    for _name, backend, engine in METHODS:
        model = rover.make_model(field, start=p["start"], b0=p["b0"], b_min=p["b_min"],
                                 b_max=p["b_max"], mu=p["mu"], gamma=p["gamma"])
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a native engine that falls back is an error here
            out.append(SafetyFilter(model, backend, sc.dt, engine=engine,
                                    solver_options=options))
    return out


def _interleaved(sc: Scenario, field: rover.Field, steps: int) -> list[dict[str, Any]]:
    """Run every method's closed loop, step by step, rotating the order."""
    flts = _filters(sc, field)
    ref = goal_reference(sc.params["goal"], field, v_cruise=sc.params["v_cruise"])
    n = len(flts)
    xs = [np.array(sc.x0, dtype=float) for _ in flts]
    ns = np.empty((n, steps))
    statuses: list[dict[str, int]] = [{} for _ in flts]
    clearance = [np.inf] * n
    clock = time.perf_counter_ns
    for i in range(steps):
        t = i * sc.dt
        for r in range(n):
            j = (i + r) % n
            flt, x = flts[j], xs[j]
            u_ref = ref(t, x)
            t0 = clock()
            flt(x, u_ref, t)
            ns[j, i] = clock() - t0
            rec = flt.last
            assert rec is not None
            counts = statuses[j]
            counts[rec.status.value] = counts.get(rec.status.value, 0) + 1
            xs[j] = flt.predicted_state()
            clearance[j] = min(clearance[j], float(field.clearance(xs[j][:2])[0]))
    goal = np.array(sc.params["goal"])
    rows = []
    for j, (name, _b, _e) in enumerate(METHODS):
        us = ns[j] / 1e3
        rows.append({"method": name, "engine": flts[j].engine, "n_obstacles": field.n,
                     "steps": steps, "statuses": statuses[j],
                     "not_optimal": steps - statuses[j].get("optimal", 0),
                     "min_clearance_m": clearance[j],
                     "goal_error_m": float(np.linalg.norm(xs[j][:2] - goal)),
                     "p50_us": float(np.percentile(us, 50)),
                     "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max())})
    return rows


def _curve_fields(sc: Scenario) -> dict[int, rover.Field]:
    p = sc.params
    x_lo, x_hi, y_lo, y_hi = p["box"]
    big = rover.generate_field(p["seed"], max(SIZES), p["radius"],
                               (x_lo, x_hi, 2.0 * y_lo, 2.0 * y_hi), p["gap"],
                               [p["start"][:2], p["goal"]], CLEAR)
    a, g = np.array(p["start"][:2]), np.array(p["goal"])
    d = g - a
    s = np.clip((big.centres - a) @ d / (d @ d), 0.0, 1.0)
    dist = np.linalg.norm(big.centres - (a + s[:, None] * d), axis=1)
    order = np.argsort(dist, kind="stable")
    return {n: rover.Field(big.centres[np.sort(order[:n])], big.radius) for n in SIZES}


def _figure(curve: list[dict[str, Any]], path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.5), dpi=120, layout="constrained")
    ax = fig.subplots()
    for k, (name, _b, _e) in enumerate(METHODS):
        rows = [r for r in curve if r["method"] == name]
        n = [r["n_obstacles"] for r in rows]
        color = f"C{k}"
        ax.plot(n, [r["p50_us"] for r in rows], "o-", color=color, label=f"{name} p50")
        ax.plot(n, [r["p99_us"] for r in rows], "s--", color=color, alpha=0.6,
                label=f"{name} p99")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xticks(list(SIZES), [str(s) for s in SIZES])
    ax.set_xlabel("number of discs N (QP: 6 + 2N variables, 3 + 2N rows + input box)")
    ax.set_ylabel("filter call [µs]")
    ax.set_title("rover in clutter: latency per call vs N", fontsize=10)
    ax.legend(fontsize=7, ncols=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")


def _not_optimal(row: dict[str, Any]) -> str:
    """E.g. ``0`` or ``84 (relaxed 80, unsafe 4)``."""
    other = {k: v for k, v in row["statuses"].items() if k != "optimal"}
    if not other:
        return "0"
    return f"{row['not_optimal']} (" + ", ".join(f"{k} {v}" for k, v in sorted(other.items())) + ")"


def _table(rows: list[dict[str, Any]], with_n: bool) -> list[str]:
    head = "| N | method | p50 µs | p99 µs | max µs | not optimal | min clearance m | goal m |"
    lines = [head if with_n else head.replace("| N ", "", 1),
             "|" + "---|" * (2 if with_n else 1) + "--:|" * 6]
    for r in rows:
        cells = ([str(r["n_obstacles"])] if with_n else []) + [
            r["method"], f"{r['p50_us']:.1f}", f"{r['p99_us']:.1f}", f"{r['max_us']:.0f}",
            _not_optimal(r), f"{r['min_clearance_m']:.4f}", f"{r['goal_error_m']:.3f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    """Run both parts and write the results files."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--curve-steps", type=int, default=1500)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    machine = describe()
    sc = load(CONFIG)
    start = time.perf_counter()
    shipped = _interleaved(sc, field_of(sc.params), min(args.steps, sc.steps))
    curve = []
    for n, field in _curve_fields(sc).items():
        curve += _interleaved(sc, field, min(args.curve_steps, sc.steps))
        print(f"N = {n} done", flush=True)
    machine["load_average_end"] = load_average()
    wall = time.perf_counter() - start
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rover-latency.json").write_text(json.dumps(
        {"config": str(CONFIG.relative_to(ROOT)), "dt": sc.dt, "shipped": shipped,
         "curve": curve, "wall_s": wall, "machine": machine}, indent=1) + "\n")
    _figure(curve, args.out / "rover-latency.png")
    cpu = f"{machine['cpu_model']}, {machine['cores']} cores"
    lines = ["# Rover in clutter: latency per filter call on every backend", "",
             f"`{CONFIG.relative_to(ROOT)}` (15 discs; z = (u, k̇) has 36 coordinates, 33 model "
             f"rows + the input box), dt = {sc.dt:g} s. Five closed loops interleaved step by step "
             f"in one process (order rotated each step), each call timed around "
             f"`flt(x, u_ref, t)`. {cpu}; load average "
             f"{machine['load_average_start']} → {machine['load_average_end']}. Machine and "
             "versions in `rover-latency.json`.", "",
             f"## The shipped field, {shipped[0]['steps']} steps", "", *_table(shipped, False),
             "", f"## Latency vs number of discs, first {curve[0]['steps']} steps", "",
             "Discs: the N of a 30-disc field (config seed, box twice as tall) nearest the "
             "start–goal segment. ![latency vs N](rover-latency.png)", "",
             *_table(curve, True)]
    (args.out / "rover-latency.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
