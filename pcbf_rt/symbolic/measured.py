"""Measured inputs w in the rows: their rates and their worst next values (docs/design.md §7).

A function of time enters a row through ∂/∂t and its next value through t + dt. A measured
input has neither: the filter knows w now and what the model declares about how fast it can
change (:class:`~pcbf_rt.symbolic.model.Measured`). The rows therefore use

* in the continuous-time row, the worst rate term min over admissible ẇ of (∂φ/∂w)·ẇ
  (exact where the rate itself is measured, e.g. a leader's range rate), and
* in the one-step check and the guard, the worst next value w⁺ inside the range the declared
  bounds allow over one step, chosen per coordinate by the sign of ∂φ/∂w (first order: exact
  for a φ monotone in each w_l across the range).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import casadi as ca

from pcbf_rt.errors import ProblemError

if TYPE_CHECKING:
    from pcbf_rt.symbolic.model import Measured, Model

SX = ca.SX
INF = math.inf


def _find(model: Model, w: SX) -> Measured:
    for m in model.measured_inputs:
        if ca.is_equal(m.sym, w):
            return m
    raise ProblemError("next_lower / next_upper take a symbol from Model.measured")


def _by_name(model: Model, name: str, of: str) -> Measured:
    for m in model.measured_inputs:
        if m.name == name:
            return m
    names = ", ".join(m.name for m in model.measured_inputs)
    raise ProblemError(f"measured input {of!r}: its rate {name!r} is not a measured input; "
                       f"measured inputs: {names}")


def next_range(model: Model, w: SX) -> tuple[SX, SX]:
    """(lowest, highest) value of measured input ``w`` at t + dt, as expressions.

    With a measured rate r (itself bounded by r ∈ [r_lo, r_hi] and ṙ ∈ [a_lo, a_hi]):
    w + dt·r + ½dt²·[a_lo, a_hi], intersected with w + dt·[r_lo, r_hi]; with constant rate
    bounds [a, b]: w + dt·[a, b]; always intersected with w's own bounds. ±inf where nothing
    bounds it.
    """
    m = _find(model, w)
    dt = model.dt
    lo: SX = SX(-INF)
    hi: SX = SX(INF)
    if isinstance(m.rate, str):
        r = _by_name(model, m.rate, m.name)
        base = m.sym + dt * r.sym
        if isinstance(r.rate, tuple):
            lo = _plus(base, 0.5 * dt * dt, r.rate[0])
            hi = _plus(base, 0.5 * dt * dt, r.rate[1])
        lo = ca.fmax(lo, _plus(m.sym, dt, r.bounds[0]))
        hi = ca.fmin(hi, _plus(m.sym, dt, r.bounds[1]))
    elif isinstance(m.rate, tuple):
        lo = _plus(m.sym, dt, m.rate[0])
        hi = _plus(m.sym, dt, m.rate[1])
    if m.bounds[0] > -INF:
        lo = ca.fmax(lo, m.bounds[0])
    if m.bounds[1] < INF:
        hi = ca.fmin(hi, m.bounds[1])
    return lo, hi


def _plus(base: SX, scale: SX, bound: float) -> SX:
    """Base + scale·bound, with ±inf bounds kept infinite (no 0·inf)."""
    if math.isinf(bound):
        return SX(bound)
    return base + scale * bound


def rate_term(model: Model, phi: SX, what: str) -> SX:
    """Min over admissible ẇ of (∂φ/∂w)·ẇ: the measured inputs' share of φ̇ at its worst.

    Raises:
        ProblemError: If φ depends on a measured input whose rate is not declared.
    """
    total: SX = SX(0)
    for m in model.measured_inputs:
        if not ca.depends_on(phi, m.sym):
            continue
        g = ca.jacobian(phi, m.sym)
        if isinstance(m.rate, str):
            total = total + g * _by_name(model, m.rate, m.name).sym
        elif isinstance(m.rate, tuple):
            lo, hi = m.rate
            total = total + ca.if_else(g > 0, g * lo if not math.isinf(lo) else SX(lo),
                                       ca.if_else(g < 0, g * hi if not math.isinf(hi)
                                                  else SX(-hi), 0))
        else:
            raise ProblemError(f"{what} depends on measured input {m.name!r}, whose rate is "
                               f"not declared; declare rate= (bounds, or the measured input "
                               f"that is its rate) in Model.measured")
    return total


def worst_next(model: Model, phi: SX) -> tuple[SX, SX]:
    """(w, w⁺) for the one-step value of φ.

    w⁺ takes, per coordinate, the end of its next range that makes φ smallest (by the sign
    of ∂φ/∂w_l at the current sample).
    """
    ws, nexts = [], []
    for m in model.measured_inputs:
        ws.append(m.sym)
        if not ca.depends_on(phi, m.sym):
            nexts.append(m.sym)
            continue
        g = ca.jacobian(phi, m.sym)
        lo, hi = next_range(model, m.sym)
        nexts.append(ca.if_else(g > 0, lo, ca.if_else(g < 0, hi, m.sym)))
    return ca.vertcat(*ws), ca.vertcat(*nexts)
