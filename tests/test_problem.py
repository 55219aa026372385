"""Problem validation, class-K functions, parameter spaces, the input polytope."""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import (
    Euclidean,
    InputError,
    InputPolytope,
    Linear,
    Problem,
    ProblemError,
    SafetyFilter,
    SmoothPiece,
)
from pcbf_rt.classk import as_class_k


def _piece(name: str = "h") -> SmoothPiece:
    return SmoothPiece(name, value=lambda x, k, t: 1.0 - x[0],
                       grad_x=lambda x, k, t: np.array([-1.0]),
                       grad_k=lambda x, k, t: np.zeros(1))


def _problem(**kw) -> Problem:
    base = dict(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[_piece()])
    base.update(kw)
    return Problem(**base)


@pytest.mark.parametrize(("kw", "message"), [
    ({"mu": 0.0}, "mu must be finite and > 0"),
    ({"mu": float("nan")}, "mu must be finite"),
    ({"W": [[-1.0]]}, "W must be symmetric positive definite"),
    ({"V": np.eye(2)}, r"V must have shape \(1, 1\)"),
    ({"alpha": -2.0}, "alpha: gain must be finite and > 0"),
    ({"alpha_rho": "fast"}, "alpha_rho: expected a positive gain or a callable"),
    ({"params": 0}, "dim must be a positive integer"),
    ({"barrier": []}, None),
    ({"barrier": [_piece("a"), _piece("a")]}, None),
    ({"state_names": ("a", "b")}, "state_names must have 1 entries"),
])
def test_invalid_problems_are_rejected(kw, message) -> None:
    if message is None:  # errors found when the filter compiles the barrier
        with pytest.raises(ProblemError, match="piece"):
            SafetyFilter(_problem(**kw), dt=0.01)
    else:
        with pytest.raises(ProblemError, match=message):
            _problem(**kw)


def test_bad_k0_names_the_argument() -> None:
    with pytest.raises(InputError, match="k0: must have shape"):
        _problem(k0=[1.0, 2.0])
    with pytest.raises(InputError, match="k0: must be finite"):
        _problem(k0=[np.inf])


def test_class_k_functions() -> None:
    assert as_class_k(5, "alpha") == Linear(5.0)
    cubic = as_class_k(lambda y: y**3, "alpha")
    assert cubic(2.0) == 8.0
    with pytest.raises(ProblemError):
        Linear(0.0)


def test_nonlinear_class_k_is_used_in_the_row() -> None:
    flt = SafetyFilter(_problem(alpha=lambda y: y**3), dt=0.01)
    flt([0.5], [0.0], 0.0)
    # barrier row: −u ≥ −α(h) = −0.5³
    row = flt.qp.row_of("model").start
    assert flt.qp.lo[row] == pytest.approx(-(0.5**3))


def test_input_polytope_forms() -> None:
    box = InputPolytope.box([-1.0, -2.0], [1.0, 3.0])
    assert box.n_u == 2 and box.bounds_of(1) == (-2.0, 3.0)
    poly = InputPolytope.polytope([[1.0, 1.0], [-1.0, 0.0], [2.0, 0.0]], [1.0, 0.5, 4.0])
    assert poly.bounds_of(0) == (-0.5, 2.0)
    with pytest.raises(ProblemError, match="lower"):
        InputPolytope.box(1.0, -1.0)
    with pytest.raises(ProblemError, match="rows"):
        InputPolytope.polytope([[1.0]], [1.0, 2.0])


def test_euclidean_retraction() -> None:
    space = Euclidean(3)
    out = np.empty(3)
    space.retract(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0]), out)
    assert out.tolist() == [1.5, 2.0, 2.0] and space.tangent_dim == 3
