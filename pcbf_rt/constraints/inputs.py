"""The input polytope U = {u : A_u u ≤ b_u} (paper eq. 2) and its constant QP rows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pcbf_rt.constraints.base import BoolArray, FloatArray, Layout, RowBlock
from pcbf_rt.errors import ProblemError


@dataclass(frozen=True)
class InputPolytope:
    """Input set as two-sided rows ``lo ≤ A u ≤ hi`` (one-sided rows use ±inf).

    Attributes:
        A: Row matrix, shape (p, m).
        lo: Lower bounds, shape (p,).
        hi: Upper bounds, shape (p,).
    """

    A: FloatArray
    lo: FloatArray
    hi: FloatArray

    @classmethod
    def polytope(cls, A_u: Sequence[Sequence[float]] | FloatArray, b_u: Sequence[float]
                 | FloatArray) -> InputPolytope:
        """Build U = {u : A_u u ≤ b_u} (paper eq. 2).

        Args:
            A_u: Matrix, shape (p, m).
            b_u: Right-hand side, shape (p,).

        Returns:
            The polytope.
        """
        A = np.atleast_2d(np.asarray(A_u, dtype=np.float64))
        b = np.asarray(b_u, dtype=np.float64).reshape(-1)
        if b.shape[0] != A.shape[0]:
            raise ProblemError(f"input polytope: A_u has {A.shape[0]} rows but b_u {b.shape[0]}")
        return cls(A, np.full(b.shape, -math.inf), b)

    @classmethod
    def box(cls, lower: Sequence[float] | float, upper: Sequence[float] | float,
            m: int | None = None) -> InputPolytope:
        """Box shorthand ``lower ≤ u ≤ upper``, one two-sided row per input.

        Args:
            lower: Lower bounds, scalar or shape (m,).
            upper: Upper bounds, scalar or shape (m,).
            m: Input dimension, needed only when both bounds are scalars (default 1).

        Returns:
            The box as a polytope.
        """
        lo = np.atleast_1d(np.asarray(lower, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(upper, dtype=np.float64))
        size = max(lo.size, hi.size, m or 1)
        lo = np.broadcast_to(lo, (size,)).copy()
        hi = np.broadcast_to(hi, (size,)).copy()
        if np.any(lo > hi):
            raise ProblemError(f"input box: lower {lo.tolist()} exceeds upper {hi.tolist()}")
        return cls(np.eye(size), lo, hi)

    @property
    def n_u(self) -> int:
        """Input dimension m."""
        return int(self.A.shape[1])

    def bounds_of(self, i: int) -> tuple[float, float]:
        """Return the tightest box rows ``lo ≤ u_i ≤ hi`` declared for input ``i``.

        Args:
            i: Input index.

        Returns:
            (lo, hi) from rows that are multiples of the unit vector e_i; ±inf if none.
        """
        lo, hi = -math.inf, math.inf
        for row, a in enumerate(self.A):
            others = np.delete(a, i)
            if a[i] != 0 and not np.any(others):
                s = a[i]
                lo_r, hi_r = (self.lo[row] / s, self.hi[row] / s)
                if s < 0:
                    lo_r, hi_r = hi_r, lo_r
                lo, hi = max(lo, lo_r), min(hi, hi_r)
        return lo, hi


class InputRows(RowBlock):
    """Constant rows of the input polytope (written once at bind time)."""

    def __init__(self, polytope: InputPolytope) -> None:
        self.name = "inputs"
        self.polytope = polytope
        self.n_rows = polytope.A.shape[0]

    def pattern(self, layout: Layout) -> BoolArray:
        """Rows touch the u columns where A_u is nonzero."""
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        mask[:, : layout.n_u] = self.polytope.A != 0
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind and write the constant rows."""
        super().bind(A, lo, hi)
        m = self.polytope.n_u
        A[:, :m] = self.polytope.A
        lo[:] = self.polytope.lo
        hi[:] = self.polytope.hi
