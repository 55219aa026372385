"""The adaptive-cruise example (paper §4.1) replayed with every backend at dt = 0.01 and 0.001.

Required: zero infeasible/relaxed steps; p ≤ d, 0 ≤ v ≤ 4 and
|u| ≤ 1 at every sample (to 1e-9); ρ_i ≥ 0 at every sample; h ≥ −1e-3 (dt = 0.01) and
≥ −1e-4 (dt = 0.001); and the end states of Fig. 3.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import STEP_SIZES, acc_run, backend_step_sizes, leader_positions

from pcbf_rt.jacobian import check_jacobians
from pcbf_rt.models import acc

LIMIT_TOL = 1e-9  # floating-point slack on the true safety limits
H_TOL = {0.01: 1e-3, 0.001: 1e-4}  # the allowed discretisation dip of h (O(dt²)·scale)


@pytest.mark.parametrize(("backend", "dt"), backend_step_sizes())
@pytest.mark.parametrize("scenario", sorted(acc.SCENARIOS))
def test_safety_along_every_sample(scenario: str, backend: str, dt: float) -> None:
    sc, traj = acc_run(scenario, backend, dt)
    steps = traj.status[:-1]
    assert steps.count("optimal") == len(steps), {s: steps.count(s) for s in set(steps)}
    assert np.all(traj.slack == 0.0)
    d = leader_positions(sc, traj)
    p, v = traj.x[:, 0], traj.x[:, 1]
    u = traj.u[:-1, 0]
    assert np.all(p <= d + LIMIT_TOL), float(np.max(p - d))
    assert np.all(v >= -LIMIT_TOL) and np.all(v <= 4.0 + LIMIT_TOL)
    assert np.all(np.abs(u) <= 1.0 + LIMIT_TOL)
    assert np.all(traj.rho >= 0.0), float(traj.rho.min())
    assert traj.h.min() >= -H_TOL[dt], float(traj.h.min())
    assert acc.violations(traj.t, traj.x, traj.u, sc.leader) == {
        "p<=d": 0, "v>=0": 0, "v<=vmax": 0, "|u|<=umax": 0}


@pytest.mark.parametrize(("backend", "dt"), backend_step_sizes())
def test_end_states_match_fig3(backend: str, dt: float) -> None:
    # (a) stopped leader at 20: ends stopped with 0 ≤ 20 − p ≤ 0.05
    sc, traj = acc_run("stopped_leader", backend, dt)
    p, v = traj.x[-1]
    assert v < 0.01 and 0.0 <= 20.0 - p <= 0.05
    # (b) leader at 2 + 2t: speed converges to 2 with a positive gap
    sc, traj = acc_run("constant_speed_leader", backend, dt)
    p, v = traj.x[-1]
    assert abs(v - 2.0) < 0.05 and sc.leader.value(traj.t[-1]) - p > 0.0
    # (c) sudden stop at 10: comes to a stop before 10 with a gap of at most 0.05
    sc, traj = acc_run("sudden_stop", backend, dt)
    p, v = traj.x[-1]
    assert v < 0.01 and 0.0 <= 10.0 - p <= 0.05


def test_minimal_intervention() -> None:
    """Whenever (u_ref, k̇ = 0) satisfies every row, the filter returns u_ref unchanged."""
    from pcbf_rt import SafetyFilter

    sc = acc.SCENARIOS["stopped_leader"]
    flt = SafetyFilter(acc.make_model(sc.leader), dt=0.01)
    x = np.array(sc.x0)
    passthrough = 0
    for i in range(1500):
        t = i * 0.01
        u = flt(x, [1.0], t)
        qp = flt.qp
        Az = qp.A @ np.array([1.0, 0.0, 0.0])
        if np.all(Az >= qp.lo) and np.all(Az <= qp.hi):
            passthrough += 1
            assert abs(u[0] - 1.0) <= 1e-12  # one rounding of the KKT solve
        x = flt.predicted_state()
    assert passthrough >= 30  # the first 0.34 s of Fig. 3(a) accelerate at u = 1


@pytest.mark.parametrize("scenario", sorted(acc.SCENARIOS))
def test_derived_derivatives_of_the_acc_example(scenario: str) -> None:
    problem = acc.make_model(acc.SCENARIOS[scenario].leader)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform([0.0, 0.0], [20.0, 4.0])
        k = rng.uniform([-1.0, 0.0], [20.0, 4.0])
        t = float(rng.uniform(0.0, 15.0))
        for check in check_jacobians(problem, x, k, t):
            assert check.ok, check


def test_sampled_data_rows_are_sufficient_for_the_exact_step() -> None:
    """Each row is a sufficient condition for φ⁺ ≥ φ − dt·α(φ) of its function (module doc).

    Random feasible (x, k, z) pairs: any z satisfying the model's rows must give an exact
    one-step change (double integrator under held u, the model's retraction for k) that meets
    the discrete decrease condition of h0 − ½v·dt, h2, v, ρ1, ρ2, ρ3.
    """
    from pcbf_rt import SafetyFilter

    rng = np.random.default_rng(1)
    sc = acc.SCENARIOS["sudden_stop"]
    flt = SafetyFilter(acc.make_model(sc.leader), dt=0.01)
    dt, g, gr = 0.01, 5.0, 1.0
    checked = 0
    for _ in range(12000):
        x = rng.uniform([0.0, 0.0], [9.0, 3.0])
        k = rng.uniform([-1.0, 0.0], [9.0, 4.0])
        t = float(rng.uniform(0.0, 14.0))
        A, lo, hi = flt.rows_at(x, k, t)
        z = rng.uniform([-1.0, -2.0, -2.0], [1.0, 2.0, 2.0])
        Az = A @ z
        if np.any(Az < lo) or np.any(Az > hi) or abs(z[0]) > 1.0:
            continue
        checked += 1
        u, a, b = z
        p1, v1 = x[0] + x[1] * dt + 0.5 * u * dt**2, x[1] + u * dt
        kn = np.array([k[0] + dt * a - 0.5 * (dt * b) ** 2, k[1] + dt * b])  # the retraction
        h0 = lambda x, k: (k[0] - x[0]) + 0.5 * (k[1] ** 2 - x[1] ** 2) - 0.5 * x[1] * dt  # noqa: E731
        pairs = [
            (h0(x, k), h0((p1, v1), kn), g),
            (x[0] - k[0], p1 - kn[0], g),
            (sc.leader.value(t) - k[0] - 0.5 * k[1] ** 2,
             sc.leader.value(t + dt) - kn[0] - 0.5 * kn[1] ** 2, gr),
            (k[1], kn[1], gr),
            (4.0 - k[1], 4.0 - kn[1], gr),
        ]
        for now, nxt, gain in pairs:
            assert nxt >= now - dt * gain * now - 1e-12
        assert v1 >= -1e-12
    assert checked > 500


@pytest.mark.parametrize("dt", STEP_SIZES)
@pytest.mark.parametrize("scenario", sorted(acc.SCENARIOS))
def test_the_causal_form_keeps_every_limit_without_knowing_the_future(scenario: str,
                                                                      dt: float) -> None:
    """The causal cruise measures w = (d, ḋ) and assumes only ḋ ≥ 0: every limit holds at
    every sample of the paper's scenarios; against a leader at constant speed it follows
    ḋ/γ_ρ = 2 m further back (the look-ahead form counts on the leader's next position)."""
    from pcbf_rt import SafetyFilter, simulate

    sc = acc.SCENARIOS[scenario]
    flt = SafetyFilter(acc.make_model(None), dt=dt)
    traj = simulate(flt, sc.x0, sc.horizon, lambda t: 1.0,
                    measured=lambda t: acc.measured(sc.leader, t))
    assert set(traj.status[:-1]) == {"optimal"} and traj.safe.all()
    assert acc.violations(traj.t, traj.x, traj.u, sc.leader) == {
        "p<=d": 0, "v>=0": 0, "v<=vmax": 0, "|u|<=umax": 0}
    assert traj.rho.min() >= 0.0 and traj.h.min() >= 0.0
    _, ahead = acc_run(scenario, "daqp", dt)
    gap, gap_ahead = (sc.leader.value(sc.horizon) - tr.x[-1, 0] for tr in (traj, ahead))
    if scenario == "constant_speed_leader":
        assert gap - gap_ahead == pytest.approx(2.0, abs=0.01)
    else:  # both stop behind the leader, the causal one within a few mm of the look-ahead
        assert 0.0 <= gap - gap_ahead <= 0.005


def test_a_leader_that_turns_non_finite_is_named() -> None:
    """A leader position that is NaN from t = 0.5 s: the step raises ModelError naming ρ1's
    row (not an internal block), with k unchanged."""
    import casadi as ca

    from pcbf_rt import ModelError, SafetyFilter
    from pcbf_rt.signals import Constant

    class Broken(Constant):
        def expr(self, t):
            return 20.0 + ca.if_else(t > 0.505, math.nan, 0.0)

    flt = SafetyFilter(acc.make_model(Broken(20.0)), dt=0.01)
    x = np.zeros(2)
    for i in range(50):
        flt(x, [1.0], i * 0.01)
        x = flt.predicted_state()
    k = flt.k
    with pytest.raises(ModelError, match=r"^rho1: row not finite") as err:
        flt(x, [1.0], 0.51)
    assert err.value.constraint == "rho1" and np.array_equal(flt.k, k)
