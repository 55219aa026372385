"""Barrier pieces of the callable front end (pcbf_rt/constraints/barrier.py): ∂h/∂t, activity.

A moving wall: ẋ = u, h = c(t) − x with c(t) = 1 − t/2, α(h) = h. The row of eq. 9 with the
piece's ∂h/∂t = −1/2 is −u ≥ 1/2 − h, so from x = 0.5 at t = 0 (h = 0.5) a reference u = 1 is
cut to u = 0 exactly, and in closed loop h⁺ = h + dt·(ċ − u) = (1 − dt)·h: h_n = 0.5·0.99ⁿ.
Tolerances: 1e-9 on a single step's u (DAQP's row accuracy 1e-8 is not reached on these
one- and two-row QPs; 1e-9 still allows its rounding); closed-loop bounds are in the tests.

Activity: pieces h₁ = 1 − x₀ and h₂ = 3 − x₁ of h = min(h₁, h₂); h₂'s row (u₁ ≤ α·h₂) is
imposed only while h₂ ≤ min(h₁, h₂) + δ₂.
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

WALL_SPEED = -0.5
DT = 0.01


def _wall(t: float) -> float:
    return 1.0 + WALL_SPEED * t


def _wall_problem(with_grad_t: bool) -> Problem:
    piece = SmoothPiece("wall", lambda x, k, t: _wall(t) - x[0],
                        lambda x, k, t: np.array([-1.0]), lambda x, k, t: np.zeros(1),
                        (lambda x, k, t: WALL_SPEED) if with_grad_t else None)
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece], alpha=1.0)


@pytest.mark.parametrize("sample_exact", [True, False])
def test_grad_t_enters_the_row(sample_exact: bool) -> None:
    flt = SafetyFilter(_wall_problem(True), dt=DT, sample_exact=sample_exact)
    u = flt([0.5], [1.0], 0.0)
    assert abs(u[0] - 0.0) <= 1e-9  # u ≤ ċ + α·h = −0.5 + 0.5
    row = flt.qp.row_of("model").start
    assert flt.qp.lo[row] == pytest.approx(-WALL_SPEED - 0.5, abs=1e-15)
    # the same piece without ∂h/∂t (and no one-step check) sees a wall at rest: u = α·h
    blind = SafetyFilter(_wall_problem(False), dt=DT, sample_exact=False)
    assert abs(blind([0.5], [1.0], 0.0)[0] - 0.5) <= 1e-9


def test_a_moving_wall_is_kept_in_closed_loop() -> None:
    """h_n = 0.5·0.99ⁿ to 1e-12 (rounding) from the Euler rows alone; with the one-step check
    on, each row also carries its tolerance ε·dt (ε = 1e-7), so h sits above that sequence by
    at most ε/α = 1e-7."""
    for sample_exact, lo, hi in ((False, -1e-12, 1e-12), (True, 0.0, 1e-7 + 1e-12)):
        flt = SafetyFilter(_wall_problem(True), dt=DT, sample_exact=sample_exact)
        traj = simulate(flt, [0.5], 3.0, lambda t: 1.0)
        gap = traj.h - 0.5 * 0.99 ** np.arange(len(traj.t))
        assert lo <= gap.min() and gap.max() <= hi
        assert traj.safe.all() and traj.rounds.sum() == 0  # linear in (x, t): rows are exact
    # without ∂h/∂t the Euler rows lag the wall and the sample leaves the safe set ...
    blind = SafetyFilter(_wall_problem(False), dt=DT, sample_exact=False)
    lost = simulate(blind, [0.5], 3.0, lambda t: 1.0)
    assert lost.h.min() < -0.4 and not lost.safe.all()
    # ... unless the one-step check, which evaluates h at t + dt, tightens the row
    checked = SafetyFilter(_wall_problem(False), dt=DT)
    kept = simulate(checked, [0.5], 3.0, lambda t: 1.0)
    assert kept.h.min() >= -1e-9 and kept.rounds.sum() > 0


def _two_pieces(delta: float) -> Problem:
    low = SmoothPiece("low", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.array([-1.0, 0.0]),
                      lambda x, k, t: np.zeros(1))
    high = SmoothPiece("high", lambda x, k, t: 3.0 - x[1],
                       lambda x, k, t: np.array([0.0, -1.0]), lambda x, k, t: np.zeros(1),
                       activity_margin=delta)
    return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box([-5.0, -5.0], [5.0, 5.0]), params=1,
                   barrier=[low, high], alpha=1.0)


@pytest.mark.parametrize(("delta", "imposed"), [(1.0, False), (1.999, False), (2.0, True),
                                                (np.inf, True)])
def test_a_piece_is_imposed_only_within_its_activity_margin(delta: float,
                                                            imposed: bool) -> None:
    flt = SafetyFilter(_two_pieces(delta), dt=DT)
    u = flt([0.0, 0.0], [0.0, 5.0], 0.0)  # h₁ = 1, h₂ = 3: h₂ is 2 above the minimum
    rec = flt.last
    assert rec.pieces.tolist() == [1.0, 3.0] and rec.h == 1.0
    assert rec.imposed.tolist() == [True, imposed]
    row = flt.qp.row_of("model").start + 1
    if imposed:
        assert flt.qp.lo[row] == -3.0 and abs(u[1] - 3.0) <= 1e-9  # u₁ ≤ α·h₂
    else:
        assert flt.qp.lo[row] == -np.inf and abs(u[1] - 5.0) <= 1e-9  # u_ref passes


def test_a_piece_becomes_imposed_as_it_nears_the_minimum() -> None:
    """With δ₂ = 1 the piece joins once x₁ ≥ 1, and then keeps h₂ ≥ 0 (to 1e-9, as above)."""
    flt = SafetyFilter(_two_pieces(1.0), dt=DT)
    x = np.zeros(2)
    flags = []
    for i in range(150):
        flt(x, [0.0, 5.0], i * DT)
        rec = flt.last
        h1, h2 = rec.pieces.tolist()
        assert bool(rec.imposed[1]) == (h2 <= min(h1, h2) + 1.0)
        assert h2 >= -1e-9
        flags.append(bool(rec.imposed[1]))
        x = flt.predicted_state()
    assert not flags[0] and flags[-1]


@pytest.mark.parametrize(("kw", "message"), [
    ({"activity_margin": -0.1}, "activity_margin must be ≥ 0"),
    ({"activity_margin": float("nan")}, "activity_margin must be ≥ 0"),
    ({"sampled_margin": -1.0}, "sampled_margin must be finite and ≥ 0"),
    ({"sampled_margin": float("inf")}, "sampled_margin must be finite and ≥ 0"),
])
def test_bad_margins_name_the_piece(kw: dict, message: str) -> None:
    with pytest.raises(ProblemError, match=f"piece 'p': {message}"):
        SmoothPiece("p", lambda x, k, t: 1.0, lambda x, k, t: np.zeros(1),
                    lambda x, k, t: np.zeros(1), **kw)


def test_a_wrong_gradient_shape_names_the_piece() -> None:
    piece = SmoothPiece("wall", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.zeros(2),
                        lambda x, k, t: np.zeros(1))
    flt = SafetyFilter(Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                               inputs=InputPolytope.box(-1.0, 1.0), params=1,
                               barrier=[piece]), dt=DT)
    with pytest.raises(ModelError, match="wall"):
        flt([0.0], [0.0], 0.0)
