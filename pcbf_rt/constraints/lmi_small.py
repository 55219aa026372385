"""Closed-form 2×2 symmetric eigen-decomposition on Python floats (for LMI eigen-cuts).

Every LMI of the paper's §4.2 example is 2×2; ``numpy.linalg.eigh`` costs several µs per call
there, the rotation angle a fraction of one. A symmetric 2×2 matrix is the triple
(m11, m12, m22); the eigenvectors are those of :func:`pcbf_rt.constraints.lmi.sym_eig`
(ξ_min = (−s, c), ξ_max = (c, s)). :class:`~pcbf_rt.constraints.lmi.LmiRows` uses it for R and
for M = Ṙ(k̇) + γ_R R; tests/test_lmi.py compares the rows with the ``eigh`` path.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Sym2 = tuple[float, float, float]
"""A symmetric 2×2 matrix as (m11, m12, m22)."""


def eig2(m: Sym2) -> tuple[float, float, float, float]:
    """Eigen-decomposition of a symmetric 2×2 matrix in closed form.

    Args:
        m: The matrix as (m11, m12, m22).

    Returns:
        (λ_min, λ_max, c, s) with unit eigenvectors ξ_min = (−s, c) and ξ_max = (c, s).
    """
    a, b, d = m
    mean, half = 0.5 * (a + d), 0.5 * (a - d)
    rad = math.hypot(half, b)
    theta = 0.5 * math.atan2(b, half)
    return mean - rad, mean + rad, math.cos(theta), math.sin(theta)


def lam_min2(m: Sym2) -> float:
    """λ_min of a symmetric 2×2 matrix (m11, m12, m22): :func:`eig2`'s first value, no angle."""
    a, b, d = m
    return 0.5 * (a + d) - math.hypot(0.5 * (a - d), b)


def proj2(m11: float, m12: float, m22: float) -> tuple[float, float, float, float]:
    """Eigenvalues and eigen-projectors of a symmetric 2×2 matrix, without the angle.

    With the eigenvectors of :func:`eig2`, vec(ξ_min ξ_minᵀ) = (½ − p, −q, −q, ½ + p) and
    vec(ξ_max ξ_maxᵀ) = (½ + p, q, q, ½ − p), where (p, q) = (m11 − m22, 2·m12) / (4·rad) =
    (cos 2θ, sin 2θ)/2 (the projector (M − λ_min I)/(λ_max − λ_min) written out). A multiple
    of I (rad = 0) gets eig2's basis: θ = ½·atan2(±0, half) is 0 for half = +0 and ±π/2 for
    half = −0 (e.g. m11 = −0.0, m22 = 0.0), i.e. p = ±½ by the sign of half.

    Returns:
        (λ_min, λ_max, p, q).
    """
    mean, half = 0.5 * (m11 + m22), 0.5 * (m11 - m22)
    rad = math.hypot(half, m12)
    if rad > 0.0:
        return mean - rad, mean + rad, 0.5 * (half / rad), 0.5 * (m12 / rad)
    return mean, mean, math.copysign(0.5, half), 0.0


def sym_eig(M: NDArray[np.float64], w: NDArray[np.float64], V: NDArray[np.float64]) -> None:
    """Ascending eigenvalues ``w`` and orthonormal eigenvectors ``V`` (columns) of symmetric M.

    2×2 matrices use the closed form of :func:`eig2` (exact to rounding, ~20× cheaper than
    LAPACK through NumPy); larger ones ``numpy.linalg.eigh`` (which reads the lower triangle).

    Args:
        M: Symmetric matrix, shape (r, r).
        w: Output eigenvalues, shape (r,).
        V: Output eigenvectors, shape (r, r).
    """
    if M.shape[0] == 2:
        w[0], w[1], c, s = eig2((float(M[0, 0]), float(M[0, 1]), float(M[1, 1])))
        V[0, 0], V[1, 0] = -s, c
        V[0, 1], V[1, 1] = c, s
        return
    lam, vec = np.linalg.eigh(M)
    w[:] = lam
    V[:] = vec
