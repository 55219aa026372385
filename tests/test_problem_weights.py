"""Non-diagonal weights of the cost ‖u − u_ref‖²_W + μ‖k̇‖²_V (eq. 9) in a callable Problem.

ẋ = u ∈ [−5, 5]², k ∈ R², h = 1 + k₀ + k₁ − x₀ − x₁, α(h) = h: one row aᵀz ≥ b with
z = (u, k̇), a = (−1, −1, 1, 1), b = −h. Its minimiser is the H-metric projection of
z_ref = (u_ref, 0) onto the half-space (H = blockdiag(W, μV)),

    z = z_ref + H⁻¹a·max(0, b − aᵀz_ref)/(aᵀH⁻¹a),

checked against the exact reference solver too (tests/reference_qp.py). The one-step check is
off, so the row is exactly that (no ε·dt tolerance). Tolerance 1e-8: DAQP's row accuracy.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_qp import solve_reference

from pcbf_rt import InputPolytope, Problem, ProblemError, SafetyFilter, SmoothPiece

W = np.array([[2.0, 0.7], [0.7, 1.0]])
V = np.array([[1.0, -0.4], [-0.4, 0.5]])
MU = 0.3
A_ROW = np.array([-1.0, -1.0, 1.0, 1.0])


def _problem(W: np.ndarray | None, V: np.ndarray | None) -> Problem:
    piece = SmoothPiece("h", lambda x, k, t: 1.0 + k[0] + k[1] - x[0] - x[1],
                        lambda x, k, t: np.array([-1.0, -1.0]),
                        lambda x, k, t: np.array([1.0, 1.0]))
    return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box([-5.0, -5.0], [5.0, 5.0]), params=2,
                   barrier=[piece], mu=MU, W=W, V=V, alpha=1.0)


def _projection(W: np.ndarray, V: np.ndarray, u_ref: np.ndarray, h: float) -> np.ndarray:
    H = np.zeros((4, 4))
    H[:2, :2], H[2:, 2:] = W, MU * V
    z_ref = np.concatenate([u_ref, np.zeros(2)])
    Hia = np.linalg.solve(H, A_ROW)
    return z_ref + Hia * max(0.0, -h - A_ROW @ z_ref) / (A_ROW @ Hia)


def _step(W, V, u_ref) -> np.ndarray:
    flt = SafetyFilter(_problem(W, V), dt=0.01, sample_exact=False)
    flt([0.0, 0.0], u_ref, 0.0)
    return np.concatenate([flt.last.u, flt.last.kdot])


def test_without_an_active_row_u_is_u_ref() -> None:
    z = _step(W, V, [0.3, -0.2])  # aᵀz_ref = −0.1 ≥ −1
    assert np.abs(z - [0.3, -0.2, 0.0, 0.0]).max() <= 1e-8


def test_with_an_active_row_the_weighted_cost_is_minimised() -> None:
    u_ref = np.array([3.0, 1.0])  # aᵀz_ref = −4 < −1: the row binds
    z = _step(W, V, u_ref)
    expect = _projection(W, V, u_ref, 1.0)
    assert np.abs(expect[:2]).max() < 5.0  # the box stays inactive: the formula applies
    assert np.abs(z - expect).max() <= 1e-8
    # the exact minimiser of the same QP, written independently of the filter
    P = 2.0 * np.block([[W, np.zeros((2, 2))], [np.zeros((2, 2)), MU * V]])
    q = np.concatenate([-2.0 * W @ u_ref, np.zeros(2)])
    A = np.vstack([A_ROW, np.eye(4)[:2]])
    exact = solve_reference(P, q, A, np.array([-1.0, -5.0, -5.0]),
                            np.array([np.inf, 5.0, 5.0]))
    assert np.abs(z - exact).max() <= 1e-8
    # the off-diagonal terms matter: identity weights give another point, far beyond 1e-8
    plain = _step(None, None, u_ref)
    assert np.abs(plain - _projection(np.eye(2), np.eye(2), u_ref, 1.0)).max() <= 1e-8
    assert np.abs(plain - z).max() > 0.1


@pytest.mark.parametrize(("kw", "message"), [
    ({"W": [[1.0, 0.5], [0.4, 1.0]]}, "W must be symmetric positive definite"),
    ({"V": [[1.0, 2.0], [2.0, 1.0]]}, "V must be symmetric positive definite"),
])
def test_weights_must_be_spd(kw: dict, message: str) -> None:
    W_, V_ = kw.get("W"), kw.get("V")
    with pytest.raises(ProblemError, match=message):
        _problem(W_, V_)
