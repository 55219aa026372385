"""Sample-exact rows without hand margins (pcbf_rt.sampled; docs/sampled.md).

The test case is the unicycle of examples/unicycle.py: a look-ahead point kept out of a
disk that must cover an orbiting obstacle (a time-varying ρ with ∂ρ/∂t of both signs). Without
a hand-derived margin the continuous-time rows lose both h and ρ at a fixed step; the one-step
check keeps both at every sample. The tolerances below follow from the check's own: a row is
re-solved while D < −ε with ε = 10·row_tol = 1e-7 (DAQP's primal tolerance 1e-8), so φ can
lose at most ε·dt per step and settles no lower than −ε/γ (γ = 2 for ρ, 5 for h): ≥ −5e-8.
"""

from __future__ import annotations

import math
import runpy
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import (
    InputPolytope,
    Model,
    Problem,
    SafetyFilter,
    ScalarParamConstraint,
    SmoothPiece,
    simulate,
)

ROOT = Path(__file__).resolve().parents[1]
UNICYCLE = runpy.run_path(str(ROOT / "examples" / "unicycle.py"))
FLOOR = -5e-8
"""−ε/γ with ε = 1e-7 and γ = 2 (module doc)."""


def _unicycle(margins: bool) -> Model:
    m = UNICYCLE["model"]()
    if margins:  # the hand-derived one-step bounds a user without the check would need
        m.pieces[0].sampled_margin, m.rhos[0].sampled_margin = 4.2, 2.0
        m.version += 1
    return m


def _run(margins: bool, sample_exact: bool):
    flt = SafetyFilter(_unicycle(margins), dt=0.01, sample_exact=sample_exact)
    return simulate(flt, [-3.0, 0.0, 0.0], 40.0, UNICYCLE["goal_reference"])


@pytest.mark.parametrize("margins", [False, True], ids=["no_margins", "hand_margins"])
def test_unicycle_around_an_orbiting_obstacle_is_safe_at_every_sample(margins: bool) -> None:
    traj = _run(margins, sample_exact=True)
    assert set(traj.status[:-1]) == {"optimal"} and traj.safe.all()
    assert traj.h.min() >= FLOOR and traj.rho.min() >= FLOOR
    # the look-ahead point never enters the real obstacle (radius 0.5 around c(t))
    c = 0.8 * np.stack([np.cos(0.4 * traj.t), np.sin(0.4 * traj.t)], axis=1)
    look = traj.x[:, :2] + 0.2 * np.stack([np.cos(traj.x[:, 2]), np.sin(traj.x[:, 2])], axis=1)
    assert np.linalg.norm(look - c, axis=1).min() >= 0.5
    # re-solves are rare: the margins carried from step to step usually suffice
    assert traj.rounds.sum() <= 0.02 * traj.steps
    if margins:  # the hand margins make the check redundant
        assert traj.rounds.sum() == 0


def test_without_the_check_or_margins_the_loss_is_reported_never_silent() -> None:
    traj = _run(False, sample_exact=False)
    lost = (traj.h < -1e-6) | (traj.rho.min(axis=1) < -1e-6)
    assert lost.sum() > 100  # h goes down to −4.2e-3, ρ to −2.0e-3 (docs/sampled.md)
    status = np.array(traj.status)
    # every sample outside the safe set is a step reported unsafe, none as optimal
    assert not np.any(lost[:-1] & (status[:-1] == "optimal"))
    assert np.all(status[:-1][~traj.safe[:-1]] == "unsafe")
    assert _run(True, sample_exact=False).safe.all()  # hand margins alone also work


