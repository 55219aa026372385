"""Randomized closed-loop safety campaigns (robustness evidence for the shipped models).

Adaptive cruise: random monotone leader profiles (stops, stop-and-go restarts, ramps,
sinusoid-on-ramp), random admissible start states and parameters inside the safe set, random
reference inputs (including far outside U), random gains; every sample is checked against the
true safety limits (p ≤ d, 0 ≤ v ≤ v_max, |u| ≤ u_max), ρ ≥ 0 and h ≥ −H_SLACK_PER_DT·dt.

LMI example (paper §4.2): random reference signals (sums of up to three sinusoids with
amplitudes up to 5, any offset in [−2, 2]); every sample is checked for λ_min(R_i(k)) ≥ 0 of
each LMI, |x1| ≤ 1 and |u| ≤ 1.

Run a long seeded campaign with ``python -m pcbf_rt.campaign --model acc --runs 10000`` (or
``--model lmi``); the test suite runs a bounded number through hypothesis.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

from pcbf_rt.filter import SafetyFilter
from pcbf_rt.models import acc
from pcbf_rt.signals import (
    Constant,
    Linear,
    PiecewiseConstant,
    PiecewiseLinear,
    Signal,
    SinusoidRamp,
    SinusoidSum,
)
from pcbf_rt.stepper import simulate

H_SLACK_PER_DT = 0.1
"""Stated allowance c of the campaign's h ≥ −c·dt check [1/s·(unit of h)]."""
RHO_TOL = 1e-8
"""ρ ≥ −RHO_TOL (and λ_min ≥ −RHO_TOL): the guard's tolerance 1e-12 + row_tol for the
loosest shipped backend (DAQP, primal tolerance 1e-8; :mod:`pcbf_rt.guard`): a margin within
the solver's accuracy of 0 is not backtracked for."""

LEADER_KINDS = ("stop", "restart", "ramp", "sinusoid")
REFERENCE_KINDS = ("constant", "sinusoid", "piecewise")


@dataclass(frozen=True)
class AccCase:
    """One random adaptive-cruise run (all primitives, so it can be logged and replayed)."""

    leader_kind: str
    leader_params: tuple[float, ...]
    reference_kind: str
    reference_params: tuple[float, ...]
    x0: tuple[float, float]
    k0: tuple[float, float]
    mu: float
    gamma_h: float
    gamma_rho: float
    dt: float
    horizon: float
    backend: str = "daqp"


