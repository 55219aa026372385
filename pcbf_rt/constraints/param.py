"""Scalar parameter constraints ρ_i(k, t) ≥ 0 of the callable front end (paper eq. 9, 13).

The callable evaluator (:mod:`pcbf_rt.callables`) writes each constraint's row

    ∂ρ_i/∂k·k̇ ≥ −∂ρ_i/∂t − α_ρ(ρ_i) + c_i·dt + s_i,

with c_i ≥ 0 an optional user margin and s_i the measured sample-exact margin. ∂ρ_i/∂t may
have either sign: the sample-exact check and the guard see ρ_i at t + dt (docs/sampled.md).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from pcbf_rt.constraints._checks import call_array, call_scalar
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError


class ParamConstraint(ABC):
    """One scalar parameter constraint ρ_i(k, t) ≥ 0.

    Attributes:
        name: Unique name used in records, errors and CSV columns.
        sampled_margin: Constant margin c_i in [1/s²] (c_i·dt is added to the row).
        sample_exact: Check the exact one-step condition and tighten the row (design §5).
    """

    name: str
    sampled_margin: float = 0.0
    sample_exact: bool = True

    @abstractmethod
    def value(self, k: FloatArray, t: float) -> float:
        """Return ρ_i(k, t)."""

    @abstractmethod
    def grad_k(self, k: FloatArray, t: float) -> FloatArray:
        """Return ∂ρ_i/∂k, shape (n_kd,)."""

    def grad_t(self, k: FloatArray, t: float) -> float:
        """Return ∂ρ_i/∂t in [1/s]; zero when time-invariant."""
        return 0.0

class ScalarParamConstraint(ParamConstraint):
    """A parameter constraint defined by user callables of ``(k, t)``."""

    def __init__(
        self,
        name: str,
        value: Callable[[FloatArray, float], Any],
        grad_k: Callable[[FloatArray, float], Any],
        grad_t: Callable[[FloatArray, float], Any] | None = None,
        *,
        sampled_margin: float = 0.0,
        sample_exact: bool = True,
    ) -> None:
        """Create the constraint.

        Args:
            name: Unique name.
            value: ρ_i(k, t) → float.
            grad_k: ∂ρ_i/∂k → shape (n_kd,).
            grad_t: ∂ρ_i/∂t → float; omit when time-invariant.
            sampled_margin: Constant margin c_i ≥ 0 in [1/s²].
            sample_exact: See :class:`ParamConstraint`.
        """
        if not (math.isfinite(sampled_margin) and sampled_margin >= 0):
            raise ProblemError(f"constraint {name!r}: sampled_margin must be finite and ≥ 0")
        self.name = name
        self._value = value
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.sampled_margin = sampled_margin
        self.sample_exact = bool(sample_exact)
        self._nkd = 0

    def set_dims(self, n_kd: int) -> None:
        """Record the tangent dimension the gradient is checked against."""
        self._nkd = n_kd

    def value(self, k: FloatArray, t: float) -> float:
        """Return ρ_i(k, t), checked."""
        return call_scalar(self.name, "value", self._value, k, t)

    def grad_k(self, k: FloatArray, t: float) -> FloatArray:
        """Return ∂ρ_i/∂k, checked, shape (n_kd,)."""
        return call_array(self.name, "grad_k", self._grad_k, (self._nkd,), k, t)

    def grad_t(self, k: FloatArray, t: float) -> float:
        """Return ∂ρ_i/∂t, checked (0 when not given)."""
        if self._grad_t is None:
            return 0.0
        return call_scalar(self.name, "grad_t", self._grad_t, k, t)
