"""The fallback of a failed step (pcbf_rt/fallback.py): the hold input and the slack policy.

Hold: k̇ = 0 and u* = argmax_{u∈U} min_j (a_j·u − lo_j) over the imposed barrier rows; the
reported slack is max(0, −τ*). Example: ẋ = f + u with f = (2, 1.5), u ∈ [−1, 1]², pieces
h₁ = 1 − x₀ and h₂ = 1 − x₁ (α = 1), at h = (½, 0.2): rows −u₀ ≥ 2 − h₁ and −u₁ ≥ 1.5 − h₂,
both out of reach of U. τ₁ ≤ h₁ − 1 = −½ and τ₂ ≤ h₂ − ½ = −0.3, so τ* = −½ with u₀* = −1
(u₁* is any value keeping τ₂ ≥ −½). Tolerance 1e-7 on u and slack: HiGHS's LP tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import InputPolytope, Problem, SafetyFilter, SmoothPiece, StepStatus
from pcbf_rt.constraints.param import ScalarParamConstraint

TOL = 1e-7


def _piece(name: str, i: int, margin: float = np.inf) -> SmoothPiece:
    grad = np.zeros(2)
    grad[i] = -1.0
    return SmoothPiece(name, lambda x, k, t: 1.0 - x[i], lambda x, k, t: grad,
                       lambda x, k, t: np.zeros(1), activity_margin=margin)


def _drifting(policy: str, margin: float = np.inf) -> SafetyFilter:
    p = Problem(f=lambda x: np.array([2.0, 1.5]), g=lambda x: np.eye(2), n_x=2,
                inputs=InputPolytope.box([-1.0, -1.0], [1.0, 1.0]), params=1,
                barrier=[_piece("h1", 0), _piece("h2", 1, margin)])
    return SafetyFilter(p, dt=0.01, infeasible=policy, sample_exact=False)


def test_hold_maximises_the_worst_barrier_rate() -> None:
    flt = _drifting("hold")
    u = flt([0.5, 0.8], [0.0, 0.0], 0.0)
    r = flt.last
    assert r.status is StepStatus.HOLD and r.kdot.tolist() == [0.0]
    assert abs(u[0] + 1.0) <= TOL and abs(r.slack - 0.5) <= TOL
    assert -u[1] - (1.5 - 0.2) >= -0.5 - TOL  # the second row is no worse than τ*
    assert r.k_next.tolist() == r.k.tolist()


def test_hold_leaves_out_pieces_that_are_not_imposed() -> None:
    """h₂ = 0.9 is 0.4 above h₁ = ½; with δ₂ = 0.1 only h₁'s row counts: still τ* = −½."""
    flt = _drifting("hold", margin=0.1)
    u = flt([0.5, 0.1], [0.0, 0.0], 0.0)
    assert flt.last.imposed.tolist() == [True, False]
    assert flt.last.status is StepStatus.HOLD and abs(u[0] + 1.0) <= TOL
    assert abs(flt.last.slack - 0.5) <= TOL


def test_slack_relaxes_the_rows_it_cannot_meet() -> None:
    flt = _drifting("slack")
    u = flt([0.5, 0.8], [0.0, 0.0], 0.0)
    r = flt.last
    assert r.status is StepStatus.RELAXED
    assert np.abs(u - [-1.0, -1.0]).max() <= 1e-6  # both rows pushed as far as U allows
    assert r.slack > 0.5


def _squeezed() -> SafetyFilter:
    """ρ₁ = k − t (floor rising at 1), ρ₂ = 0.4 − t − k (ceiling falling at 1): at k = 0.2,
    t = 0 the rows k̇ ≥ 1 − 0.2 and k̇ ≤ 0.2 − 1 exclude each other, while h = 1 − x is fine."""
    floor = ScalarParamConstraint("floor", lambda k, t: k[0] - t, lambda k, t: np.array([1.0]),
                                  lambda k, t: -1.0)
    ceiling = ScalarParamConstraint("ceiling", lambda k, t: 0.4 - t - k[0],
                                    lambda k, t: np.array([-1.0]), lambda k, t: -1.0)
    piece = SmoothPiece("h", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.array([-1.0]),
                        lambda x, k, t: np.zeros(1))
    p = Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece],
                rho=[floor, ceiling], k0=[0.2])
    return SafetyFilter(p, dt=0.01, infeasible="hold", sample_exact=False)


def test_hold_is_feasible_inside_the_safe_set() -> None:
    """Proposition 1: with x ∈ D_h the held step meets the barrier row: slack 0."""
    flt = _squeezed()
    u = flt([0.0], [0.5], 0.0)
    r = flt.last
    assert r.status is StepStatus.HOLD and r.safe
    assert r.kdot.tolist() == [0.0] and r.slack == pytest.approx(0.0, abs=TOL)
    assert abs(u[0] + 1.0) <= TOL  # the input maximising ḣ = −u
