"""Compile-time checks of a symbolic model: dependences, dimensions, control-affine dynamics.

Every error is a :class:`~pcbf_rt.errors.ProblemError` naming the declaration and saying what
it may depend on (the table of :mod:`pcbf_rt.symbolic.model`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import casadi as ca

from pcbf_rt.errors import ProblemError

if TYPE_CHECKING:
    from pcbf_rt.symbolic.model import Model, Row

SX = ca.SX


def _groups(model: Model) -> dict[int, str]:
    """The group (x, u, k, t, w, dt, imposed) of each of the model's symbols.

    Keyed by the symbol's node (``element_hash``; the model keeps the symbols alive).
    """
    groups: dict[str, list[SX]] = {
        "x": ca.vertsplit(model.x) if model.x.numel() else [],
        "u": ca.vertsplit(model.u) if model.u.numel() else [],
        "k": [s for b in model.blocks for s in ca.vertsplit(b.sym)],
        "t": [model.t],
        "w": [m.sym for m in model.measured_inputs],
        "dt": [model.dt],
        "imposed": list(model.flags.values()),
    }
    return {s.element_hash(): g for g, syms in groups.items() for s in syms}


def _check(model: Model, expr: SX, what: str, allowed: tuple[str, ...],
           groups: dict[int, str] | None = None) -> None:
    index = _groups(model) if groups is None else groups
    for sym in ca.symvar(as_sx(expr)):
        group = index.get(sym.element_hash())
        if group is None:
            raise ProblemError(f"{what} uses the symbol {sym.name()!r}, which is not a symbol of "
                               f"model {model.name!r} (declare it with Model.state, input, "
                               f"param or measured)")
        if group not in allowed:
            raise ProblemError(f"{what} depends on {_describe(group)} ({sym.name()}); allowed: "
                               f"{', '.join(_describe(g) for g in allowed)}")


def _describe(group: str) -> str:
    return {"x": "the state x", "u": "the input u", "k": "the parameter k", "t": "the time t",
            "w": "the measured inputs w", "dt": "the step dt",
            "imposed": "imposed() flags"}[group]


def check_dependence(model: Model) -> None:
    """Check what every declaration depends on (module doc of :mod:`pcbf_rt.symbolic.model`)."""
    if not model.state_names:
        raise ProblemError(f"model {model.name!r}: declare the state with Model.state")
    if not model.input_names:
        raise ProblemError(f"model {model.name!r}: declare the inputs with Model.input")
    if not model.pieces:
        raise ProblemError(f"model {model.name!r}: add at least one barrier piece")
    if not model.blocks:
        raise ProblemError(f"model {model.name!r}: declare at least one parameter")
    groups = _groups(model)
    for p in model.pieces:
        _scalar(p.expr, f"barrier piece {p.name!r}")
        _check(model, p.expr, f"barrier piece {p.name!r}", ("x", "k", "t", "w"), groups)
    for c in model.rhos:
        _scalar(c.expr, f"parameter constraint {c.name!r}")
        _check(model, c.expr, f"parameter constraint {c.name!r}", ("k", "t", "w"), groups)
    for L in model.lmis:
        n_r, n_c = L.R.shape
        if n_r != n_c or n_r < 1:
            raise ProblemError(f"LMI {L.name!r} must be a square matrix, got {n_r}×{n_c}")
        _check(model, L.R, f"LMI {L.name!r}", ("k", "t"), groups)
    row_groups = ("x", "k", "t", "w", "dt", "imposed")
    for p in model.pieces:
        for r in p.rows or ():
            _check_row(model, r, f"row of barrier piece {p.name!r}", row_groups, groups)
    for c in model.rhos:
        for r in c.rows or ():
            _check_row(model, r, f"row of parameter constraint {c.name!r}", row_groups,
                       groups)
    for e in model.extras:
        _check_row(model, e.row, f"row {e.name!r}", row_groups, groups)


def _check_row(model: Model, row: Row, what: str, allowed: tuple[str, ...],
               groups: dict[int, str]) -> None:
    for part in (row.u, row.lo, row.hi):
        if part is not None and not isinstance(part, Mapping):
            _check(model, as_sx(part), what, allowed, groups)
    if isinstance(row.kdot, Mapping):
        for v in row.kdot.values():
            _check(model, as_sx(v), what, allowed, groups)
    elif row.kdot is not None:
        _check(model, as_sx(row.kdot), what, allowed, groups)


def as_sx(value: Any) -> SX:
    """``value`` as an SX: expressions, numbers, arrays, and (nested) lists of either."""
    if isinstance(value, SX):
        return value
    if isinstance(value, (list, tuple)):
        if not value:
            return SX(0, 1)
        if all(isinstance(v, (list, tuple)) for v in value):
            return ca.vertcat(*[ca.horzcat(*[as_sx(e) for e in row]) for row in value])
        return ca.vertcat(*[as_sx(v) for v in value])
    try:
        return SX(value)
    except (NotImplementedError, TypeError) as exc:
        raise ProblemError(f"expected an expression or numbers, got {value!r}") from exc


def _scalar(expr: SX, what: str) -> None:
    if expr.shape != (1, 1):
        raise ProblemError(f"{what} must be a scalar expression, got shape {expr.shape}")


def affine_dynamics(model: Model) -> tuple[SX, SX]:
    """(f(x), g(x)) of ẋ = f(x) + g(x)u (eq. 1), from the model's ẋ expression.

    Raises:
        ProblemError: Missing or wrongly sized dynamics, a dependence on anything but x and u,
            or ẋ not affine in u.
    """
    if model.xdot is None:
        raise ProblemError(f"model {model.name!r}: set the dynamics with Model.dynamics")
    xdot = ca.vec(as_sx(model.xdot))
    n = model.x.numel()
    if xdot.numel() != n:
        raise ProblemError(f"dynamics: ẋ must have {n} entries (the state), got {xdot.numel()}")
    _check(model, xdot, "dynamics", ("x", "u"))
    g = ca.jacobian(xdot, model.u)
    if ca.depends_on(g, model.u):
        raise ProblemError("dynamics: ẋ must be affine in u (ẋ = f(x) + g(x)u, paper eq. 1)")
    f = ca.substitute(xdot, model.u, ca.DM.zeros(model.u.numel()))
    return f, g


def coefficients(model: Model, row: Row, n_u: int, n_kd: int, what: str) -> tuple[SX, SX]:
    """A row's u- and k̇-coefficients as (1, n_u) and (1, n_kd) expressions.

    Raises:
        ProblemError: For a wrong length or an unknown parameter name.
    """
    au = _vector(row.u, n_u, f"{what}: u coefficients")
    if isinstance(row.kdot, Mapping):
        names = model.param_names
        if not model.euclidean and any(b.tangent_dim != b.dim for b in model.blocks):
            raise ProblemError(f"{what}: k̇ coefficients by name need a parameter space whose "
                               f"tangent coordinates are its coordinates; give a vector")
        ak = SX.zeros(1, n_kd)
        for name, v in row.kdot.items():
            if name not in names:
                raise ProblemError(f"{what}: no parameter {name!r}; parameters: "
                                   f"{', '.join(names)}")
            ak[0, names.index(name)] = as_sx(v)
    else:
        ak = _vector(row.kdot, n_kd, f"{what}: k̇ coefficients")
    return au, ak


def _vector(value: object, n: int, what: str) -> SX:
    if value is None:
        return SX.zeros(1, n)
    v = as_sx(value)
    if v.numel() != n or min(v.shape) > 1:
        raise ProblemError(f"{what} must have {n} entries, got shape {v.shape}")
    return ca.reshape(v, 1, n)
