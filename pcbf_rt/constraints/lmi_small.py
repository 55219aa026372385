"""2×2 eigen-cuts on Python floats: the hot path of :class:`~pcbf_rt.constraints.lmi.LmiRows`.

Every LMI of the paper's §4.2 example is 2×2. For r = 2 the cut arithmetic of eq. (25) —
the eigen-decomposition of R, the cut coefficients ξᵀ(∂R/∂k_l)ξ and, for refinement, the
matrix M = Ṙ(k̇) + γ_R R — is a few dozen flops, and NumPy's per-call overhead (≈ 1 µs for each
of the ~10 small-array operations per LMI and step) dominated it. Here it is done on floats:
a symmetric 2×2 matrix is the triple (m11, m12, m22), the eigenvectors are those of
:func:`pcbf_rt.constraints.lmi.sym_eig` (ξ_min = (−s, c), ξ_max = (c, s) from the rotation
angle), and ξᵀMξ = m11·x² + 2·m12·x·y + m22·y². The results agree with the NumPy path to
rounding (tests/test_lmi.py compares them on random LMIs).
"""

from __future__ import annotations

import math

from pcbf_rt.constraints.base import FloatArray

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


def quad(m: Sym2, x: float, y: float) -> float:
    """ξᵀMξ for ξ = (x, y)."""
    return m[0] * x * x + 2.0 * m[1] * x * y + m[2] * y * y


class Small2:
    """One 2×2 LMI's data of the step as floats (filled from the block's NumPy buffers).

    Attributes:
        R: R(k, t).
        dR: ∂R/∂k_l for the tangent coordinates in ``cols``, in that order.
        dRt: ∂R/∂t (zeros when time-invariant).
        cols: Tangent coordinates l the LMI depends on.
    """

    __slots__ = ("R", "cols", "dR", "dRt")

    def __init__(self, cols: tuple[int, ...]) -> None:
        self.cols = cols
        self.R: Sym2 = (0.0, 0.0, 0.0)
        self.dR: list[Sym2] = [(0.0, 0.0, 0.0)] * len(cols)
        self.dRt: Sym2 = (0.0, 0.0, 0.0)

    def load(self, R: FloatArray, dR_flat: FloatArray, dRt: FloatArray | None) -> None:
        """Read R (2, 2), ∂R/∂k as dR_flat (n_kd, 4) and ∂R/∂t (2, 2) or None.

        The upper triangles are read; finiteness is checked on the results (the cuts).
        """
        (a, b), (_, d) = R.tolist()
        self.R = (a, b, d)
        rows = dR_flat.tolist()
        self.dR = [(rows[l][0], rows[l][1], rows[l][3]) for l in self.cols]
        if dRt is not None:
            (ta, tb), (_, td) = dRt.tolist()
            self.dRt = (ta, tb, td)

    def cut(self, x: float, y: float) -> list[float]:
        """Coefficients ξᵀ(∂R/∂k_l)ξ, l in ``cols``, for ξ = (x, y)."""
        xx, xy2, yy = x * x, 2.0 * x * y, y * y
        return [a * xx + b * xy2 + d * yy for a, b, d in self.dR]

    def rate(self, kdot: list[float], gamma: float, time_varying: bool) -> Sym2:
        """M = Σ_l (∂R/∂k_l) k̇_l + ∂R/∂t + γ_R R at the tangent vector ``kdot`` (all n_kd)."""
        a, b, d = self.R
        m11, m12, m22 = gamma * a, gamma * b, gamma * d
        for l, (da, db, dd) in zip(self.cols, self.dR, strict=True):
            v = kdot[l]
            m11 += da * v
            m12 += db * v
            m22 += dd * v
        if time_varying:
            m11 += self.dRt[0]
            m12 += self.dRt[1]
            m22 += self.dRt[2]
        return m11, m12, m22
