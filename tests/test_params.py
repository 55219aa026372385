"""Parameter spaces (pcbf_rt/params.py): Euclidean, and a user's own manifold in a Problem.

The user space is the unit circle S¹ ⊂ R² with tangent coordinate θ and the exact retraction
``retract(k, dθ) = rotation(dθ)·k``. The anchor of a leash rides a circle of radius 2 at 2k;
the filter must move k only through that retraction, so ‖k‖ = 1 holds at every sample to
rounding (1e-12: a few hundred rotations by cos/sin, each within a couple of ulps of
orthogonal), and h ≥ 0 holds at every sample to 1e-9 (the one-step check keeps h; the bound
only absorbs the solver's row accuracy times dt).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import (
    Euclidean,
    InputPolytope,
    Problem,
    ProblemError,
    SafetyFilter,
    SmoothPiece,
    simulate,
)
from pcbf_rt.params import ParameterSpace

RADIUS, LEASH = 2.0, 0.5


class Circle:
    """S¹ as unit vectors k ∈ R², k̇ the angular rate."""

    dim = 2
    tangent_dim = 1

    def __init__(self) -> None:
        self.calls = 0

    def retract(self, k: np.ndarray, dk: np.ndarray, out: np.ndarray) -> None:
        self.calls += 1
        c, s = math.cos(dk[0]), math.sin(dk[0])
        out[0] = c * k[0] - s * k[1]
        out[1] = s * k[0] + c * k[1]


def leash_problem(space: Circle) -> Problem:
    """ẋ = u, h = L² − ‖x − 2k‖²; ∂h/∂θ = 4(x − 2k)·(−k₁, k₀) (d(2k)/dθ = 2(−k₁, k₀))."""

    def value(x, k, t):
        d = x - RADIUS * k
        return LEASH**2 - d @ d

    def grad_x(x, k, t):
        return -2.0 * (x - RADIUS * k)

    def grad_k(x, k, t):
        return np.array([2.0 * RADIUS * (x - RADIUS * k) @ np.array([-k[1], k[0]])])

    return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box([-1.0, -1.0], [1.0, 1.0]), params=space,
                   barrier=[SmoothPiece("leash", value, grad_x, grad_k)], mu=0.1, alpha=2.0,
                   k0=[1.0, 0.0])


def test_a_user_manifold_keeps_k_on_it_and_h_nonnegative() -> None:
    space = Circle()
    assert isinstance(space, ParameterSpace)
    flt = SafetyFilter(leash_problem(space), dt=0.01)
    traj = simulate(flt, [RADIUS, 0.0], 4.0, lambda t: np.array([0.0, 1.0]))
    norms = np.hypot(traj.k[:, 0], traj.k[:, 1])
    assert np.abs(norms - 1.0).max() <= 1e-12
    assert traj.h.min() >= -1e-9 and traj.safe.all()
    assert set(traj.status[:-1]) == {"optimal"}
    # the anchor had to turn to follow the robot: more than 60° around the circle
    assert math.atan2(traj.k[-1, 1], traj.k[-1, 0]) > math.radians(60.0)
    assert space.calls >= len(traj.t) - 1  # every k-step went through the user's retraction


def test_the_recorded_step_is_the_users_retraction() -> None:
    space = Circle()
    flt = SafetyFilter(leash_problem(space), dt=0.01)
    flt([RADIUS, 0.3], [0.0, 1.0], 0.0)
    rec = flt.last
    assert rec.kdot.shape == (1,) and rec.k.shape == (2,)
    expect = np.empty(2)
    space.retract(rec.k, rec.guard_scale * 0.01 * rec.kdot, expect)
    assert rec.kdot[0] != 0.0  # the anchor moves on this step
    assert rec.k_next.tolist() == expect.tolist() == flt.k.tolist()


def test_a_space_without_the_protocol_is_rejected() -> None:
    class NoRetract:
        dim = 2
        tangent_dim = 1

    with pytest.raises(ProblemError, match="ParameterSpace"):
        Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(-1.0, 1.0), params=NoRetract(),
                barrier=[SmoothPiece("h", lambda x, k, t: 1.0, lambda x, k, t: np.zeros(1),
                                     lambda x, k, t: np.zeros(1))])


@pytest.mark.parametrize("dim", [0, -1, 2.0, "3"])
def test_euclidean_dim_must_be_a_positive_integer(dim) -> None:
    with pytest.raises(ProblemError, match=f"got {dim!r}"):
        Euclidean(dim)


def test_euclidean_float_path_matches_the_array_path() -> None:
    space = Euclidean(3)
    k, dk = [0.1, 0.2, -0.3], [0.7, -1e-17, 0.3]
    out = np.empty(3)
    space.retract(np.array(k), np.array(dk), out)
    assert space.retract_floats(k, dk) == out.tolist()
    assert repr(space) == "Euclidean(3)"
    with pytest.raises(ValueError):
        space.retract_floats(k, dk[:2])
