"""The guard on k⁺ (pcbf_rt.guard; docs/sampled.md): backtrack when it helps, recover or
report when it cannot, never freeze k into unsafety silently."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import Model, SafetyFilter, StepStatus, simulate
from pcbf_rt.guard import GUARD_TOL
from pcbf_rt.signals import PiecewiseConstant


def _curved(alpha_rho: float = 10.0) -> Model:
    """ẋ = u, h = k − x (x below k), ρ = 1 − k² (k ≤ 1): ρ is concave along the k-step."""
    m = Model("curved", mu=0.01, alpha=1.0, alpha_rho=alpha_rho)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=0.5)
    m.dynamics(u)
    m.barrier("below", k[0] - x[0])
    m.rho("k_le_1", 1.0 - k[0] ** 2)
    return m


@pytest.mark.parametrize(("sample_exact", "guard"), [(False, True), (True, True),
                                                     (False, False)])
def test_guard_and_one_step_check_keep_a_curved_rho(sample_exact: bool, guard: bool) -> None:
    flt = SafetyFilter(_curved(), dt=0.1, guard=guard, sample_exact=sample_exact)
    traj = simulate(flt, [0.0], 6.0, lambda t: 1.0)
    backtracked = np.any(traj.guard_scale[:-1] < 1.0)
    if sample_exact:  # the ρ row itself meets the exact one-step condition: nothing to undo
        assert traj.rho.min() >= -1e-9 and not backtracked
    elif guard:
        # k settles on ρ = 0, where rounding and the solver's row accuracy move ρ a little
        # either way: the guard accepts margins above −τ (τ = 1e-12 + DAQP's primal tolerance)
        assert flt.guard_tol == pytest.approx(GUARD_TOL + 1e-8)
        assert traj.rho.min() >= -flt.guard_tol and backtracked
    else:  # the Euler k-step alone crosses ρ = 0 by far more than rounding
        assert traj.rho.min() < -1e-4
    assert set(traj.status[:-1]) == ({"optimal"} if guard else {"optimal", "unsafe"})


def _jumping(home: bool = False) -> Model:
    """k must stay within 0.3 of a target c(t) that jumps from 0 to 1 at t = 0.5 s and back at
    t = 1 s: ρ = 0.09 − (k − c)². With ``home`` also within 0.3 of 0 (ρ_home = 0.09 − k²):
    while c = 1 no k satisfies both."""
    c = PiecewiseConstant((0.0, 0.5, 1.0), (0.0, 1.0, 0.0))
    m = Model("jump", mu=0.1, alpha=1.0, alpha_rho=2.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=0.0)
    m.dynamics(u)
    m.barrier("free", 10.0 - x[0] ** 2)
    m.rho("near_target", 0.09 - (k[0] - c.expr(m.t)) ** 2)
    if home:
        m.rho("near_home", 0.09 - k[0] ** 2)
    return m


def _run(model: Model, steps: int) -> list:
    flt = SafetyFilter(model, dt=0.01)
    records = []
    x = np.zeros(1)
    for i in range(steps):
        flt(x, [0.0], i * 0.01)
        records.append(flt.last)
        x = flt.predicted_state()
    return records


def test_a_jumping_target_is_followed_in_one_step_by_the_cuts() -> None:
    """The linear ρ row cannot see the jump (∂ρ/∂k = 0 at k = c); the step whose k⁺ is checked
    at t = 0.5 misses its exact one-step condition, and the cuts move k into the new window
    within that step: every sample stays in D_ρ, every step optimal."""
    records = _run(_jumping(), 150)
    assert all(r.status is StepStatus.OPTIMAL for r in records)
    assert records[49].rounds >= 1 and all(r.rounds == 0 for r in records[:49])
    assert abs(records[49].k_next[0] - 1.0) <= 0.3
    assert min(float(r.rho[0]) for r in records) >= -1e-9


def test_when_no_k_step_can_keep_rho_the_step_says_so_and_k_recovers() -> None:
    """While c = 1 no k keeps both ρ ≥ 0: the step at the jump is relaxed and says that no
    k-step keeps the parameter constraints; every sample outside the safe set is reported,
    none as optimal; after c returns, ρ climbs back toward 0 at least as fast as the class-K
    rate allows: ρ⁺ ≥ (1 − α_ρ·dt)·ρ − ε·dt, with the sample-exact tolerance ε = 1e-7 on the
    one-step condition (10 × DAQP's row accuracy) and dt = 0.01."""
    records = _run(_jumping(home=True), 200)
    jump = next(i for i, r in enumerate(records) if r.status is not StepStatus.OPTIMAL)
    assert jump == 49  # the step whose k⁺ is checked at t = 0.5, after the jump
    rec = records[jump]
    assert rec.safe and rec.status is StepStatus.RELAXED
    assert "guard: no k-step keeps the parameter constraints" in rec.error
    outside = [r for r in records if not r.safe]
    assert outside and all(r.status is not StepStatus.OPTIMAL for r in outside)
    after = [min(float(v) for v in r.rho) for r in records[101:]]
    assert all(b >= 0.98 * a - 1e-9 for a, b in itertools.pairwise(after))
    assert after[-1] > after[0]


def test_holding_k_is_kept_when_it_is_the_only_safe_step() -> None:
    """A time-invariant ρ: s = 0 (k held) always passes, so the guard never fails there."""
    flt = SafetyFilter(_curved(), dt=0.1, sample_exact=False)
    flt.reset([0.999])
    x = np.zeros(1)
    for i in range(30):
        flt(x, [1.0], i * 0.1)
        assert flt.last.status is StepStatus.OPTIMAL
        assert 1.0 - flt.last.k_next[0] ** 2 >= -flt.guard_tol
        x = flt.predicted_state()


def test_guard_margins_include_every_lmi() -> None:
    """λ_min of 2×2 LMIs is read in closed form, of larger ones by eigvalsh of R(k⁺)."""
    m = Model("ball", mu=0.2, alpha=5.0)
    x = m.state("x1", "x2", "x3")
    u = m.input("u1", "u2", "u3", lo=-1.0, hi=1.0)
    b = m.param("b", init=0.01)
    P = m.param_symmetric("P", 3, init=np.eye(3))
    m.dynamics(u)
    m.barrier("h", b - 0.5 * ca.mtimes(ca.mtimes(x.T, P), x))
    m.lmi("inside_ball", P - 2.0 * b * ca.DM.eye(3), gamma=5.0)
    m.lmi("small", ca.blockcat([[P[0, 0], 0.0], [0.0, 10.0 - P[1, 1]]]), gamma=5.0)
    flt = SafetyFilter(m, dt=0.01)
    traj = simulate(flt, np.zeros(3), 1.0, lambda t: np.array([1.0, 0.5, -0.5]))
    assert traj.safe.all() and set(traj.status[:-1]) == {"optimal"}
    lam = traj.reports[:-1, [flt.report_names.index(f"{n}.eig0") for n in ("inside_ball",
                                                                             "small")]]
    assert lam.min() >= -flt.guard_tol
