"""The adaptive cruise causal (measured range and range rate) against look-ahead (paper).

    python benchmarks/acc_causal.py [--out benchmarks/results]

The three paper scenarios (stopped leader, constant-speed leader, sudden stop) at dt = 0.01 and
0.001 with u_ref = 1: final gap d − p, final speed, min ρ, min h and the safety-limit
violations of both forms. Writes ``acc-causal-vs-lookahead.json`` and ``.md`` (with the
machine and versions).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pcbf_rt import SafetyFilter, simulate
from pcbf_rt.bench.machine import describe
from pcbf_rt.models import acc

ROOT = Path(__file__).resolve().parents[1]


def _run(name: str, causal: bool, dt: float) -> dict[str, object]:
    sc = acc.SCENARIOS[name]
    flt = SafetyFilter(acc.make_model(None if causal else sc.leader), dt=dt)
    measured = (lambda t: acc.measured(sc.leader, t)) if causal else None
    traj = simulate(flt, sc.x0, sc.horizon, lambda t: 1.0, measured=measured)
    viol = acc.violations(traj.t, traj.x, traj.u, sc.leader)
    return {"scenario": name, "form": "causal" if causal else "look-ahead", "dt": dt,
            "final_gap_m": float(sc.leader.value(sc.horizon) - traj.x[-1, 0]),
            "final_speed": float(traj.x[-1, 1]), "min_rho": float(traj.rho.min()),
            "min_h": float(traj.h.min()), "violations": sum(viol.values()),
            "unsafe_samples": int((~traj.safe).sum()),
            "non_optimal_steps": sum(s != "optimal" for s in traj.status[:-1])}


def main() -> None:
    """Run both forms on the three scenarios and write the results files."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    machine = describe()
    rows = [_run(name, causal, dt) for dt in (0.01, 0.001)
            for name in ("stopped_leader", "constant_speed_leader", "sudden_stop")
            for causal in (False, True)]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "acc-causal-vs-lookahead.json").write_text(
        json.dumps({"rows": rows, "machine": machine}, indent=1) + "\n")
    lines = ["# Adaptive cruise: causal (measured d, ḋ) against look-ahead (d(t + dt) known)",
             "", "u_ref = 1; gap and speed at the end of the horizon. Machine and versions in "
             "`acc-causal-vs-lookahead.json`.", "",
             "| scenario | dt | form | final gap m | final speed | min ρ | min h | violations "
             "| unsafe samples | non-optimal steps |", "|---|--:|---|--:|--:|--:|--:|--:|--:|--:|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['dt']} | {r['form']} | {r['final_gap_m']:.4g} | "
                     f"{r['final_speed']:.4g} | {r['min_rho']:.3g} | {r['min_h']:.3g} | "
                     f"{r['violations']} | {r['unsafe_samples']} | {r['non_optimal_steps']} |")
    (args.out / "acc-causal-vs-lookahead.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
