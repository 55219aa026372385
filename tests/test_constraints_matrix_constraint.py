"""Matrix constraints of the callable front end (pcbf_rt/constraints/matrix_constraint.py).

1×1, time-varying: R = [k − t/2] ⪰ 0 with ∂R/∂t = −½ and γ_R = 1. The LMI condition
Ṙ + γ_R R ⪰ 0 reads k̇ ≥ ½ − R, so from k = 0 at t = 0 the cheapest k̇ is ½ (hand, 1e-9:
DAQP's accuracy is not reached on this one-row QP), and in closed loop k = t/2. Without
∂R/∂t the floor is lost and those samples are reported, never as optimal.

2×2: R = [[k₀, k₁], [k₁, 1]] ⪰ 0 ⟺ k₀ ≥ k₁², with k₀ ≤ 1 by ρ: an anchor k₁ pulled along by
the robot (h = ¼ − (x − k₁)²) can reach at most 1, so x stays below 1.5; λ_min(R) ≥ −τ at every
sample (τ = the guard's tolerance).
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
    StepStatus,
    simulate,
)
from pcbf_rt.constraints.matrix_constraint import LmiConstraint
from pcbf_rt.constraints.param import ScalarParamConstraint


def _floor(with_grad_t: bool = True, value=None, grad_k=None) -> Problem:
    lmi = LmiConstraint("floor", 1, value or (lambda k, t: np.array([[k[0] - 0.5 * t]])),
                        grad_k or (lambda k, t: np.ones((1, 1, 1))),
                        (lambda k, t: np.array([[-0.5]])) if with_grad_t else None)
    piece = SmoothPiece("free", lambda x, k, t: 10.0 - x[0] ** 2,
                        lambda x, k, t: np.array([-2.0 * x[0]]), lambda x, k, t: np.zeros(1))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece],
                   lmis=[lmi], mu=0.3, gamma_R=1.0)


def test_grad_t_enters_the_lmi_condition() -> None:
    flt = SafetyFilter(_floor(), dt=0.01)
    u = flt([0.0], [0.2], 0.0)
    assert abs(flt.last.kdot[0] - 0.5) <= 1e-9 and abs(u[0] - 0.2) <= 1e-9
    assert flt.report_names[0] == "floor.eig0"
    flt.reset()
    traj = simulate(flt, [0.0], 2.0, lambda t: 0.2)
    assert np.abs(traj.k[:, 0] - 0.5 * traj.t).max() <= 1e-9
    assert traj.reports[:-1, 0].min() >= -flt.guard_tol and traj.safe.all()
    assert set(traj.status[:-1]) == {"optimal"}


def test_without_grad_t_the_floor_is_lost_and_reported() -> None:
    flt = SafetyFilter(_floor(with_grad_t=False), dt=0.01)
    traj = simulate(flt, [0.0], 2.0, lambda t: 0.2)
    lam = traj.k[:, 0] - 0.5 * traj.t
    assert lam.min() < -0.1 and not traj.safe.all()
    assert all(s != StepStatus.OPTIMAL.value for s, ok in zip(traj.status[:-1], traj.safe[:-1],
                                                              strict=True) if not ok)


def test_a_2x2_lmi_holds_at_every_sample() -> None:
    lmi = LmiConstraint("parab", 2, lambda k, t: np.array([[k[0], k[1]], [k[1], 1.0]]),
                        lambda k, t: np.array([[[1.0, 0.0], [0.0, 0.0]],
                                               [[0.0, 1.0], [1.0, 0.0]]]))
    piece = SmoothPiece("anchor", lambda x, k, t: 0.25 - (x[0] - k[1]) ** 2,
                        lambda x, k, t: np.array([-2.0 * (x[0] - k[1])]),
                        lambda x, k, t: np.array([0.0, 2.0 * (x[0] - k[1])]))
    cap = ScalarParamConstraint("k0_max", lambda k, t: 1.0 - k[0], lambda k, t: np.array([-1.0,
                                                                                        0.0]))
    p = Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(-1.0, 1.0), params=2, barrier=[piece], rho=[cap],
                lmis=[lmi], mu=0.3, gamma_R=2.0, k0=[0.5, 0.0])
    flt = SafetyFilter(p, dt=0.01)
    traj = simulate(flt, [0.0], 6.0, lambda t: 1.0)
    eig0 = traj.reports[:-1, flt.report_names.index("parab.eig0")]
    assert eig0.min() >= -flt.guard_tol and traj.safe.all()
    assert (traj.k[:, 0] - traj.k[:, 1] ** 2).min() >= -1e-6  # ⟺ det R ≥ 0 with R₁₁ = 1
    # k₁ ≤ √k₀ ≤ 1 and |x − k₁| ≤ ½: x approaches 1.5 (at the class-K rate) and never passes
    assert traj.k[:, 1].max() <= 1.0 + 1e-6 and 1.45 <= traj.x[-1, 0] <= 1.5 + 1e-6


def test_bad_lmis_name_themselves() -> None:
    with pytest.raises(ProblemError, match="LMI 'L': size must be a positive integer, got 0"):
        LmiConstraint("L", 0, lambda k, t: np.zeros((0, 0)), lambda k, t: np.zeros((1, 0, 0)))
    asym = SafetyFilter(_floor(value=lambda k, t: np.array([[1.0, 2.0], [0.0, 1.0]])), dt=0.01)
    with pytest.raises(ModelError, match="floor: value must return shape"):
        asym([0.0], [0.0], 0.0)
    wrong = SafetyFilter(_floor(grad_k=lambda k, t: np.ones((1, 2, 2))), dt=0.01)
    with pytest.raises(ModelError, match=r"floor: grad_k must return shape \(1, 1, 1\)"):
        wrong([0.0], [0.0], 0.0)


def test_a_non_symmetric_value_is_refused() -> None:
    lmi = LmiConstraint("S", 2, lambda k, t: np.array([[1.0, 0.5], [0.0, 1.0]]),
                        lambda k, t: np.zeros((1, 2, 2)))
    piece = SmoothPiece("free", lambda x, k, t: 10.0 - x[0] ** 2,
                        lambda x, k, t: np.array([-2.0 * x[0]]), lambda x, k, t: np.zeros(1))
    flt = SafetyFilter(Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                               inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece],
                               lmis=[lmi]), dt=0.01)
    with pytest.raises(ModelError, match=r"^S: value must be a symmetric matrix$"):
        flt([0.0], [0.0], 0.0)
