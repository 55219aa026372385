"""Scalar parameter constraints ρ_i(k, t) ≥ 0 and their rows (paper eq. 9, 13; design §5).

The row of Problem 2 for each ρ_i is

    ∂ρ_i/∂k·k̇ ≥ −∂ρ_i/∂t − α_ρ(ρ_i) + c_i·dt,

with c_i ≥ 0 an optional sampled-data margin (as for barrier pieces). Time-varying constraints
must satisfy ∂ρ_i/∂t ≥ 0 (the paper's §3 remark). The block also serves the sample-exact
guard: :meth:`ParamRows.guard_margin` is min_i ρ_i at a candidate next parameter.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear
from pcbf_rt.constraints._checks import all_finite, call_array, call_scalar
from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock, StepContext
from pcbf_rt.errors import ModelError, PcbfError, ProblemError


class ParamConstraint(ABC):
    """One scalar parameter constraint ρ_i(k, t) ≥ 0.

    Attributes:
        name: Unique name used in records, errors and CSV columns.
        n_rows: Rows this constraint owns (1 for the plain row).
        sampled_margin: Sampled-data margin c_i in [1/s²] for the default row.
    """

    name: str
    n_rows: int = 1
    sampled_margin: float = 0.0

    @abstractmethod
    def value(self, k: FloatArray, t: float) -> float:
        """Return ρ_i(k, t)."""

    @abstractmethod
    def grad_k(self, k: FloatArray, t: float) -> FloatArray:
        """Return ∂ρ_i/∂k, shape (n_kd,)."""

    def grad_t(self, k: FloatArray, t: float) -> float:
        """Return ∂ρ_i/∂t in [1/s] (must be ≥ 0); zero when time-invariant."""
        return 0.0

    def fill_rows(self, ctx: StepContext, rho: float, alpha: ClassKFunction,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Write the constraint's rows (default: eq. 9 with the sampled-data margin).

        Args:
            ctx: Step data.
            rho: ρ_i(k, t).
            alpha: Class-K function α_ρ.
            A: Rows, shape (n_rows, n_z); only k̇ columns may be written.
            lo: Lower bounds, shape (n_rows,).
            hi: Upper bounds, shape (n_rows,); +inf from bind time, rows that need another
                upper bound write it.
        """
        k, t = ctx.k, ctx.t
        A[0, ctx.layout.n_u:] = self.grad_k(k, t)
        a = alpha.gamma * rho if type(alpha) is Linear else alpha(rho)
        lo[0] = -self.grad_t(k, t) - a + self.sampled_margin * ctx.dt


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
    ) -> None:
        """Create the constraint.

        Args:
            name: Unique name.
            value: ρ_i(k, t) → float.
            grad_k: ∂ρ_i/∂k → shape (n_kd,).
            grad_t: ∂ρ_i/∂t → float ≥ 0; omit when time-invariant.
            sampled_margin: Sampled-data margin c_i ≥ 0 in [1/s²].
        """
        if not (math.isfinite(sampled_margin) and sampled_margin >= 0):
            raise ProblemError(f"constraint {name!r}: sampled_margin must be finite and ≥ 0")
        self.name = name
        self._value = value
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.sampled_margin = sampled_margin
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


class ParamRows(RowBlock):
    """All scalar parameter constraints as one row block.

    Attributes:
        constraints: The constraints, in row order.
        values: ρ_i at the last fill, shape (n_constraints,).
    """

    soft = True

    def __init__(self, constraints: Sequence[ParamConstraint], alpha: ClassKFunction) -> None:
        """Group constraints into one block.

        Args:
            constraints: Scalar parameter constraints with unique names.
            alpha: Class-K function α_ρ.
        """
        names = [c.name for c in constraints]
        if len(set(names)) != len(names):
            raise ProblemError(f"parameter constraint names must be unique, got {names}")
        self.name = "rho"
        self.constraints = tuple(constraints)
        self.alpha = alpha
        self.n_rows = sum(c.n_rows for c in constraints)
        self.values = np.zeros(len(constraints))
        self.uses_dynamics = False
        self.constant = not constraints  # nothing to fill, nothing to guard
        self._offsets = np.cumsum([0, *[c.n_rows for c in constraints]]).tolist()
        self._views: list[tuple[FloatArray, FloatArray, FloatArray]] = []

    def use_buffer(self, values: FloatArray) -> None:
        """Keep the ρ values in a caller-owned view (the filter's snapshot), shape (n,)."""
        self.values = values

    def pattern(self, layout: Layout) -> BoolArray:
        """Parameter rows touch only the k̇ columns."""
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        mask[:, layout.n_u:] = True
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind and precompute each constraint's row views."""
        super().bind(A, lo, hi)
        off = self._offsets
        self._views = [(A[off[i]:off[i + 1]], lo[off[i]:off[i + 1]], hi[off[i]:off[i + 1]])
                       for i in range(len(self.constraints))]
        hi[:] = INF
        lo[:] = -INF

    def evaluate(self, k: FloatArray, t: float, out: FloatArray) -> float:
        """Write every ρ_i(k, t) into ``out`` and return the minimum (+inf if none)."""
        c = None
        try:
            for i, c in enumerate(self.constraints):
                out[i] = c.value(k, t)
        except PcbfError:
            raise
        except Exception as exc:  # library and user constraints alike are reported by name
            assert c is not None
            raise ModelError(c.name, f"value raised {type(exc).__name__}: {exc}") from exc
        if out.size and not all_finite(out):
            bad = int(np.flatnonzero(~np.isfinite(out))[0])
            raise ModelError(self.constraints[bad].name, f"value is not finite ({out[bad]})")
        return float(out.min()) if out.size else INF

    def fill(self, ctx: StepContext) -> None:
        """Evaluate every ρ_i and fill its rows."""
        vals = self.values
        self.evaluate(ctx.k, ctx.t, vals)
        alpha = self.alpha
        c = None
        try:
            for (A, lo, hi), c, rho in zip(self._views, self.constraints, vals.tolist(),
                                           strict=True):
                c.fill_rows(ctx, rho, alpha, A, lo, hi)
        except PcbfError:
            raise
        except Exception as exc:
            assert c is not None
            raise ModelError(c.name, f"row raised {type(exc).__name__}: {exc}") from exc

    def guard_margin(self, k: FloatArray, t: float) -> float:
        """Return min_i ρ_i(k, t) (+inf without constraints)."""
        best = INF
        c = None
        try:
            for c in self.constraints:
                v = c.value(k, t)
                if not v >= best:  # also catches NaN: a NaN margin fails the guard
                    best = v if v == v else -INF
        except PcbfError:
            raise
        except Exception as exc:
            assert c is not None
            raise ModelError(c.name, f"value raised {type(exc).__name__}: {exc}") from exc
        return best
