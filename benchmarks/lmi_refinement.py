"""Cost and accuracy of LMI refinement on the §4.2 example (docs/lmi.md).

For each setting (library default, and two stress settings) and dt, the closed loop
is replayed with the cut QP for several refinement budgets and with the exact SDP. Reported
per run: tracking RMS(u − clip(u_ref)), min λ_min(R_i), min h, max |x1|, relaxed steps, cuts
per step (mean / max), and the per-call wall time of the filter in µs (p50 / p90 / p99,
including refinement). A second table compares the cut QP with the exact SDP on the SDP
trajectory's own states (same step, max |u − u_SDP|).

    python benchmarks/lmi_refinement.py [--dt 0.01] [--backends daqp,piqp] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pcbf_rt import SafetyFilter, SolverOptions
from pcbf_rt.bench.machine import describe
from pcbf_rt.models import lmi
from pcbf_rt.sdp import exact_filter

SETTINGS = {
    "default": {},
    "mu0.001_g5": {"mu": 0.001, "gamma_h": 5.0, "gamma_R": 5.0},
    "mu0.01_g10": {"mu": 0.01, "gamma_h": 10.0, "gamma_R": 10.0},
}
BUDGETS = (0, 1, 3, 10, 30)


def lam_min(k: np.ndarray) -> float:
    """Smallest eigenvalue over R1..R3 (eqs. 20, 22, 24) at parameter k."""
    b, P = lmi.ellipse(k)
    K = np.asarray(k, dtype=float)[4:6].reshape(1, 2)
    Acl = lmi.A - lmi.B @ K
    Rs = (-P @ Acl - Acl.T @ P, P - 2.0 * b * K.T @ K, P - np.diag([2.0 * b, 0.0]))
    return min(float(np.linalg.eigvalsh(R)[0]) for R in Rs)


def replay(flt: SafetyFilter, dt: float) -> dict:
    """Closed loop with the exact zero-order-hold plant; per-call wall time measured here."""
    ref = lmi.reference()
    x = np.array(lmi.X0, dtype=float)
    steps = round(lmi.HORIZON / dt)
    us, u, uc, xs, h, rounds, relaxed, states = [], [], [], [x.copy()], [], [], 0, []
    lam = lam_min(flt.k)
    names = flt.report_names
    cols = [i for i, n in enumerate(names) if n.endswith(".rounds")]
    for i in range(steps):
        t = i * dt
        ur = ref.value(t)
        states.append((x.copy(), flt.k, t, ur))
        t0 = time.perf_counter_ns()
        ui = float(flt(x, ur, t)[0])
        us.append((time.perf_counter_ns() - t0) / 1e3)
        rec = flt.last
        assert rec is not None
        relaxed += rec.status.value != "optimal"
        rounds.append(float(rec.reports[cols].sum()))
        h.append(rec.h)
        u.append(ui)
        uc.append(min(max(ur, -1.0), 1.0))
        x = np.array([x[0] + dt * x[1] + 0.5 * dt * dt * ui, x[1] + dt * ui])
        xs.append(x.copy())
        lam = min(lam, lam_min(flt.k))
    xa = np.array(xs)
    return {
        "rms": float(np.sqrt(np.mean((np.array(u) - np.array(uc)) ** 2))),
        "min_lambda": float(lam), "min_h": float(min(h)),
        "max_abs_x1": float(np.abs(xa[:, 0]).max()), "relaxed": relaxed,
        "cuts_mean": float(np.mean(rounds)), "cuts_max": float(np.max(rounds)),
        "us_p50": float(np.percentile(us, 50)), "us_p90": float(np.percentile(us, 90)),
        "us_p99": float(np.percentile(us, 99)), "u": u, "states": states,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--backends", default="daqp,piqp")
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    dt = args.dt
    results: dict = {"machine": describe(), "dt": dt, "runs": []}
    print(f"# dt = {dt}; {results['machine']['platform']}")
    print(f"{'setting':11s} {'solver':16s} {'rms':>7s} {'minλ':>9s} {'min h':>9s} "
          f"{'max|x1|':>8s} {'rlx':>4s} {'cuts':>5s} {'max':>4s} "
          f"{'p50µs':>7s} {'p90µs':>7s} {'p99µs':>7s} {'max|u−u_SDP|':>13s}")
    for name, kw in SETTINGS.items():
        sdp = replay(exact_filter(lmi.make_model(**kw), dt), dt)
        probe = exact_filter(lmi.make_model(**kw), dt, solver_options=SolverOptions(eps=1e-9))
        u_sdp = []
        for x, k, t, ur in sdp["states"]:   # the exact step on the SDP trajectory's states
            probe.reset(k)
            u_sdp.append(float(probe(x, ur, t)[0]))
            assert probe.last is not None and probe.last.status.value == "optimal"
        rows = [("sdp:clarabel", sdp, 0.0)]
        for solver in ("cvxpy-clarabel", "cvxpy-scs"):
            flt = exact_filter(lmi.make_model(**kw), dt, solver=solver)
            run = replay(flt, dt) if dt >= 0.01 else None
            if run is not None:
                rows.append((f"sdp:{solver}", run, float(np.max(np.abs(
                    np.array(run["u"]) - np.array(sdp["u"]))))))
        for backend in args.backends.split(","):
            for n in BUDGETS:
                flt = SafetyFilter(lmi.make_model(n_refine=n, **kw), backend, dt)
                run = replay(flt, dt)
                diff = []
                cut = SafetyFilter(lmi.make_model(n_refine=n, **kw), backend, dt)
                for (x, k, t, ur), us in zip(sdp["states"], u_sdp, strict=True):
                    cut.reset(k)
                    diff.append(abs(float(cut(x, ur, t)[0]) - us))
                rows.append((f"{backend} n_refine={n}", run, float(max(diff))))
        for label, run, du in rows:
            print(f"{name:11s} {label:16s} {run['rms']:7.4f} {run['min_lambda']:9.2e} "
                  f"{run['min_h']:9.2e} {run['max_abs_x1']:8.5f} {run['relaxed']:4d} "
                  f"{run['cuts_mean']:5.1f} {run['cuts_max']:4.0f} {run['us_p50']:7.0f} "
                  f"{run['us_p90']:7.0f} {run['us_p99']:7.0f} {du:13.2e}")
            results["runs"].append({"setting": name, "solver": label, "max_du_vs_sdp": du,
                                    **{k: v for k, v in run.items()
                                       if k not in ("u", "states")}})
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
