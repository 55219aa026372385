"""Finite-difference checks of user-supplied derivatives (barrier pieces and ρ constraints).

Derivatives with respect to k are tangent-space derivatives: the checker perturbs k through
the problem's retraction, ``k(ε) = retract(k, ε·e_l)``, so it is also right for parameter spaces
that are not Euclidean. Central differences have truncation error O(ε²).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.problem import Problem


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


def check_jacobians(problem: Problem, x: FloatArray, k: FloatArray, t: float, *,
                    eps: float = 1e-6, tol: float = 1e-6) -> list[JacobianCheck]:
    """Compare every supplied derivative of ``problem`` with central finite differences.

    Args:
        problem: The problem whose barrier pieces and ρ constraints are checked.
        x: State, shape (n,).
        k: Parameter, shape (n_k,).
        t: Time [s].
        eps: Finite-difference step.
        tol: Allowed error relative to 1 + |derivative|.

    Returns:
        One :class:`JacobianCheck` per (constraint, variable).
    """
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
