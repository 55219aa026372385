"""What sample-exactness costs: the unicycle around an orbiting obstacle, four ways.

    python benchmarks/sample_exact_cost.py [--repeats 5] [--out benchmarks/results]

The unicycle of ``examples/unicycle.py`` (4,000 steps at dt = 0.01, DAQP) with and without the
hand-derived margins (4.2 on h, 2.0 on ρ) and with the one-step check on and off. The four
filters replay interleaved, ``--repeats`` times each; every filter call is timed around
``flt(x, u_ref, t)``. Reported per variant: min h, min ρ, samples outside the safe set, steps
with cut rounds, rounds, and p50 / p99 of the call. Writes ``sample-exact-cost.json`` and
``.md`` with the machine and versions.
"""

from __future__ import annotations

import argparse
import json
import runpy
import time
from pathlib import Path

import numpy as np

from pcbf_rt import SafetyFilter
from pcbf_rt.bench.machine import describe, load_average

ROOT = Path(__file__).resolve().parents[1]
UNICYCLE = runpy.run_path(str(ROOT / "examples" / "unicycle.py"))
VARIANTS = {"no margins, check on (default)": (False, True),
            "hand margins, check on": (True, True),
            "hand margins, check off": (True, False),
            "no margins, check off": (False, False)}
STEPS, DT = 4000, 0.01


def _filter(margins: bool, check: bool) -> SafetyFilter:
    m = UNICYCLE["model"]()
    if margins:
        m.pieces[0].sampled_margin, m.rhos[0].sampled_margin = 4.2, 2.0
        m.version += 1
    return SafetyFilter(m, dt=DT, sample_exact=check)


def _replay(flt: SafetyFilter) -> dict[str, object]:
    flt.reset()
    x = np.array([-3.0, 0.0, 0.0])
    ref = UNICYCLE["goal_reference"]
    ns = np.empty(STEPS)
    h, rho, unsafe, cut_steps, rounds = np.inf, np.inf, 0, 0, 0
    clock = time.perf_counter_ns
    for i in range(STEPS):
        t = i * DT
        u_ref = ref(t, x)
        t0 = clock()
        flt(x, u_ref, t)
        ns[i] = clock() - t0
        rec = flt.last
        h, rho = min(h, rec.h), min(rho, float(rec.rho.min()))
        unsafe += not rec.safe
        cut_steps += rec.rounds > 0
        rounds += rec.rounds
        x = flt.predicted_state()
    return {"ns": ns, "min_h": h, "min_rho": rho, "unsafe_samples": unsafe,
            "cut_steps": cut_steps, "rounds": rounds}


def main() -> None:
    """Run the comparison and write the results files."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    machine = describe()
    filters = {name: _filter(*v) for name, v in VARIANTS.items()}
    runs: dict[str, list[dict[str, object]]] = {name: [] for name in VARIANTS}
    for _ in range(args.repeats):
        for name, flt in filters.items():
            runs[name].append(_replay(flt))
    rows = []
    for name, reps in runs.items():
        ns = np.concatenate([r["ns"] for r in reps]) / 1e3  # type: ignore[misc]
        last = reps[-1]
        rows.append({"variant": name, **{k: last[k] for k in last if k != "ns"},
                     "p50_us": float(np.percentile(ns, 50)),
                     "p99_us": float(np.percentile(ns, 99))})
    machine["load_average_end"] = load_average()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sample-exact-cost.json").write_text(
        json.dumps({"steps": STEPS, "dt": DT, "repeats": args.repeats, "rows": rows,
                    "machine": machine}, indent=1) + "\n")
    lines = ["# Sample-exactness on the unicycle around an orbiting obstacle", "",
             f"{STEPS} steps at dt = {DT}, DAQP, {args.repeats} interleaved replays per "
             "variant; the call timed around `flt(x, u_ref, t)`. Machine and versions in "
             "`sample-exact-cost.json`.", "",
             "| variant | min h | min ρ | unsafe samples | cut steps | rounds | p50 µs | p99 µs |",
             "|---|--:|--:|--:|--:|--:|--:|--:|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['min_h']:.2g} | {r['min_rho']:.2g} | "
                     f"{r['unsafe_samples']} | {r['cut_steps']} | {r['rounds']} | "
                     f"{r['p50_us']:.1f} | {r['p99_us']:.1f} |")
    (args.out / "sample-exact-cost.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