@dataclass
class CaseResult:
    """What one run found."""

    samples: int
    violations: dict[str, int]
    min_rho: float
    min_h: float
    status_counts: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No violation, ρ ≥ 0, h within its allowance, no relaxed step."""
        return (not any(self.violations.values()) and self.min_rho >= -RHO_TOL
                and self.status_counts.get("optimal", 0) == self.samples - 1)


def leader_signal(kind: str, p: tuple[float, ...]) -> Signal:
    """Build a monotone leader profile from primitives (see :func:`random_acc_case`)."""
    d0 = p[0]
    if kind == "stop":
        return Constant(d0)
    if kind == "ramp":
        return Linear(d0, p[1])
    if kind == "sinusoid":  # speed ≥ |a·ω| keeps ḋ ≥ 0
        speed, omega = p[1], p[2]
        return SinusoidRamp(d0, speed, p[3] * speed / omega, omega)
    # restart: alternating drive / stop segments, non-decreasing knots
    times, values = [0.0], [d0]
    for i in range(1, len(p) - 1, 2):
        times.append(times[-1] + p[i])
        values.append(values[-1] + p[i + 1])
    return PiecewiseLinear(tuple(times), tuple(values))


def reference_signal(kind: str, p: tuple[float, ...]) -> Signal:
    """Build a reference input u_ref(t) from primitives."""
    if kind == "constant":
        return Constant(p[0])
    if kind == "sinusoid":
        n = (len(p) - 1) // 3
        return SinusoidSum(p[0], p[1:1 + n], p[1 + n:1 + 2 * n], p[1 + 2 * n:1 + 3 * n])
    n = len(p) // 2
    return PiecewiseConstant(tuple(np.cumsum([0.0, *p[:n - 1]]).tolist()), p[n - 1:2 * n - 1])


def random_acc_case(rng: np.random.Generator, backend: str = "daqp") -> AccCase:
    """Draw one admissible case: k ∈ D_ρ at t = 0 and x in the sampled-data safe set.

    Admissible means h2 ≥ 0, v ≥ 0 and h0 ≥ ½v·dt (not only h0 ≥ 0): from h0 = ρ1 = 0 with
    v > 0 no held-input controller can stop in time — the last braking step overshoots the
    stopping point by ½v'(dt − v') ≤ dt²/8 where v' < dt is the speed left — so a start with
    0 ≤ h0 < ½v·dt is inside D_h(k) but outside what any sampled-data loop can keep safe
    (measured: such starts gave permanent relaxation and p > d by ≈ dt²/8).
    One case in five starts exactly on ρ1 = 0 (the stopping point at the leader).
    """
    dt = float(rng.choice([0.005, 0.01, 0.02]))
    v0 = float(rng.uniform(0.0, 4.0))
    p0 = float(rng.uniform(-5.0, 5.0))
    d0 = p0 + 0.5 * v0**2 + float(rng.exponential(2.0)) * (rng.random() < 0.8)
    v_top = 0.5 * (math.sqrt(dt * dt + 4.0 * v0 * v0) - dt)  # largest v with h0 ≥ ½v·dt at p0
    v = float(rng.uniform(0.0, v_top))
    room = max(0.0, 0.5 * (v0**2 - v**2) - 0.5 * v * dt)
    p = float(rng.uniform(p0, p0 + room))
    kind = LEADER_KINDS[int(rng.integers(len(LEADER_KINDS)))]
    if kind == "stop":
        lp: tuple[float, ...] = (d0,)
    elif kind == "ramp":
        lp = (d0, float(rng.uniform(0.0, 4.0)))
    elif kind == "sinusoid":
        lp = (d0, float(rng.uniform(0.1, 3.0)), float(rng.uniform(0.2, 3.0)),
              float(rng.uniform(0.0, 1.0)))
    else:
        segs = []
        for _ in range(int(rng.integers(2, 5))):
            segs += [float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.0, 6.0)) * (
                rng.random() < 0.6)]
        lp = (d0, *segs)
    rkind = REFERENCE_KINDS[int(rng.integers(len(REFERENCE_KINDS)))]
    if rkind == "constant":
        rp: tuple[float, ...] = (float(rng.uniform(-5.0, 5.0)),)
    elif rkind == "sinusoid":
        n = int(rng.integers(1, 4))
        rp = (float(rng.uniform(-2.0, 2.0)), *rng.uniform(0.0, 5.0, n).tolist(),
              *rng.uniform(0.1, 10.0, n).tolist(), *rng.uniform(0.0, 2 * math.pi, n).tolist())
    else:
        n = int(rng.integers(2, 6))
        rp = (*rng.uniform(0.3, 3.0, n - 1).tolist(), *rng.uniform(-5.0, 5.0, n).tolist())
    gamma_h = float(rng.uniform(1.0, 10.0))
    gamma_rho = float(rng.uniform(0.3, 5.0))
    return AccCase(kind, lp, rkind, rp, (p, v), (p0, v0), float(10 ** rng.uniform(-2, 0.5)),
                   gamma_h, gamma_rho, dt, float(rng.uniform(3.0, 10.0)), backend)


def run_acc_case(case: AccCase) -> CaseResult:
    """Replay one case and check every sample."""
    leader = leader_signal(case.leader_kind, case.leader_params)
    ref = reference_signal(case.reference_kind, case.reference_params)
    problem = acc.make_model(leader, mu=case.mu, gamma_h=case.gamma_h,
                             gamma_rho=case.gamma_rho, k0=case.k0)
    flt = SafetyFilter(problem, backend=case.backend, dt=case.dt)
    traj = simulate(flt, case.x0, case.horizon, lambda t: ref.value(t))
    viol = acc.violations(traj.t, traj.x, traj.u, leader)
    min_h = float(traj.h.min())
    viol["h>=-c*dt"] = int(np.sum(traj.h < -H_SLACK_PER_DT * case.dt))
    return CaseResult(len(traj.t), viol, float(traj.rho.min()), min_h,
                      dict(Counter(traj.status[:-1])))


@dataclass(frozen=True)
class LmiCase:
    """One random run of the LMI example: u_ref = offset + Σ aᵢ cos(ωᵢ t + φᵢ)."""

    reference_params: tuple[float, ...]
    dt: float
    backend: str = "daqp"


def random_lmi_case(rng: np.random.Generator, backend: str = "daqp") -> LmiCase:
    """Draw a random reference with 1–3 tones, amplitudes up to 5."""
    n = int(rng.integers(1, 4))
    rp = (float(rng.uniform(-2.0, 2.0)), *rng.uniform(0.0, 5.0, n).tolist(),
          *rng.uniform(0.5, 15.0, n).tolist(), *rng.uniform(0.0, 2 * math.pi, n).tolist())
    return LmiCase(rp, float(rng.choice([0.005, 0.01])), backend)


def run_lmi_case(case: LmiCase) -> CaseResult:
    """Replay one LMI case; λ_min of every LMI is re-evaluated at every sample's (k, t)."""
    from pcbf_rt.models import lmi

    ref = reference_signal("sinusoid", case.reference_params)
    flt = SafetyFilter(lmi.make_model(), backend=case.backend, dt=case.dt)
    traj = simulate(flt, lmi.X0, lmi.HORIZON, lambda t: ref.value(t))
    viol = lmi.violations(traj.t, traj.x, traj.u)
    eig0 = [j for j, n in enumerate(traj.report_names) if n.endswith(".eig0")]
    _, _, final = flt.values(traj.x[-1], traj.k[-1], float(traj.t[-1]))
    lam = min(float(np.nanmin(traj.reports[:-1, eig0])), final)
    viol["lambda_min>=0"] = int(lam < -RHO_TOL)
    return CaseResult(len(traj.t), viol, lam, float(traj.h.min()),
                      dict(Counter(traj.status[:-1])))


