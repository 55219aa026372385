"""Matrix constraints R(k, t) ⪰ 0 of the callable front end (paper eq. 20–25; docs/lmi.md).

:class:`MatrixConstraint` is what a callable model implements (R and its derivatives written in
place); :class:`LmiConstraint` wraps user callables. The LMI block
(:mod:`pcbf_rt.constraints.lmi`) turns them into eigen-cuts from the numbers the callable
evaluator writes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.constraints._checks import call_array
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ModelError, ProblemError


class MatrixConstraint(ABC):
    """One matrix-valued parameter constraint R(k, t) ⪰ 0, R ∈ S^r.

    Attributes:
        name: Unique name (report columns are ``<name>.eig0`` …).
        size: r, the side of R.
        time_varying: Whether ∂R/∂t can be nonzero (otherwise it is never evaluated).
        depends_on: Tangent coordinates l with ∂R/∂k_l possibly ≠ 0 (None = all); the rows'
            sparsity pattern is declared from it.
    """

    name: str
    size: int
    time_varying: bool = False
    depends_on: Sequence[int] | None = None

    @abstractmethod
    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Write R(k, t) and its derivatives in place.

        Args:
            k: Parameter, shape (n_k,).
            t: Time in [s].
            R: Output R(k, t), shape (r, r), symmetric.
            dR: Output ∂R/∂k_l for every tangent coordinate l, shape (n_kd, r, r).
            dRt: Output ∂R/∂t in [1/s], shape (r, r) (left untouched if not time-varying).
        """

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write R(k, t) into ``R`` (shape (r, r)); the default evaluates everything."""
        dR, dRt = self._scratch
        self.evaluate(k, t, R, dR, dRt)

    _n_kd: int = 0
    _scratch: tuple[FloatArray, FloatArray] = (np.zeros((0, 0, 0)), np.zeros((0, 0)))

    def set_dims(self, n_kd: int) -> None:
        """Record the tangent dimension and allocate scratch (called at compile time)."""
        self._n_kd = n_kd
        self._scratch = (np.zeros((n_kd, self.size, self.size)), np.zeros((self.size, self.size)))


class LmiConstraint(MatrixConstraint):
    """An LMI constraint defined by user callables of ``(k, t)`` (checked each call)."""

    def __init__(
        self,
        name: str,
        size: int,
        value: Callable[[FloatArray, float], Any],
        grad_k: Callable[[FloatArray, float], Any],
        grad_t: Callable[[FloatArray, float], Any] | None = None,
        *,
        depends_on: Sequence[int] | None = None,
    ) -> None:
        """Create the constraint.

        Args:
            name: Unique name.
            size: r ≥ 1.
            value: R(k, t) → shape (r, r), symmetric.
            grad_k: ∂R/∂k_l stacked → shape (n_kd, r, r) (see ``pcbf_rt.matrix`` helpers).
            grad_t: ∂R/∂t → shape (r, r); omit when time-invariant.
            depends_on: See :class:`MatrixConstraint`.
        """
        if not (isinstance(size, int) and size >= 1):
            raise ProblemError(f"LMI {name!r}: size must be a positive integer, got {size!r}")
        self.name = name
        self.size = size
        self._value = value
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.time_varying = grad_t is not None
        self.depends_on = depends_on

    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Call the user functions and copy their checked results into the buffers."""
        r = self.size
        self.value(k, t, R)
        dR[:] = call_array(self.name, "grad_k", self._grad_k, (self._n_kd, r, r), k, t)
        if self._grad_t is not None:
            dRt[:] = call_array(self.name, "grad_t", self._grad_t, (r, r), k, t)

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write the checked, symmetric R(k, t) into ``R``."""
        r = self.size
        val = call_array(self.name, "value", self._value, (r, r), k, t)
        if not np.allclose(val, val.T, rtol=1e-10, atol=1e-12):
            raise ModelError(self.name, "value must be a symmetric matrix")
        R[:] = val
