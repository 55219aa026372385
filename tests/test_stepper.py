"""Fixed-step stepper: RK4 with zero-order hold, and the trajectory record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import ProblemError, SafetyFilter, simulate
from pcbf_rt.models import acc
from pcbf_rt.stepper import rk4_step


def test_rk4_is_exact_for_the_double_integrator_under_held_input() -> None:
    plant = lambda t, x, u: np.array([x[1], u[0]])  # noqa: E731
    x = rk4_step(plant, 0.0, np.array([1.0, 2.0]), np.array([-3.0]), 0.1)
    assert x == pytest.approx([1.0 + 0.2 - 0.5 * 3.0 * 0.01, 2.0 - 0.3], abs=1e-15)


def test_time_varying_plant_is_evaluated_inside_the_stages() -> None:
    plant = lambda t, x, u: np.array([math.cos(t)])  # noqa: E731
    x = rk4_step(plant, 0.0, np.array([0.0]), np.array([0.0]), 0.5)
    # RK4 on ẋ = cos t is Simpson's rule: error ≤ dt⁵/2880·max|cos⁗| = 1.09e-5 for dt = 0.5
    assert x[0] == pytest.approx(math.sin(0.5), abs=1.1e-5)


def test_trajectory_record() -> None:
    sc = acc.SCENARIOS["constant_speed_leader"]
    flt = SafetyFilter(acc.make_model(sc.leader), dt=0.05)
    traj = simulate(flt, sc.x0, 1.0, lambda t: 1.0)
    assert traj.steps == 20 and traj.t[-1] == pytest.approx(1.0)
    assert traj.x.shape == (21, 2) and traj.pieces.shape == (21, 3) and traj.rho.shape == (21, 3)
    assert np.isnan(traj.u[-1]).all() and not np.isnan(traj.u[:-1]).any()
    assert traj.status[-1] == "" and set(traj.status[:-1]) == {"optimal"}
    assert traj.piece_names == ("h0", "h1", "h2") and traj.rho_names == ("rho1", "rho2", "rho3")
    assert traj.state_names == ("p", "v") and traj.param_names == ("p0", "v0")
    # the last row's h and ρ are evaluated at the final state and parameter
    pieces, rho, _ = flt.values(traj.x[-1], traj.k[-1], 1.0)
    assert traj.h[-1] == pieces.min() and np.array_equal(traj.rho[-1], rho)
    assert traj.safe.all() and traj.rounds.sum() == 0
    assert np.array_equal(traj.k[-1], flt.k)
    with pytest.raises(ProblemError, match="horizon"):
        simulate(flt, sc.x0, -1.0, lambda t: 1.0)


def test_same_run_twice_is_bit_identical() -> None:
    sc = acc.SCENARIOS["sudden_stop"]
    runs = []
    for _ in range(2):
        flt = SafetyFilter(acc.make_model(sc.leader), dt=0.01)
        runs.append(simulate(flt, sc.x0, sc.horizon, lambda t: 1.0))
    a, b = runs
    for field in ("x", "k", "u", "pieces", "rho"):
        assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True)