def main(argv: list[str] | None = None) -> int:
    """Run a seeded campaign; print a JSON summary; exit 1 if any run failed a check."""
    ap = argparse.ArgumentParser(prog="python -m pcbf_rt.campaign", description=__doc__)
    ap.add_argument("--model", choices=("acc", "lmi"), default="acc")
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backend", default="daqp")
    ap.add_argument("--json", default=None, help="write the summary (and failures) here")
    args = ap.parse_args(argv)
    from pcbf_rt.bench.machine import describe, load_average

    machine = describe()  # at the start: the code and git state the runs use
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    samples, failures, worst = 0, [], None
    min_h, min_rho = math.inf, math.inf
    statuses: Counter[str] = Counter()
    for i in range(args.runs):
        case: AccCase | LmiCase
        if args.model == "acc":
            case = random_acc_case(rng, args.backend)
            res = run_acc_case(case)
        else:
            case = random_lmi_case(rng, args.backend)
            res = run_lmi_case(case)
        samples += res.samples
        if res.min_h < min_h:
            worst = {"run": i, "case": asdict(case), "min_h": res.min_h}
        min_h, min_rho = min(min_h, res.min_h), min(min_rho, res.min_rho)
        statuses.update(res.status_counts)
        if not res.ok:
            failures.append({"run": i, "case": asdict(case), "result": asdict(res)})
    summary = {"model": args.model, "runs": args.runs, "seed": args.seed, "backend": args.backend,
               "samples": samples, "failures": len(failures), "min_h": min_h,
               ("min_rho" if args.model == "acc" else "min_lambda"): min_rho,
               "status_counts": dict(statuses),
               "h_allowance": f"h >= -{H_SLACK_PER_DT}*dt",
               "wall_s": round(time.perf_counter() - t0, 1)}
    print(json.dumps(summary))
    if args.json:
        machine["load_average_end"] = load_average()
        with open(args.json, "w") as fh:
            json.dump({"summary": summary, "machine": machine, "worst_h": worst,
                       "failures": failures[:100]}, fh, indent=1)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
