"""Scalar parameter constraints (pcbf_rt/constraints/param.py): ∂ρ/∂t, margins, checks.

A rising floor: k must stay above c(t) = t/2, ρ = k − c(t), ∂ρ/∂t = −1/2, α_ρ(ρ) = ρ. The
row ∂ρ/∂k·k̇ ≥ −∂ρ/∂t − α_ρ(ρ) is k̇ ≥ 1/2 − ρ; from k = 0 at t = 0 the cheapest k̇ is 1/2
exactly, and in closed loop ρ stays 0 (k = t/2). The barrier (h = 10 − x², far from 0) never
binds, so u = u_ref. Tolerance 1e-9 on k̇ and u: DAQP's row accuracy is not reached on these
one-row problems; ρ ≥ −1e-12 in closed loop (rounding of k + dt·k̇ − c(t + dt) only).
"""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import (
    InputPolytope,
    ModelError,
    Problem,
    ProblemError,
    SafetyFilter,
    SmoothPiece,
    simulate,
)
from pcbf_rt.constraints.param import ParamConstraint, ScalarParamConstraint

DT = 0.01
RATE = 0.5


class Floor(ParamConstraint):
    """The same constraint as a subclass of the public base class."""

    name = "floor"

    def value(self, k, t):
        return float(k[0] - RATE * t)

    def grad_k(self, k, t):
        return np.array([1.0])

    def grad_t(self, k, t):
        return -RATE


def _floor(how: str, margin: float = 0.0) -> ParamConstraint:
    if how == "subclass":
        return Floor()
    return ScalarParamConstraint("floor", lambda k, t: k[0] - RATE * t,
                                 lambda k, t: np.array([1.0]),
                                 None if how == "no grad_t" else (lambda k, t: -RATE),
                                 sampled_margin=margin)


def _problem(rho: ParamConstraint) -> Problem:
    free = SmoothPiece("free", lambda x, k, t: 10.0 - x[0] ** 2,
                       lambda x, k, t: np.array([-2.0 * x[0]]), lambda x, k, t: np.zeros(1))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[free], rho=[rho],
                   mu=0.3, alpha_rho=1.0)


@pytest.mark.parametrize("how", ["callables", "subclass"])
def test_grad_t_enters_the_row(how: str) -> None:
    flt = SafetyFilter(_problem(_floor(how)), dt=DT, sample_exact=False)
    u = flt([0.0], [0.2], 0.0)
    assert abs(flt.last.kdot[0] - RATE) <= 1e-9 and abs(u[0] - 0.2) <= 1e-9
    blind = SafetyFilter(_problem(_floor("no grad_t")), dt=DT, sample_exact=False)
    blind([0.0], [0.2], 0.0)
    assert abs(blind.last.kdot[0]) <= 1e-9  # a floor at rest: k may stay


@pytest.mark.parametrize("how", ["callables", "subclass"])
def test_k_follows_a_rising_floor_in_closed_loop(how: str) -> None:
    flt = SafetyFilter(_problem(_floor(how)), dt=DT, sample_exact=False)
    traj = simulate(flt, [0.0], 3.0, lambda t: 0.2)
    assert traj.rho.min() >= -1e-12 and traj.safe.all()
    assert np.abs(traj.k[:, 0] - RATE * traj.t).max() <= 1e-9
    blind = SafetyFilter(_problem(_floor("no grad_t")), dt=DT, sample_exact=False)
    lost = simulate(blind, [0.0], 3.0, lambda t: 0.2)
    assert lost.rho.min() < -0.4 and not lost.safe.all()


def test_sampled_margin_is_added_per_step() -> None:
    """Row bound −∂ρ/∂t − α_ρ(ρ) + c·dt at ρ = 0: 0.5 + 2·0.01 (to rounding, 1e-15)."""
    flt = SafetyFilter(_problem(_floor("callables", margin=2.0)), dt=DT, sample_exact=False)
    flt([0.0], [0.2], 0.0)
    row = flt.qp.row_of("model").start + 1  # after the one barrier piece
    assert flt.qp.lo[row] == pytest.approx(RATE + 2.0 * DT, abs=1e-15)
    assert abs(flt.last.kdot[0] - (RATE + 2.0 * DT)) <= 1e-9


@pytest.mark.parametrize("margin", [-1e-3, float("nan"), float("inf")])
def test_a_bad_margin_names_the_constraint(margin: float) -> None:
    with pytest.raises(ProblemError, match="constraint 'floor': sampled_margin"):
        _floor("callables", margin=margin)


@pytest.mark.parametrize(("grad_k", "grad_t", "what"), [
    (lambda k, t: np.zeros(2), None, "grad_k"),
    (lambda k, t: np.array([1.0]), lambda k, t: float("nan"), "grad_t"),
])
def test_bad_callable_outputs_name_the_constraint(grad_k, grad_t, what: str) -> None:
    c = ScalarParamConstraint("floor", lambda k, t: k[0], grad_k, grad_t)
    flt = SafetyFilter(_problem(c), dt=DT)
    with pytest.raises(ModelError, match=f"floor.*{what}|{what}.*floor"):
        flt([0.0], [0.0], 0.0)
