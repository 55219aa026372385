"""The rover's go-to-goal reference u_ref(t, x), written once for numbers and CasADi symbols.

The law is straight-line code over scalars: every branch is a select (``a if c else b`` on
numbers, ``casadi.if_else`` on symbols) and every function one the C library has (sqrt,
atan2, fmod, cos, fmin, fmax). Evaluated on floats it is the Python reference; traced with
symbols it is the same sequence of IEEE operations, so the C export's u_ref (CasADi's
generated code) rounds as the Python one does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from pcbf_rt.constraints.base import FloatArray

if TYPE_CHECKING:
    from pcbf_rt.models.rover import Field


class _Numbers:
    """The law's operations on floats."""

    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)
    fmod = staticmethod(math.fmod)
    cos = staticmethod(math.cos)

    @staticmethod
    def fmin(a: float, b: float) -> float:
        return b if b < a else a

    @staticmethod
    def fmax(a: float, b: float) -> float:
        return b if b > a else a

    @staticmethod
    def select(c: bool, a: float, b: float) -> float:
        return a if c else b

    @staticmethod
    def vector(a: float, b: float) -> FloatArray:
        return np.array([a, b])


class _Symbols:
    """The same operations on CasADi SX."""

    sqrt, atan2, fmod, cos = ca.sqrt, ca.atan2, ca.fmod, ca.cos
    fmin, fmax, select, vector = ca.fmin, ca.fmax, ca.if_else, ca.vertcat


def goal_reference(goal: Sequence[float], field: Field, *, v_cruise: float = 0.6,
                   k_d: float = 0.8, k_v: float = 2.0, k_th: float = 2.0,
                   influence: float = 0.3, k_rep: float = 0.1
                   ) -> Callable[[Any, Any], Any]:
    """The go-to-goal reference u_ref(t, x): a point-tracking law along a guidance field.

    The guidance direction adds to the unit vector ê towards the goal g a push past each
    disc whose edge is closer than ``influence``: with d_j = ‖p − o_j‖ − r_j, the unit
    radial vector e_j = (p − o_j)/‖p − o_j‖ and t_j = ±(−e_j2, e_j1) (the sign with t_j·ê ≥ 0),

        w = ê + Σ_j k_rep (1/d_j − 1/influence)⁺ (½ e_j + t_j),   θ_d = atan2(w2, w1),
        θ_e = wrap(θ_d − x4) ∈ [−π, π),   v_d = min(v_cruise, k_d ‖g − p‖) · max(cos θ_e, 0),
        u1 = clip(k_v (v_d − x3)),   u2 = clip(k_th θ_e min(1, ‖g − p‖/0.2)),   clip to [−1, 1]

    (the heading gain fades within 0.2 m of the goal, where θ_e is not defined; d_j is
    floored at 1 mm and ‖g − p‖ at 1e-9 m in the divisions).

    The law knows the discs but not the barrier: it steers past them without any margin on
    speed or distance, so it alone does not keep the rover out of them; the filter does.

    Args:
        goal: Goal point g [m], shape (2,).
        field: The obstacles.
        v_cruise: Cruise speed [m/s].
        k_d: Distance gain [1/s].
        k_v: Speed gain [1/s].
        k_th: Heading gain [1/s].
        influence: Distance from a disc's edge within which it pushes [m].
        k_rep: Gain of the push [m].

    Returns:
        u_ref as a function of (t, x) → shape (2,): a float array for a float x of shape
        (4,), a 2 x 1 CasADi SX for an SX x (what the C export traces).
    """
    g0, g1 = (float(v) for v in np.asarray(goal, dtype=float).reshape(2))
    centres = [(float(c[0]), float(c[1])) for c in field.centres]
    r, two_pi = field.radius, 2.0 * math.pi

    def u_ref(t: Any, x: Any) -> Any:
        op: Any = _Symbols if isinstance(x, ca.SX) else _Numbers
        x = [x[i] for i in range(4)] if op is _Symbols else [float(v) for v in x]
        e0, e1 = g0 - x[0], g1 - x[1]
        dist = op.sqrt(e0 * e0 + e1 * e1)
        scale = op.fmax(dist, 1e-9)
        a0, a1 = e0 / scale, e1 / scale
        w0, w1 = a0, a1
        for c0, c1 in centres:
            r0, r1 = x[0] - c0, x[1] - c1
            norm = op.sqrt(r0 * r0 + r1 * r1)
            d = op.fmax(norm - r, 1e-3)
            n0, n1 = r0 / norm, r1 / norm
            sign = op.select(-n1 * a0 + n0 * a1 < 0.0, -1.0, 1.0)
            push = k_rep * (1.0 / d - 1.0 / influence)
            near = norm - r < influence
            w0 = w0 + op.select(near, push * (0.5 * n0 - sign * n1), 0.0)
            w1 = w1 + op.select(near, push * (0.5 * n1 + sign * n0), 0.0)
        err = op.fmod(op.atan2(w1, w0) - x[3] + math.pi, two_pi)
        err = op.select(err < 0.0, err + two_pi, err) - math.pi
        v_d = op.fmin(v_cruise, k_d * dist) * op.fmax(op.cos(err), 0.0)
        u1 = op.fmin(1.0, op.fmax(-1.0, k_v * (v_d - x[2])))
        u2 = op.fmin(1.0, op.fmax(-1.0, k_th * err * op.fmin(1.0, dist / 0.2)))
        return op.vector(u1, u2)

    return u_ref
