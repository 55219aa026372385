"""Barrier pieces and the min-composite barrier h = min_j h_j (paper eq. 4, 9, 12; design §3).

Each smooth piece h_j owns its own row(s). A piece is *imposed* when its value is within its
activity margin of the current minimum; otherwise its row stays in the QP with lower bound −∞.
The default row is the continuous-time condition of Problem 2 (eq. 9),

    ∂h_j/∂x·g(x)·u + ∂h_j/∂k·k̇ ≥ −∂h_j/∂x·f(x) − ∂h_j/∂t − α(h_j) + c_j·dt,

where c_j ≥ 0 is an optional *sampled-data margin*: a user-supplied bound on the one-step
truncation error of the rate, |(h_j⁺ − h_j)/dt − ḣ_j| ≤ c_j·dt under zero-order hold. A piece
that knows its exact one-step change overrides :meth:`BarrierPiece.fill_rows` with a row that is a
sufficient condition for h_j⁺ ≥ (1 − γ·dt)·h_j (see ``pcbf_rt.models.acc``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear
from pcbf_rt.constraints._checks import call_array, call_scalar
from pcbf_rt.constraints.base import (
    INF,
    BoolArray,
    FloatArray,
    Layout,
    RowBlock,
    StepContext,
    flat_view,
)
from pcbf_rt.errors import ModelError, PcbfError, ProblemError


class BarrierPiece(ABC):
    """One smooth piece h_j(x, k, t) of a (min-composite) PCBF.

    Attributes:
        name: Unique name used in records, errors and CSV columns.
        n_rows: Rows this piece owns (1 for the plain CBF row).
        activity_margin: Impose the piece when h_j ≤ min_i h_i + margin; ``inf`` = always.
        sampled_margin: Sampled-data margin c_j in [1/s²] for the default row (see module doc).
        uses_dynamics: Whether the piece's rows read f(x), g(x) (the default row does; a
            piece with exact one-step rows may not need them).
        writes_finite: Whether :meth:`fill_rows` writes only finite coefficients and bounds
            that are not NaN, or raises :class:`~pcbf_rt.errors.ModelError` itself (the
            block's :attr:`RowBlock.writes_finite` when every piece promises it).
    """

    name: str
    n_rows: int = 1
    activity_margin: float = INF
    sampled_margin: float = 0.0
    uses_dynamics: bool = True
    writes_finite: bool = False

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

    def fill_rows(self, ctx: StepContext, h: float, imposed: bool, group: MinBarrier,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Write this piece's rows (default: eq. 9 with the sampled-data margin).

        Args:
            ctx: Step data.
            h: This piece's value h_j at (x, k, t).
            imposed: Whether the piece is imposed this step (else lower bound −∞).
            group: The min-barrier holding the piece: its ``alpha``, and every piece's value
                and imposed flag for this step (already decided before any row is filled).
            A: The piece's rows, shape (n_rows, n_z).
            lo: Lower bounds, shape (n_rows,).
            hi: Upper bounds, shape (n_rows,); +inf from bind time, rows that need another
                upper bound write it.
        """
        if not imposed:
            lo[0] = -INF
            return
        x, k, t = ctx.x, ctx.k, ctx.t
        gx = self.grad_x(x, k, t)
        m = ctx.layout.n_u
        np.dot(gx, ctx.gx, out=A[0, :m])
        A[0, m:] = self.grad_k(x, k, t)
        alpha = group.alpha
        a = alpha.gamma * h if type(alpha) is Linear else alpha(h)
        lo[0] = (-float(gx @ ctx.fx) - self.grad_t(x, k, t) - a
                 + self.sampled_margin * ctx.dt)


    def fill_alone(self, ctx: StepContext, group: MinBarrier, A: FloatArray, lo: FloatArray,
                   hi: FloatArray) -> float:
        """Fill this piece's rows as the only piece of its barrier and return h_j.

        The only piece is the minimum, so it is imposed. The default evaluates :meth:`value`
        (checked finite) and calls :meth:`fill_rows`; a piece may override it to compute its
        value and row in one pass (the same numbers). Arguments as :meth:`fill_rows`.

        Raises:
            ModelError: If the value is not finite.
        """
        h = float(self.value(ctx.x, ctx.k, ctx.t))
        if not math.isfinite(h):
            raise ModelError(self.name, f"value is not finite ({h})")
        self.fill_rows(ctx, h, True, group, A, lo, hi)
        return h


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


class MinBarrier(RowBlock):
    """The composite PCBF h = min_j h_j (eq. 12) as one row block.

    Attributes:
        pieces: The smooth pieces, in row order.
        values: Piece values at the last fill, shape (n_pieces,).
        imposed: Whether each piece was imposed at the last fill (1.0 / 0.0),
            shape (n_pieces,).
        h: The composite value min_j h_j at the last fill.
    """

    soft = True

    def __init__(self, pieces: Sequence[BarrierPiece], alpha: ClassKFunction) -> None:
        """Group pieces into one block.

        Args:
            pieces: At least one piece; names must be unique.
            alpha: Class-K function α of the barrier condition.
        """
        if not pieces:
            raise ProblemError("a barrier needs at least one piece")
        names = [p.name for p in pieces]
        if len(set(names)) != len(names):
            raise ProblemError(f"barrier piece names must be unique, got {names}")
        self.name = "barrier"
        self.pieces = tuple(pieces)
        self.alpha = alpha
        self.n_rows = sum(p.n_rows for p in pieces)
        self.values = np.zeros(len(pieces))
        self.imposed = np.zeros(len(pieces))
        self._values_f, self._imposed_f = flat_view(self.values), flat_view(self.imposed)
        self.h = INF
        self.uses_dynamics = any(p.uses_dynamics for p in pieces)
        self.writes_finite = all(p.writes_finite for p in pieces)
        self._offsets = np.cumsum([0, *[p.n_rows for p in pieces]]).tolist()
        self._margins = [p.activity_margin for p in pieces]
        self._index = {id(p): j for j, p in enumerate(pieces)}
        self._views: list[tuple[FloatArray, FloatArray, FloatArray]] = []

    def use_buffers(self, values: FloatArray, imposed: FloatArray) -> None:
        """Keep piece values and imposed flags in caller-owned views (the filter's snapshot).

        Args:
            values: Shape (n_pieces,).
            imposed: Shape (n_pieces,).
        """
        self.values, self.imposed = values, imposed
        self._values_f, self._imposed_f = flat_view(values), flat_view(imposed)

    def pattern(self, layout: Layout) -> BoolArray:
        """Every barrier row may touch every column of z."""
        return np.ones((self.n_rows, layout.n_z), dtype=bool)

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind and precompute each piece's row views."""
        super().bind(A, lo, hi)
        off = self._offsets
        self._views = [(A[off[j]:off[j + 1]], lo[off[j]:off[j + 1]], hi[off[j]:off[j + 1]])
                       for j in range(len(self.pieces))]
        hi[:] = INF
        lo[:] = -INF

    def evaluate(self, x: FloatArray, k: FloatArray, t: float, out: FloatArray) -> float:
        """Write every piece value into ``out`` and return h = min_j h_j.

        Args:
            x: State, shape (n,).
            k: Parameter, shape (n_k,).
            t: Time in [s].
            out: Output, shape (n_pieces,).

        Returns:
            The composite value h(x, k, t).
        """
        vals = self._values(x, k, t)
        out[:] = vals
        return min(vals)

    def _values(self, x: FloatArray, k: FloatArray, t: float) -> list[float]:
        """Every piece value as floats, checked finite (errors name the piece)."""
        vals: list[float] = []
        piece = None
        try:
            for piece in self.pieces:
                vals.append(float(piece.value(x, k, t)))
        except PcbfError:
            raise
        except Exception as exc:  # library and user pieces alike are reported by name
            assert piece is not None
            raise ModelError(piece.name, f"value raised {type(exc).__name__}: {exc}") from exc
        if not math.isfinite(sum(vals)):
            for p, v in zip(self.pieces, vals, strict=True):
                if not math.isfinite(v):
                    raise ModelError(p.name, f"value is not finite ({v})")
        return vals

    def is_imposed(self, piece: BarrierPiece) -> bool:
        """Whether ``piece`` is imposed this step (valid during and after :meth:`fill`)."""
        return bool(self.imposed[self._index[id(piece)]])

    def fill(self, ctx: StepContext) -> None:
        """Evaluate pieces, decide which are imposed, and fill their rows."""
        values, imposed = self._values_f, self._imposed_f
        if len(self.pieces) == 1:  # the only piece is the minimum, so it is imposed
            only, (A, lo, hi) = self.pieces[0], self._views[0]
            try:
                h = only.fill_alone(ctx, self, A, lo, hi)
            except PcbfError:
                raise
            except Exception as exc:
                raise ModelError(only.name, f"raised {type(exc).__name__}: {exc}") from exc
            self.h = values[0] = h
            imposed[0] = 1.0
            return
        vals = self._values(ctx.x, ctx.k, ctx.t)
        self.h = hmin = min(vals)
        flags = [v <= hmin + margin for v, margin in zip(vals, self._margins, strict=True)]
        for j, (v, on) in enumerate(zip(vals, flags, strict=True)):
            values[j] = v
            imposed[j] = 1.0 if on else 0.0
        piece = None
        try:
            for (A, lo, hi), piece, h, on in zip(self._views, self.pieces, vals, flags,
                                                 strict=True):
                piece.fill_rows(ctx, h, on, self, A, lo, hi)
        except PcbfError:
            raise
        except Exception as exc:
            assert piece is not None
            raise ModelError(piece.name, f"row raised {type(exc).__name__}: {exc}") from exc

