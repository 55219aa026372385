"""The declarations a :class:`~pcbf_rt.symbolic.model.Model` collects.

Custom rows, measured inputs, barrier pieces, parameter constraints (ρ), matrix constraints
(LMIs) and extra rows, each as the model stores it until the compiler derives its rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca

from pcbf_rt.errors import ProblemError
from pcbf_rt.symbolic.checks import as_sx

SX = ca.SX
Expr = Any
"""A CasADi SX expression, or anything ``ca.SX`` accepts (floats, nested lists)."""
Coefs = Expr | Mapping[str, Expr] | None


@dataclass(frozen=True)
class Row:
    """A QP row ``lo ≤ a_u·u + a_k·k̇ ≤ hi`` whose coefficients are expressions.

    A custom row replaces the default row of eq. 9 for a piece or parameter constraint that
    knows a better discretisation (a sufficient condition for its exact one-step inequality,
    docs/design.md §3), or states an extra row (:meth:`Model.row`).

    Attributes:
        u: Coefficients of u: a scalar (one input) or a length-m expression.
        kdot: Coefficients of k̇ in tangent coordinates: a length-n_kd expression, or a
            mapping from parameter coordinate names to coefficients (others 0).
        lo: Lower bound (may be −inf, e.g. through ``ca.if_else``).
        hi: Upper bound (+inf by default).
        when: ``"imposed"`` (default): the row's lower bound is −∞ while its piece is not
            imposed; ``"always"``: the row holds whatever the activity (extra rows always do).
    """

    u: Coefs = None
    kdot: Coefs = None
    lo: Expr = -math.inf
    hi: Expr = math.inf
    when: Literal["imposed", "always"] = "imposed"


@dataclass
class Measured:
    """A measured (exogenous) input w_l passed to every filter call.

    Attributes:
        name: Name (CSV column, error messages).
        sym: Its symbol.
        bounds: Bounds on its value (lo, hi).
        rate: How fast it changes: the name of another measured input that *is* its rate
            (measured too), or constant bounds (lo, hi) on its rate, or None (unknown; then
            nothing that must stay safe may depend on it).
    """

    name: str
    sym: SX
    bounds: tuple[float, float] = (-math.inf, math.inf)
    rate: str | tuple[float, float] | None = None


@dataclass
class Piece:
    """A barrier piece h_j (eq. 12). See :meth:`Model.barrier`."""

    name: str
    expr: SX
    activity_margin: float
    sampled_margin: float
    rows: tuple[Row, ...] | None
    sample_exact: bool
    relative_degree: int | str | None = None
    alphas: tuple[Callable[[SX], SX], ...] = ()
    gains: tuple[float | None, ...] = ()


@dataclass
class Rho:
    """A scalar parameter constraint ρ_i ≥ 0 (eq. 13). See :meth:`Model.rho`."""

    name: str
    expr: SX
    sampled_margin: float
    rows: tuple[Row, ...] | None
    sample_exact: bool


@dataclass
class Lmi:
    """A matrix constraint R ⪰ 0 (eq. 20–25). See :meth:`Model.lmi`."""

    name: str
    R: SX
    gamma: float


@dataclass
class Extra:
    """An extra row (:meth:`Model.row`)."""

    name: str
    row: Row
    soft: bool


def _names(names: Sequence[str], what: str) -> tuple[str, ...]:
    if not names:
        raise ProblemError(f"{what}: give at least one name")
    for n in names:
        if not isinstance(n, str) or not n:
            raise ProblemError(f"{what}: names must be non-empty strings, got {n!r}")
    return tuple(names)


def _gain_or_fn(value: float | Callable[[SX], Expr], what: str) -> Callable[[SX], SX]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not (math.isfinite(value) and value > 0):
            raise ProblemError(f"{what}: gain must be finite and > 0, got {value!r}")
        gain = float(value)
        return lambda y: gain * y
    if callable(value):
        return lambda y: as_sx(value(y))
    raise ProblemError(f"{what}: expected a positive gain or a function of y, got {value!r}")
