"""Period-2 oscillation of the filtered input on the LMI example (docs/lmi.md §10).

    python benchmarks/lmi_period2.py [--out benchmarks/results] [--stem lmi-period2]

Replays the shipped LMI configs at dt = 0.01 and 0.001 with the cut QP as shipped, with the
predicted cut off (``model.predict = false``), with no refinement (``model.n_refine = 0``),
and ``lmi_double_integrator`` also with the exact SDP (Clarabel, :func:`pcbf_rt.sdp.exact_filter`).
A period-2 component of u shows as a second difference Δ²u_i = u_{i+1} − 2u_i + u_{i−1} whose
sign alternates from step to step. Reported per run: the steps inside runs of at least
``MIN_RUN`` consecutive alternations (|Δ²u| > ``FLOOR``, so rounding is not counted), how many
such runs and the longest, the amplitude |u_i − (u_{i−1} + u_{i+1})/2| / 2 over those steps
(median, p90 and max), and the steps not reported ``optimal``; for the shipped cut QP also
max |u − u'| against the same run started from k(0) with P11 moved by one rounding
(``numpy.nextafter``), which the oscillation amplifies. An isolated jump of u_ref (the
step reference) alternates at most three times and is not counted as a run of its own, but a
jump inside a run enters its amplitude (the max; the p90 stays clear of it).

Results (with the machine and versions) go to ``<stem>.json`` and ``.md`` in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt import Trajectory, config, simulate
from pcbf_rt.bench import machine
from pcbf_rt.bench.report import machine_lines
from pcbf_rt.models import lmi
from pcbf_rt.sdp import exact_filter

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ("lmi_double_integrator", "lmi_step_reference", "lmi_two_tone")
VARIANTS: dict[str, dict[str, Any]] = {"shipped": {}, "predict off": {"predict": False},
                                       "n_refine 0": {"n_refine": 0}}
MIN_RUN = 4
"""Consecutive sign alternations of Δ²u that count as a period-2 run."""
FLOOR = 1e-6
"""|Δ²u| below this is not counted (rounding, a smooth u at small dt)."""


def period2(u: np.ndarray) -> dict[str, Any]:
    """Period-2 statistics of one input sequence u, shape (steps,)."""
    d2 = u[2:] - 2.0 * u[1:-1] + u[:-2]
    amp = np.abs(u[1:-1] - 0.5 * (u[2:] + u[:-2])) / 2.0
    alt = np.zeros(d2.size, dtype=bool)
    alt[1:] = (np.sign(d2[1:]) != np.sign(d2[:-1])) & (np.abs(d2[1:]) > FLOOR)
    member = np.zeros(d2.size, dtype=bool)
    runs, start = [], None
    for i, a in enumerate([*alt, False]):
        if a and start is None:
            start = i
        elif not a and start is not None:
            if i - start >= MIN_RUN:
                runs.append(i - start)
                member[start:i] = True
            start = None
    inside = amp[member]
    return {"period2_steps": int(member.sum()), "runs": len(runs),
            "longest_run": max(runs, default=0),
            "amplitude_median": float(np.median(inside)) if inside.size else 0.0,
            "amplitude_p90": float(np.percentile(inside, 90)) if inside.size else 0.0,
            "amplitude_max": float(inside.max()) if inside.size else 0.0}


def _record(traj: Trajectory) -> dict[str, Any]:
    """One run's steps, period-2 statistics and non-optimal steps."""
    return {"steps": int(traj.steps), **period2(traj.u[:-1, 0]),
            "not_optimal": int(sum(s != "optimal" for s in traj.status[:-1]))}


def _config_run(name: str, dt: float, model: dict[str, Any], ulp: bool) -> dict[str, Any]:
    raw = tomllib.loads((ROOT / "configs" / f"{name}.toml").read_text(encoding="utf-8"))
    raw["model"].update(model)
    traj = config.parse(raw, name, dt=dt).run()
    rec = _record(traj)
    if ulp:  # the same run from k(0) with P11 one rounding up
        k0 = [float(v) for v in traj.k[0]]
        k0[1] = float(np.nextafter(k0[1], np.inf))
        raw.setdefault("initial", {})["k"] = k0
        other = config.parse(raw, name, dt=dt).run()
        rec["max_du_one_ulp_k0"] = float(np.max(np.abs(other.u[:-1, 0] - traj.u[:-1, 0])))
    return rec


def _sdp_run(dt: float) -> dict[str, Any]:
    ref = lmi.reference()
    return _record(simulate(exact_filter(lmi.make_model(), dt), lmi.X0, lmi.HORIZON,
                            lambda t: ref.value(t)))


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.1e}"


def markdown(doc: dict[str, Any]) -> str:
    """The results file's Markdown table."""
    lines = ["# Period-2 oscillation of u on the LMI example", "", *machine_lines(doc["machine"]),
             f"- a run: ≥ {doc['min_run']} consecutive sign alternations of Δ²u with "
             f"|Δ²u| > {doc['floor']:g}", "",
             "| config | dt s | filter | steps | steps in runs | runs | longest | amplitude "
             "median | amplitude p90 | amplitude max | not optimal | max \\|Δu\\|, k(0) one "
             "rounding away |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["records"]:
        lines.append(f"| {r['config']} | {r['dt']:g} | {r['variant']} | {r['steps']} | "
                     f"{r['period2_steps']} | {r['runs']} | {r['longest_run']} | "
                     f"{r['amplitude_median']:.1e} | {r['amplitude_p90']:.1e} | "
                     f"{r['amplitude_max']:.1e} | {r['not_optimal']} | "
                     f"{_fmt(r.get('max_du_one_ulp_k0'))} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--stem", default="lmi-period2")
    ap.add_argument("--dt", type=float, nargs="+", default=[0.01, 0.001])
    args = ap.parse_args(argv)
    info = machine.describe()
    records = []
    for dt in args.dt:
        for name in CONFIGS:
            for variant, model in VARIANTS.items():
                records.append({"config": name, "dt": dt, "variant": f"cut QP, {variant}",
                                **_config_run(name, dt, model, ulp=not model)})
        records.append({"config": "lmi_double_integrator", "dt": dt,
                        "variant": "exact SDP (Clarabel)", **_sdp_run(dt)})
    doc = {"schema": "pcbf_rt.lmi_period2/1", "machine": info, "min_run": MIN_RUN,
           "floor": FLOOR, "records": records}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / f"{args.stem}.json", out / f"{args.stem}.md"
    js.write_text(json.dumps(doc, indent=1) + "\n")
    md.write_text(markdown(doc))
    print(markdown(doc))
    print(f"wrote {js}\nwrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
