"""Barrier pieces h_j(x, k, t) of the callable front end (paper eq. 4, 9, 12; design §3).

A piece gives its value and Jacobians as Python callables; the callable evaluator
(:mod:`pcbf_rt.callables`) writes its row of eq. 9,

    ∂h_j/∂x·g(x)·u + ∂h_j/∂k·k̇ ≥ −∂h_j/∂x·f(x) − ∂h_j/∂t − α(h_j) + c_j·dt + s_j,

with c_j ≥ 0 an optional user margin and s_j the sample-exact margin the filter measures
(docs/sampled.md). h = min_j h_j; a piece is imposed while h_j ≤ min_i h_i + δ_j.
Models that need rows of their own (a better discretisation) use the symbolic front end
(:class:`pcbf_rt.symbolic.Row`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from pcbf_rt.constraints._checks import call_array, call_scalar
from pcbf_rt.constraints.base import INF, FloatArray
from pcbf_rt.errors import ProblemError


class BarrierPiece(ABC):
    """One smooth piece h_j(x, k, t) of a (min-composite) PCBF.

    Attributes:
        name: Unique name used in records, errors and CSV columns.
        activity_margin: Impose the piece when h_j ≤ min_i h_i + margin; ``inf`` = always.
        sampled_margin: Constant margin c_j in [1/s²] (c_j·dt is added to the row).
        sample_exact: Check the exact one-step condition and tighten the row (design §5).
    """

    name: str
    activity_margin: float = INF
    sampled_margin: float = 0.0
    sample_exact: bool = True

    @abstractmethod
    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h_j(x, k, t)."""

    @abstractmethod
    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h_j/∂x, shape (n,)."""

    @abstractmethod
    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h_j/∂k, shape (n_kd,) (tangent coordinates)."""

    def grad_t(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return ∂h_j/∂t in [1/s]; zero for time-invariant pieces."""
        return 0.0

class SmoothPiece(BarrierPiece):
    """A barrier piece defined by user callables (value and Jacobians).

    All callables take ``(x, k, t)`` with x of shape (n,), k of shape (n_k,) and t in [s].
    Their outputs are checked for shape and finiteness; a failure raises
    :class:`~pcbf_rt.errors.ModelError` naming the piece.
    """

    def __init__(
        self,
        name: str,
        value: Callable[[FloatArray, FloatArray, float], Any],
        grad_x: Callable[[FloatArray, FloatArray, float], Any],
        grad_k: Callable[[FloatArray, FloatArray, float], Any],
        grad_t: Callable[[FloatArray, FloatArray, float], Any] | None = None,
        *,
        activity_margin: float = INF,
        sampled_margin: float = 0.0,
        sample_exact: bool = True,
    ) -> None:
        """Create a piece.

        Args:
            name: Unique piece name.
            value: h_j(x, k, t) → float.
            grad_x: ∂h_j/∂x → shape (n,).
            grad_k: ∂h_j/∂k → shape (n_kd,).
            grad_t: ∂h_j/∂t → float; omit for time-invariant pieces.
            activity_margin: See :class:`BarrierPiece` (≥ 0; ``inf`` = always imposed).
            sampled_margin: See :class:`BarrierPiece` (≥ 0) in [1/s²].
            sample_exact: See :class:`BarrierPiece`.
        """
        if not (activity_margin >= 0):
            raise ProblemError(f"piece {name!r}: activity_margin must be ≥ 0 (inf = always)")
        if not (math.isfinite(sampled_margin) and sampled_margin >= 0):
            raise ProblemError(f"piece {name!r}: sampled_margin must be finite and ≥ 0")
        self.name = name
        self._value = value
        self._grad_x = grad_x
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.activity_margin = activity_margin
        self.sampled_margin = sampled_margin
        self.sample_exact = bool(sample_exact)
        self._nx = 0
        self._nkd = 0

    def set_dims(self, n_x: int, n_kd: int) -> None:
        """Record the dimensions the Jacobians are checked against (done by the compiler)."""
        self._nx, self._nkd = n_x, n_kd

    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h_j(x, k, t), checked."""
        return call_scalar(self.name, "value", self._value, x, k, t)

    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h_j/∂x, checked, shape (n,)."""
        return call_array(self.name, "grad_x", self._grad_x, (self._nx,), x, k, t)

    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h_j/∂k, checked, shape (n_kd,)."""
        return call_array(self.name, "grad_k", self._grad_k, (self._nkd,), x, k, t)

    def grad_t(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return ∂h_j/∂t, checked (0 when not given)."""
        if self._grad_t is None:
            return 0.0
        return call_scalar(self.name, "grad_t", self._grad_t, x, k, t)