def test_the_one_step_condition_is_the_exact_change_over_a_step() -> None:
    """D = (h(x̂⁺, k⁺, t + dt) − h)/dt + α(h) at the answer, x̂⁺ the RK4 step, k⁺ = k + dt·k̇:
    checked against the same quantities computed by hand for the unicycle."""
    flt = SafetyFilter(_unicycle(False), dt=0.01)
    x = np.array([-0.9, 0.3, 0.2])
    t = 1.3
    flt(x, np.array([1.0, 0.5]), t)
    rec = flt.last
    u, kdot, k = rec.u, rec.kdot, rec.k

    def f(s: np.ndarray) -> np.ndarray:
        return np.array([u[0] * math.cos(s[2]), u[0] * math.sin(s[2]), u[1]])

    k1 = f(x)
    k2 = f(x + 0.005 * k1)
    k3 = f(x + 0.005 * k2)
    k4 = f(x + 0.01 * k3)
    xn = x + (0.01 / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    kn = k + 0.01 * kdot

    def h(s: np.ndarray, c: np.ndarray) -> float:
        look = s[:2] + 0.2 * np.array([math.cos(s[2]), math.sin(s[2])])
        return float(np.sum((look - c) ** 2) - 1.0)

    np.testing.assert_allclose(flt.predicted_state(), xn, rtol=0, atol=1e-15)
    assert np.allclose(rec.k_next, kn, rtol=0, atol=1e-15)
    D = (h(xn, kn) - h(x, k)) / 0.01 + 5.0 * h(x, k)
    out = flt._outputs
    assert out.D[0] == pytest.approx(D, rel=1e-9, abs=1e-9)
    # the truncation E is the row's value at the answer minus D
    row = out.A[0] @ np.concatenate([u, kdot]) - (out.lo[0] - rec.margins[0])
    assert out.E[0] == pytest.approx(row - D, rel=1e-9, abs=1e-9)


def test_the_callable_front_end_is_made_sample_exact_too() -> None:
    """The README leash written with callables and no sampled_margin: the one-step check
    keeps h ≥ 0 where the continuous-time row alone lets it dip by O(dt²) per step."""
    R = 1.0
    leash = SmoothPiece("leash", value=lambda x, k, t: R**2 - (x - k) @ (x - k),
                        grad_x=lambda x, k, t: -2.0 * (x - k),
                        grad_k=lambda x, k, t: 2.0 * (x - k))
    rails = [ScalarParamConstraint(n, value=lambda k, t, c=c, w=w: c + w @ k,
                                   grad_k=lambda k, t, w=w: w)
             for n, c, w in (("rail_start", 0.0, np.array([1.0, 0.0])),
                             ("rail_end", 3.0, np.array([-1.0, 0.0])),
                             ("rail_low", 0.5, np.array([0.0, 1.0])),
                             ("rail_high", 0.5, np.array([0.0, -1.0])))]
    problem = Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                      inputs=InputPolytope.box(-1.0, 1.0, m=2), params=2, barrier=[leash],
                      rho=rails, mu=0.5, alpha=2.0, alpha_rho=1.0, k0=[0.0, 0.0])
    goal = np.array([6.0, 2.0])
    runs = {}
    for exact in (False, True):
        flt = SafetyFilter(problem, dt=0.01, sample_exact=exact)
        runs[exact] = simulate(flt, [0.0, 0.0], 10.0, lambda t, x: np.clip(goal - x, -1, 1))
    assert runs[False].h.min() < -1e-5  # the continuous-time row dips below 0
    assert runs[True].h.min() >= -5e-8 and runs[True].safe.all()
    assert runs[True].rounds.sum() > 0


def test_a_measured_input_uses_its_worst_next_value() -> None:
    """A wall at a measured position d that may approach at ≤ 0.5 m/s: h = d − x. The filter
    does not know d(t + dt); it must hold h ≥ 0 for every d⁺ ≥ d − 0.5·dt, so a wall that does
    approach at 0.5 m/s is never crossed, and rows use the worst rate, not the true one."""
    m = Model("wall", mu=1.0, alpha=2.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=0.0)
    d = m.measured("d", rate=(-0.5, 0.0))
    m.dynamics(u)
    m.barrier("wall", d - x - k[0])
    m.rho("k_lo", k[0])
    m.rho("k_hi", 0.5 - k[0])
    flt = SafetyFilter(m, dt=0.05)
    traj = simulate(flt, [0.0], 6.0, lambda t: 1.0, measured=lambda t: np.array([2.0 - 0.5 * t]))
    assert traj.safe.all() and (traj.w[:, 0] - traj.x[:, 0] >= -1e-9).all()
    assert traj.h.min() >= -1e-9
    assert traj.measured_names == ("d",)
