"""Closed-form 2×2 symmetric eigen-decomposition (pcbf_rt/constraints/lmi_small.py).

Against LAPACK (numpy.linalg.eigh) on random and badly scaled matrices: eigenvalues to
1e-14·‖M‖ (a few ulps of the largest entry; both are backward stable), eigenvector residuals
‖Mξ − λξ‖ ≤ 1e-14·‖M‖, projectors to 1e-14; λ_min of lam_min2 equals eig2's bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt.constraints.lmi_small import eig2, lam_min2, proj2, sym_eig


def _matrices() -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(11)
    out = [tuple(float(v) for v in rng.normal(size=3) * 10.0 ** rng.integers(-3, 4))
           for _ in range(200)]
    out += [(1.0, 0.0, 1.0), (2.0, 1e-12, 2.0), (-3.0, 0.0, 5.0), (0.0, 1.0, 0.0)]
    return out


def test_eig2_matches_lapack() -> None:
    for a, b, d in _matrices():
        M = np.array([[a, b], [b, d]])
        scale = np.abs(M).max()
        lo, hi, c, s = eig2((a, b, d))
        assert np.abs(np.array([lo, hi]) - np.linalg.eigvalsh(M)).max() <= 1e-14 * scale
        for lam, xi in ((lo, np.array([-s, c])), (hi, np.array([c, s]))):
            assert abs(xi @ xi - 1.0) <= 1e-15
            assert np.abs(M @ xi - lam * xi).max() <= 1e-14 * scale
        assert lam_min2((a, b, d)) == lo


def test_proj2_gives_the_eigen_projectors() -> None:
    for a, b, d in _matrices():
        lo, hi, c, s = eig2((a, b, d))
        lo2, hi2, p, q = proj2(a, b, d)
        assert (lo2, hi2) == pytest.approx((lo, hi), abs=1e-14 * max(abs(a), abs(b), abs(d)))
        xmin, xmax = np.array([-s, c]), np.array([c, s])
        assert np.abs(np.outer(xmin, xmin).ravel() - [0.5 - p, -q, -q, 0.5 + p]).max() <= 1e-14
        assert np.abs(np.outer(xmax, xmax).ravel() - [0.5 + p, q, q, 0.5 - p]).max() <= 1e-14


def test_a_multiple_of_the_identity_keeps_eig2s_basis() -> None:
    assert proj2(2.0, 0.0, 2.0) == (2.0, 2.0, 0.5, 0.0)
    assert proj2(-0.0, 0.0, 0.0) == (0.0, 0.0, -0.5, 0.0)  # half = −0: θ = ±π/2
    _, _, c, s = eig2((-0.0, 0.0, 0.0))
    assert abs(abs(s) - 1.0) <= 1e-15 and abs(c) <= 1e-15


@pytest.mark.parametrize("r", [2, 3, 4])
def test_sym_eig_is_ascending_and_orthonormal(r: int) -> None:
    rng = np.random.default_rng(r)
    A = rng.normal(size=(r, r))
    M = A + A.T
    w, V = np.empty(r), np.empty((r, r))
    sym_eig(M, w, V)
    assert np.all(np.diff(w) >= 0.0)
    assert np.abs(V.T @ V - np.eye(r)).max() <= 1e-14
    assert np.abs(M @ V - V * w).max() <= 1e-13 * np.abs(M).max()
    assert np.abs(w - np.linalg.eigvalsh(M)).max() <= 1e-14 * np.abs(M).max() * r
