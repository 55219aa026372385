"""Randomly generated problems written as a user would write them, for safety campaigns.

Each case is a robot that must keep a control point q out of a keep-out disk of radius R
centred at the parameter k, while a parameter constraint keeps a circular obstacle of radius
r < R inside that disk (the PCBF pattern of the README's unicycle):

    h(x, k)  = ‖q(x) − k‖² − R²          ρ(k, t) = (R − r)² − ‖k − c(t)‖²

so that h ≥ 0 and ρ ≥ 0 give ‖q − c(t)‖ ≥ r. Robots (``FAMILIES``): a single integrator
(q = p), a double integrator with a look-ahead point (q = p + T·v) and a unicycle with a
look-ahead point (q = p + l·(cos θ, sin θ)). Obstacles (``MOTIONS``): static, orbiting (∂ρ/∂t
of both signs) or drifting. Gains, step size dt ∈ [0.002, 0.05], bounds and the go-to-goal
reference (gains up to 20, so far outside U) are drawn at random; the start is drawn inside
the safe set (redrawn otherwise, counted). No margins, no hand-derived numbers: the models go
through the public symbolic API only.

Every sample is re-evaluated independently of the filter (h, ρ and the clearance from the
trajectory's x, k and t in NumPy) and counted against the statuses the filter reported. The
summary gives: runs, samples, ``safe_runs`` (every sample inside the safe set),
``unsafe_samples``, ``unsafe_optimal`` (samples outside whose own step reported ``optimal``;
the filter must never do that), ``unsafe_after_optimal`` (samples outside right after a step
reported ``optimal``: the one-step guarantee of docs/sampled.md broken),
``infeasible_runs`` (a step ``relaxed`` or ``hold``: the QP had no solution) and
``unsafe_feasible_runs`` (runs that left the safe set without any such step).

    python -m pcbf_rt.generated --runs 2000 --seed 0 --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.filter import SafetyFilter
from pcbf_rt.stepper import Trajectory, simulate
from pcbf_rt.symbolic.model import Model

FAMILIES = ("single", "double", "unicycle")
MOTIONS = ("static", "orbit", "drift")
SAFE_TOL = 1e-6
"""A sample is inside the safe set if h ≥ −SAFE_TOL and ρ ≥ −SAFE_TOL (the filter's default
``safe_tol``, the same test its ``safe`` flag makes)."""
MAX_STEPS = 3000
"""Horizons are cut to this many steps (a small dt would otherwise dominate a campaign)."""


@dataclass(frozen=True)
class GeneratedCase:
    """One random problem and run (primitives only, so it can be logged and replayed).

    Attributes:
        family: Robot (``FAMILIES``).
        motion: Obstacle motion (``MOTIONS``).
        r: Obstacle radius [m]; R = r + delta is the keep-out radius.
        delta: R − r [m].
        centre: c(0) for static and drifting obstacles, the orbit's centre otherwise [m].
        motion_params: Orbit (radius, ω, phase) or drift velocity (vx, vy); empty if static.
        reach: Look-ahead T [s] (double integrator) or l [m] (unicycle); 0 otherwise.
        u_max: Input bounds: |u_i| ≤ u_max (integrators), |v| ≤ u_max[0], |ω| ≤ u_max[1].
        mu, alpha, alpha_rho: Gains (eq. 9, 13).
        dt: Step [s]. horizon: Duration [s].
        x0: Start state. goals: The two goals the reference shuttles between [m].
        gain: Go-to-goal gain of the reference. period: Time between goal switches [s].
        redraws: Starts rejected before this one (outside the safe set).
        backend: QP backend.
    """

    family: str
    motion: str
    r: float
    delta: float
    centre: tuple[float, float]
    motion_params: tuple[float, ...]
    reach: float
    u_max: tuple[float, float]
    mu: float
    alpha: float
    alpha_rho: float
    dt: float
    horizon: float
    x0: tuple[float, ...]
    goals: tuple[tuple[float, float], tuple[float, float]]
    gain: float
    period: float
    redraws: int = 0
    backend: str = "daqp"


@dataclass
class GeneratedResult:
    """What one run found (samples are the trajectory's, including the last one)."""

    samples: int
    unsafe_samples: int
    unsafe_optimal: int
    unsafe_after_optimal: int
    min_h: float
    min_rho: float
    min_clearance: float
    status_counts: dict[str, int] = field(default_factory=dict)

    @property
    def safe(self) -> bool:
        """Every sample inside the safe set."""
        return self.unsafe_samples == 0

    @property
    def infeasible(self) -> bool:
        """Some step's QP could not be solved (status ``relaxed`` or ``hold``)."""
        return bool(self.status_counts.get("relaxed", 0) or self.status_counts.get("hold", 0))


def _centre(case: GeneratedCase, t: Any, lib: Any) -> tuple[Any, Any]:
    """c(t) as expressions (lib = casadi) or arrays (lib = numpy)."""
    cx, cy = case.centre
    if case.motion == "orbit":
        a, om, ph = case.motion_params
        return cx + a * lib.cos(om * t + ph), cy + a * lib.sin(om * t + ph)
    if case.motion == "drift":
        vx, vy = case.motion_params
        return cx + vx * t, cy + vy * t
    return cx + 0.0 * t, cy + 0.0 * t


def _point(case: GeneratedCase, x: Any, lib: Any) -> tuple[Any, Any]:
    """The control point q(x)."""
    if case.family == "single":
        return x[0], x[1]
    if case.family == "double":
        return x[0] + case.reach * x[2], x[1] + case.reach * x[3]
    return x[0] + case.reach * lib.cos(x[2]), x[1] + case.reach * lib.sin(x[2])


def build(case: GeneratedCase) -> Model:
    """The case's model, written with the public symbolic API only."""
    m = Model(f"generated_{case.family}", mu=case.mu, alpha=case.alpha,
              alpha_rho=case.alpha_rho)
    if case.family == "unicycle":
        px, py, th = ca.vertsplit(m.state("px", "py", "theta"))
        v, om = ca.vertsplit(m.input("v", "omega", lo=(-case.u_max[0], -case.u_max[1]),
                                     hi=case.u_max))
        m.dynamics(ca.vertcat(v * ca.cos(th), v * ca.sin(th), om))
        x = [px, py, th]
    else:
        pos = ca.vertsplit(m.state("px", "py", *(("vx", "vy") if case.family == "double"
                                                else ())))
        u = m.input("ux", "uy", lo=-case.u_max[0], hi=case.u_max[0])
        m.dynamics(u if case.family == "single" else ca.vertcat(pos[2], pos[3], u))
        x = pos
    c0 = _centre(case, 0.0, math)
    k = m.param("kx", "ky", init=c0)
    qx, qy = _point(case, x, ca)
    big_r = case.r + case.delta
    m.barrier("keep_out", (qx - k[0]) ** 2 + (qy - k[1]) ** 2 - big_r**2)
    cx, cy = _centre(case, m.t, ca)
    m.rho("inside", case.delta**2 - (k[0] - cx) ** 2 - (k[1] - cy) ** 2)
    return m


def reference(case: GeneratedCase) -> Any:
    """u_ref(t, x): go to the current goal (switching every ``period``), unsaturated."""
    goals = np.array(case.goals)

    def u_ref(t: float, x: np.ndarray) -> np.ndarray:
        goal = goals[int(t // case.period) % 2]
        if case.family == "single":
            return case.gain * (goal - x[:2])
        if case.family == "double":
            return case.gain * (goal - x[:2]) - 2.0 * math.sqrt(case.gain) * x[2:4]
        dx, dy = goal - x[:2]
        err = math.atan2(dy, dx) - x[2]
        err = math.atan2(math.sin(err), math.cos(err))
        return np.array([case.gain * (dx * math.cos(x[2]) + dy * math.sin(x[2])),
                         4.0 * case.gain * err])

    return u_ref


def true_values(case: GeneratedCase, traj: Trajectory) -> tuple[np.ndarray, ...]:
    """(h, ρ, clearance ‖q − c‖ − r) at every sample, from x, k, t alone."""
    x, k, t = traj.x.T, traj.k.T, traj.t
    qx, qy = _point(case, x, np)
    cx, cy = _centre(case, t, np)
    big_r = case.r + case.delta
    h = (qx - k[0]) ** 2 + (qy - k[1]) ** 2 - big_r**2
    rho = case.delta**2 - (k[0] - cx) ** 2 - (k[1] - cy) ** 2
    clearance = np.hypot(qx - cx, qy - cy) - case.r
    return h, rho, clearance


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_case(rng: np.random.Generator, backend: str = "daqp") -> GeneratedCase:
    """Draw one case (module doc); the start is redrawn until h(x0, k0) > 0."""
    family = str(rng.choice(FAMILIES))
    motion = str(rng.choice(MOTIONS))
    r, delta = float(rng.uniform(0.2, 0.6)), float(rng.uniform(0.2, 0.6))
    centre = (float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-1.0, 1.0)))
    params: tuple[float, ...] = ()
    if motion == "orbit":
        params = (float(rng.uniform(0.2, 1.0)), float(rng.uniform(0.1, 1.0)) *
                  float(rng.choice([-1.0, 1.0])), float(rng.uniform(0.0, 2 * math.pi)))
    elif motion == "drift":
        params = tuple(float(v) for v in rng.uniform(-0.3, 0.3, 2))
    reach = {"single": 0.0, "double": float(rng.uniform(0.2, 1.0)),
             "unicycle": float(rng.uniform(0.1, 0.4))}[family]
    u_max = (float(rng.uniform(0.5, 2.0)), float(rng.uniform(1.0, 4.0)))
    dt = float(rng.uniform(0.002, 0.05))
    top = min(20.0, 1.0 / dt)
    alpha, alpha_rho = _log_uniform(rng, 0.5, top), _log_uniform(rng, 0.5, top)
    horizon = min(float(rng.uniform(5.0, 20.0)), MAX_STEPS * dt)
    goals = ((-3.0, float(rng.uniform(-1.0, 1.0))), (3.0, float(rng.uniform(-1.0, 1.0))))
    case = GeneratedCase(family, motion, r, delta, centre, params, reach, u_max,
                         _log_uniform(rng, 0.1, 10.0), alpha, alpha_rho, dt, horizon, (),
                         goals, _log_uniform(rng, 0.5, 20.0), float(rng.uniform(3.0, 10.0)),
                         0, backend)
    redraws = 0
    while True:
        p = rng.uniform(-3.5, 3.5, 2)
        rest = {"single": [], "double": rng.uniform(-0.5, 0.5, 2).tolist(),
                "unicycle": [float(rng.uniform(-math.pi, math.pi))]}[family]
        x0 = (*p.tolist(), *rest)
        qx, qy = _point(case, x0, math)
        cx, cy = _centre(case, 0.0, math)
        if (qx - cx) ** 2 + (qy - cy) ** 2 > (r + delta) ** 2:
            break
        redraws += 1
    return replace(case, x0=x0, redraws=redraws)


def run_case(case: GeneratedCase, engine: str | None = None) -> GeneratedResult:
    """Replay one case in closed loop (plant: the model's RK4 step) and check every sample.

    Args:
        case: The drawn case.
        engine: The filter's engine (None: :class:`~pcbf_rt.SafetyFilter`'s default). Every
            case is a new model, so the native engine compiles one C library per case;
            both engines compute the same steps (the parity tests), and :func:`campaign`
            defaults to the Python one.
    """
    flt = SafetyFilter(build(case), backend=case.backend, dt=case.dt, engine=engine)
    traj = simulate(flt, case.x0, case.horizon, reference(case))
    h, rho, clearance = true_values(case, traj)
    unsafe = (h < -SAFE_TOL) | (rho < -SAFE_TOL)
    status = np.array([*traj.status[:-1], "-"])
    optimal = status == "optimal"
    after = np.zeros_like(unsafe)
    after[1:] = optimal[:-1]
    return GeneratedResult(len(traj.t), int(unsafe.sum()), int((unsafe & optimal).sum()),
                           int((unsafe & after).sum()), float(h.min()), float(rho.min()),
                           float(clearance.min()), dict(Counter(traj.status[:-1])))


def campaign(runs: int, seed: int, backend: str = "daqp", workers: int = 1,
             engine: str = "python") -> dict[str, Any]:
    """Run ``runs`` seeded cases in ``workers`` processes on ``engine``.

    The cases are drawn in order from one generator, so the result does not depend on
    ``workers``.

    Returns:
        ``summary`` (module doc), ``worst_h`` (the run with the smallest h) and
        ``unsafe_runs`` (the first 100 runs with a sample outside the safe set).
    """
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    totals: Counter[str] = Counter()
    statuses: Counter[str] = Counter()
    worst: dict[str, Any] = {"min_h": math.inf}
    unsafe_runs: list[dict[str, Any]] = []
    cases = [random_case(rng, backend) for _ in range(runs)]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            results = list(pool.map(run_case, cases, [engine] * runs, chunksize=8))
    else:
        results = [run_case(case, engine) for case in cases]
    for i, (case, res) in enumerate(zip(cases, results, strict=True)):
        totals.update(samples=res.samples, unsafe_samples=res.unsafe_samples,
                      unsafe_optimal=res.unsafe_optimal,
                      unsafe_after_optimal=res.unsafe_after_optimal, redraws=case.redraws,
                      safe_runs=int(res.safe), infeasible_runs=int(res.infeasible),
                      unsafe_feasible_runs=int(not res.safe and not res.infeasible))
        statuses.update(res.status_counts)
        if res.min_h < worst["min_h"]:
            worst = {"run": i, "min_h": res.min_h, "case": asdict(case)}
        if not res.safe and len(unsafe_runs) < 100:
            unsafe_runs.append({"run": i, "case": asdict(case), "result": asdict(res)})
    for key in ("unsafe_optimal", "unsafe_after_optimal", "unsafe_feasible_runs",
                "infeasible_runs", "unsafe_samples"):
        totals.setdefault(key, 0)
    summary = {"runs": runs, "seed": seed, "backend": backend, "engine": engine,
               **dict(totals),
               "status_counts": dict(statuses), "safe_tol": SAFE_TOL,
               "wall_s": round(time.perf_counter() - t0, 1)}
    return {"summary": summary, "worst_h": worst, "unsafe_runs": unsafe_runs}


def main(argv: list[str] | None = None) -> int:
    """Run a seeded campaign and print the summary.

    Exits 1 if a sample outside the safe set followed or carried a step reported ``optimal``.
    """
    ap = argparse.ArgumentParser(prog="python -m pcbf_rt.generated", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backend", default="daqp")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--engine", default="python", choices=("python", "native"),
                    help="filter engine (default python: every case is a new model)")
    ap.add_argument("--json", default=None, help="write the summary and unsafe runs here")
    args = ap.parse_args(argv)
    from pcbf_rt.bench.machine import describe

    machine = describe()
    out = campaign(args.runs, args.seed, args.backend, args.workers, args.engine)
    print(json.dumps(out["summary"]))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            command = ["python", "-m", "pcbf_rt.generated", *(sys.argv[1:] if argv is None
                                                              else argv)]
            json.dump({"command": command, **out, "machine": machine}, fh, indent=1)
    s = out["summary"]
    return 1 if s.get("unsafe_optimal", 0) or s.get("unsafe_after_optimal", 0) else 0


if __name__ == "__main__":
    sys.exit(main())
