"""The callable front end's evaluator (pcbf_rt/callables.py) against the symbolic one.

A pendulum θ̇ = ω, ω̇ = −sin θ + u, |u| ≤ 2, with h = k − θ² − 0.3ω² (k ≤ 1 by ρ = 1 − k)
written twice: as Python callables with hand derivatives and as a CasADi Model. The symbolic
front end sees that the ρ row (affine in k, Euclidean k) is exact and leaves it unchecked;
declared the same way (``sample_exact=False``) the callable problem must give the same closed
loop bit for bit. Checked, the ρ row carries the one-step margin ε = 1e-7 and the loops may
part by at most that order (bound 1e-6). The prediction x̂⁺ must be the RK4 step of f + g·u
under held u, written independently here (1e-15: the same operations).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from pcbf_rt import (
    InputPolytope,
    Model,
    Problem,
    SafetyFilter,
    SmoothPiece,
    simulate,
)
from pcbf_rt.constraints.param import ScalarParamConstraint

DT = 0.01


def _f(x):
    return np.array([x[1], -math.sin(x[0])])


def _g(x):
    return np.array([[0.0], [1.0]])


def _callable(check_rho: bool = False) -> Problem:
    piece = SmoothPiece("cap", lambda x, k, t: k[0] - x[0] ** 2 - 0.3 * x[1] ** 2,
                        lambda x, k, t: np.array([-2.0 * x[0], -0.6 * x[1]]),
                        lambda x, k, t: np.array([1.0]))
    rho = ScalarParamConstraint("k_max", lambda k, t: 1.0 - k[0], lambda k, t: np.array([-1.0]),
                                sample_exact=check_rho)
    return Problem(f=_f, g=_g, n_x=2, inputs=InputPolytope.box(-2.0, 2.0), params=1,
                   barrier=[piece], rho=[rho], mu=0.2, alpha=3.0, alpha_rho=1.0, k0=[0.3])


def _symbolic() -> Model:
    m = Model("pendulum", mu=0.2, alpha=3.0, alpha_rho=1.0)
    x = m.state("x0", "x1")
    u = m.input("u0", lo=-2.0, hi=2.0)
    k = m.param("k0", init=0.3)
    m.dynamics(ca.vertcat(x[1], -ca.sin(x[0]) + u[0]))
    m.barrier("cap", k[0] - x[0] ** 2 - 0.3 * x[1] ** 2)
    m.rho("k_max", 1.0 - k[0])
    return m


def _push(t: float) -> np.ndarray:
    return np.array([2.0 * math.cos(1.5 * t)])


def test_both_front_ends_give_the_same_closed_loop() -> None:
    a = simulate(SafetyFilter(_callable(), dt=DT), [0.1, 0.0], 2.0, _push)
    b = simulate(SafetyFilter(_symbolic(), dt=DT), [0.1, 0.0], 2.0, _push)
    assert a.x.tolist() == b.x.tolist() and a.k.tolist() == b.k.tolist()
    assert a.u[:-1].tolist() == b.u[:-1].tolist()
    c = simulate(SafetyFilter(_callable(check_rho=True), dt=DT), [0.1, 0.0], 2.0, _push)
    assert np.abs(c.x - b.x).max() <= 1e-6 and c.safe.all()
    assert a.h.min() >= -1e-9 and a.safe.all()
    assert np.abs(a.u[:-1, 0] - np.array([_push(t)[0] for t in a.t[:-1]])).max() > 0.1
    assert a.k[-1, 0] > 0.3  # the cap was raised towards ρ = 0


def test_the_prediction_is_the_rk4_step() -> None:
    flt = SafetyFilter(_callable(), dt=DT)
    x = np.array([0.2, -0.4])
    u = flt(x, [1.5], 0.0)

    def xdot(y):
        return _f(y) + _g(y) @ u

    k1 = xdot(x)
    k2 = xdot(x + 0.5 * DT * k1)
    k3 = xdot(x + 0.5 * DT * k2)
    k4 = xdot(x + DT * k3)
    expect = x + (DT / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    assert np.abs(flt.predicted_state() - expect).max() <= 1e-15


def test_values_at_a_point_leave_the_filter_untouched() -> None:
    flt = SafetyFilter(_callable(), dt=DT)
    flt([0.1, 0.0], [0.0], 0.0)
    k, last = flt.k, flt.last
    pieces, rho, margin = flt.values([0.5, 1.0], [0.9], 0.3)
    assert np.abs(pieces - [0.9 - 0.25 - 0.3]).max() <= 1e-15
    assert np.abs(rho - [1.0 - 0.9]).max() <= 1e-15
    assert margin == min(pieces.min(), rho.min())
    assert flt.k.tolist() == k.tolist() and flt.last is last
