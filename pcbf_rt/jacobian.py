"""Finite-difference checks of the derivatives the rows use (barrier pieces, ρ, LMIs).

For a callable :class:`~pcbf_rt.problem.Problem` these are the user's own callables; for a
symbolic :class:`~pcbf_rt.symbolic.Model` the library's derived ones
(:mod:`pcbf_rt.symbolic.diffcheck`). Derivatives with respect to k are tangent-space
derivatives: the checker perturbs k through the problem's retraction,
``k(ε) = retract(k, ε·e_l)``, so it is also right for parameter spaces that are not Euclidean.
Central differences have truncation error O(ε²).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray


@dataclass(frozen=True, slots=True)
class JacobianCheck:
    """Result of one derivative check.

    Attributes:
        constraint: Piece or constraint name.
        wrt: ``"x"``, ``"k"`` or ``"t"``.
        max_error: Largest |supplied − finite difference| over the coordinates.
        scale: 1 + largest |finite difference| (the error is compared against tol·scale).
        ok: Whether max_error ≤ tol·scale.
    """

    constraint: str
    wrt: str
    max_error: float
    scale: float
    ok: bool


def _central(fun: Callable[[float], float], eps: float) -> float:
    return (fun(eps) - fun(-eps)) / (2.0 * eps)


def _compare(name: str, wrt: str, supplied: FloatArray, fd: FloatArray,
             tol: float) -> JacobianCheck:
    err = float(np.max(np.abs(supplied - fd))) if fd.size else 0.0
    scale = 1.0 + (float(np.max(np.abs(fd))) if fd.size else 0.0)
    return JacobianCheck(name, wrt, err, scale, err <= tol * scale)


def check_jacobians(problem: Any, x: FloatArray, k: FloatArray, t: float, w: Any = None, *,
                    eps: float = 1e-6, tol: float = 1e-6) -> list[JacobianCheck]:
    """Compare every derivative the rows of ``problem`` use with central finite differences.

    Args:
        problem: A callable :class:`~pcbf_rt.problem.Problem` (its pieces' and ρ's supplied
            derivatives) or a symbolic :class:`~pcbf_rt.symbolic.Model` (the derived ones of
            every piece, ρ and LMI entry, with respect to x, k, t and w).
        x: State, shape (n,).
        k: Parameter, shape (n_k,).
        t: Time [s].
        w: Measured inputs, shape (n_w,) (symbolic models that have them).
        eps: Finite-difference step.
        tol: Allowed error relative to 1 + |derivative|.

    Returns:
        One :class:`JacobianCheck` per (constraint, variable).
    """
    from pcbf_rt.symbolic.model import Model

    if isinstance(problem, Model):
        return _check_model(problem, x, k, t, w, eps, tol)
    x = np.asarray(x, dtype=np.float64)
    k = np.asarray(k, dtype=np.float64)
    space = problem.space
    n, nkd = problem.n_x, space.tangent_dim
    kk = np.empty(space.dim)

    def k_along(l: int, e: float) -> FloatArray:
        d = np.zeros(nkd)
        d[l] = e
        space.retract(k, d, kk)
        return kk.copy()

    eye = np.eye(n)
    out: list[JacobianCheck] = []
    for piece in problem.barrier:
        h = piece.value
        fx = np.array([_central(partial(_shift_x, h, x, eye[i], k, t), eps) for i in range(n)])
        fk = np.array([_central(partial(_shift_k, h, x, k_along, l, t), eps)
                       for l in range(nkd)])
        ft = np.array([_central(partial(_shift_t, h, x, k, t), eps)])
        out.append(_compare(piece.name, "x", np.asarray(piece.grad_x(x, k, t)), fx, tol))
        out.append(_compare(piece.name, "k", np.asarray(piece.grad_k(x, k, t)), fk, tol))
        out.append(_compare(piece.name, "t", np.array([piece.grad_t(x, k, t)]), ft, tol))
    for c in problem.rho:
        r = c.value
        fk = np.array([_central(partial(_shift_rho_k, r, k_along, l, t), eps)
                       for l in range(nkd)])
        ft = np.array([_central(partial(_shift_rho_t, r, k, t), eps)])
        out.append(_compare(c.name, "k", np.asarray(c.grad_k(k, t)), fk, tol))
        out.append(_compare(c.name, "t", np.array([c.grad_t(k, t)]), ft, tol))
    return out


def _check_model(model: Any, x: Any, k: Any, t: float, w: Any, eps: float,
                 tol: float) -> list[JacobianCheck]:
    from pcbf_rt.symbolic.diffcheck import derivative_functions

    fn = derivative_functions(model)
    x, k = np.asarray(x, dtype=np.float64), np.asarray(k, dtype=np.float64)
    w = np.zeros(0) if w is None else np.asarray(w, dtype=np.float64)

    def val(xx: Any, kk: Any, tt: float, ww: Any) -> FloatArray:
        return np.asarray(fn.values(xx, kk, tt, ww), dtype=np.float64).ravel()

    def along(l: int, e: float) -> FloatArray:
        xi = np.zeros(fn.n_kd)
        xi[l] = e
        return np.asarray(fn.retract(k, xi), dtype=np.float64).ravel()

    def fd(shift: Callable[[float], FloatArray]) -> FloatArray:
        return (shift(eps) - shift(-eps)) / (2.0 * eps)

    jx, jk, jt, jw = (np.asarray(m, dtype=np.float64).reshape(len(fn.names), -1)
                      for m in fn.derivatives(x, k, t, w))
    def in_x(i: int) -> Callable[[float], FloatArray]:
        return lambda e: val(x + e * np.eye(x.size)[i], k, t, w)

    def in_k(l: int) -> Callable[[float], FloatArray]:
        return lambda e: val(x, along(l, e), t, w)

    def in_w(i: int) -> Callable[[float], FloatArray]:
        return lambda e: val(x, k, t, w + e * np.eye(w.size)[i])

    def in_t(e: float) -> FloatArray:
        return val(x, k, t + e, w)

    cols = {
        "x": (jx, [fd(in_x(i)) for i in range(x.size)]),
        "k": (jk, [fd(in_k(l)) for l in range(fn.n_kd)]),
        "t": (jt, [fd(in_t)]),
        "w": (jw, [fd(in_w(i)) for i in range(w.size)]),
    }
    out = []
    for wrt, (derived, columns) in cols.items():
        if not columns:
            continue
        numeric = np.stack(columns, axis=1)
        for j, name in enumerate(fn.names):
            out.append(_compare(name, wrt, derived[j], numeric[j], tol))
    return out


def _shift_x(h: Callable[..., float], x: FloatArray, d: FloatArray, k: FloatArray, t: float,
             e: float) -> float:
    return h(x + e * d, k, t)


def _shift_k(h: Callable[..., float], x: FloatArray, k_along: Callable[[int, float], FloatArray],
             l: int, t: float, e: float) -> float:
    return h(x, k_along(l, e), t)


def _shift_t(h: Callable[..., float], x: FloatArray, k: FloatArray, t: float, e: float) -> float:
    return h(x, k, t + e)


def _shift_rho_k(r: Callable[..., float], k_along: Callable[[int, float], FloatArray], l: int,
                 t: float, e: float) -> float:
    return r(k_along(l, e), t)


def _shift_rho_t(r: Callable[..., float], k: FloatArray, t: float, e: float) -> float:
    return r(k, t + e)
