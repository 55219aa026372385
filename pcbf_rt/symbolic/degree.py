"""Relative degree of a barrier piece: found or checked at compile time, checked at the start.

A piece h of relative degree r (docs/hocbf.md) has L_g L_f^{j−1} h ≡ 0 for j < r and
L_g L_f^{r−1} h ≢ 0, where the time derivatives include ∂/∂t:

* :func:`relative_degree` (called by :func:`pcbf_rt.symbolic.derive.derive`) finds r
  symbolically (``relative_degree="auto"``) or checks the r the user states, naming the piece;
* :func:`check_start` checks that r is also the relative degree *at the start*
  (x(0), k(0), t = 0, w(0)): L_g L_f^{r−1} h must not vanish there. Where it vanishes the last
  row of the chain loses u and the relative degree is not constant on the start set
  (e.g. h = k − x1³ on a double integrator: L_g L_f h = −3x1² is 0 at x1 = 0). Scenario
  configs call it when they validate their start (``pcbf-rt check`` and ``replay``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from pcbf_rt.errors import ProblemError
from pcbf_rt.symbolic.checks import affine_dynamics

if TYPE_CHECKING:
    from pcbf_rt.symbolic.model import Model

SX = ca.SX

MAX_DEGREE = 6
"""Relative degrees searched by ``relative_degree="auto"``."""
START_TOL = 1e-12
"""|L_g L_f^{r−1} h| at or below this counts as vanishing at the start (an exact 0 up to
rounding; the coefficient of u in the chain's last row)."""


def relative_degree(model: Model, p: Any, h: SX, f: SX, g: SX) -> int:
    """The relative degree of piece ``p`` (h) with respect to u, checked against its setting.

    r is the smallest j with L_g L_f^{j−1} h not identically zero, where the time
    derivatives include ∂/∂t (the chain's α terms do not change it: their L_g vanishes with
    the previous level's). An unset r is 1 unchecked: the paper's condition on ḣ, where
    k̇ enters through ∂h/∂k even when u does not.

    Raises:
        ProblemError: If the piece's ``relative_degree`` is not r, or no r ≤ MAX_DEGREE
            exists for ``"auto"``.
    """
    want = p.relative_degree
    if want is None:
        # the paper's condition on ḣ: k̇ enters through ∂h/∂k, so u need not appear
        return 1
    phi, found = h, None
    for j in range(1, MAX_DEGREE + 1):
        lg = ca.mtimes(ca.jacobian(phi, model.x), g)
        if not all(SX(lg[0, i]).is_zero() for i in range(lg.size2())):
            found = j
            break
        phi = ca.mtimes(ca.jacobian(phi, model.x), f) + ca.jacobian(phi, model.t)
    if want == "auto":
        if found is None:
            raise ProblemError(f"barrier piece {p.name!r}: u does not appear in its first "
                               f"{MAX_DEGREE} time derivatives (no relative degree)")
        return found
    if found != want:
        says = (f"u first appears in derivative {found}" if found is not None else
                f"u does not appear in its first {MAX_DEGREE} time derivatives")
        raise ProblemError(f"barrier piece {p.name!r}: relative_degree = {want}, but {says} "
                           f"(L_g L_f^{{r−1}} h ≠ 0 defines r)")
    return want


def input_gain(model: Model, h: SX, r: int, f: SX, g: SX) -> SX:
    """L_g L_f^{r−1} h: the coefficient of u in the r-th time derivative of h, shape (1, m).

    Args:
        model: The model (its x and t symbols).
        h: The piece's expression.
        r: Its relative degree (≥ 1).
        f: Drift f(x), shape (n, 1).
        g: Input matrix g(x), shape (n, m).
    """
    phi = h
    for _ in range(r - 1):
        phi = ca.mtimes(ca.jacobian(phi, model.x), f) + ca.jacobian(phi, model.t)
    return ca.mtimes(ca.jacobian(phi, model.x), g)


def check_start(model: Model, x0: Sequence[float] | np.ndarray,
                k0: Sequence[float] | np.ndarray | None = None, t0: float = 0.0,
                w0: Sequence[float] | np.ndarray | None = None) -> dict[str, int]:
    """Check that each piece with a stated relative degree keeps it at the start.

    For every piece declared with ``relative_degree`` (an integer or ``"auto"``; pieces
    without it and pieces with custom rows are skipped) the degree r is resolved as the
    compiler does, and L_g L_f^{r−1} h is evaluated at (x0, k0, t0, w0).

    Args:
        model: The symbolic model.
        x0: Start state x(0), shape (n,).
        k0: Start parameter k(0), shape (n_k,) (default: the model's declared k(0)).
        t0: Start time [s].
        w0: Measured inputs at the start, shape (n_w,) (models with measured inputs).

    Returns:
        The relative degree of each checked piece by name.

    Raises:
        ProblemError: Naming the piece and the value, if L_g L_f^{r−1} h vanishes at the start
            (every entry |·| ≤ :data:`START_TOL`) or is not finite there; or if the relative
            degree itself is wrong (:func:`relative_degree`).
    """
    pieces = [p for p in model.pieces if p.rows is None and p.relative_degree is not None]
    if not pieces:
        return {}
    f, g = affine_dynamics(model)
    x = np.asarray(x0, dtype=np.float64).reshape(-1)
    k = model.k0 if k0 is None else np.asarray(k0, dtype=np.float64).reshape(-1)
    w = np.zeros(0) if w0 is None else np.asarray(w0, dtype=np.float64).reshape(-1)
    for what, value, n in (("x0", x, model.x.numel()), ("k0", k, model.k.numel()),
                           ("w0", w, model.w.numel())):
        if value.size != n:
            raise ProblemError(f"check_start: {what} has {value.size} entries, the model "
                               f"{model.name!r} {n}")
    args = [model.x, model.k, model.t, model.w]
    found: dict[str, int] = {}
    for p in pieces:
        r = relative_degree(model, p, p.expr, f, g)
        gain = ca.Function("input_gain", args, [ca.densify(input_gain(model, p.expr, r, f, g))])
        value = np.asarray(gain(x, k, float(t0), w), dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(value)) or float(np.max(np.abs(value))) <= START_TOL:
            shown = ", ".join(f"{v:.4g}" for v in value)
            lie = "L_g h" if r == 1 else ("L_g L_f h" if r == 2 else f"L_g L_f^{r - 1} h")
            raise ProblemError(
                f"barrier piece {p.name!r}: {lie} = [{shown}] at the start (x0 = "
                f"{_vec(x)}, k0 = {_vec(k)}, t = {t0:g}): u drops out of its derivative "
                f"{r} there, so its relative degree {r} is not constant on the start set; "
                f"allowed: a start where {lie} ≠ 0")
        found[p.name] = r
    return found


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(e):g}" if math.isfinite(e) else str(e) for e in v) + "]"
