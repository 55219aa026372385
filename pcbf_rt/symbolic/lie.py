"""Parameters on Lie groups: SO(2) and SE(2), advanced by the exponential map.

A rotation q ∈ SO(2) is stored as the unit vector (c, s) = (cos θ, sin θ) and moves with one
tangent coordinate, the angular velocity ω; a pose q ∈ SE(2) is stored as (x, y, c, s) and
moves with the body-frame twist (v_x, v_y, ω) ∈ se(2). The k-step is exact: with ξ = dt·k̇,

    SO(2):  R⁺ = R·Exp(ξ_ω)
    SE(2):  (t⁺, R⁺) = (t + R·V(ξ_ω)·(ξ_x, ξ_y), R·Exp(ξ_ω)),
            V(φ) = [[sin φ/φ, −(1 − cos φ)/φ], [(1 − cos φ)/φ, sin φ/φ]],

and the rotation part is renormalised after each step, so (c, s) stays on the unit circle to
rounding whatever the number of steps (products of rotations would drift by one rounding
each). Near φ = 0 the entries of V use their Taylor series (exact to rounding for
|φ| < 1e-4), so the derivatives the rows need at ξ = 0 are exact too.

Helpers for models: :func:`rotation`, :func:`inverse_apply` (q⁻¹ ∘ p), :func:`relative_heading`
(cos and sin of a heading in q's frame).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.errors import ProblemError
from pcbf_rt.symbolic.spaces import ParamBlock, Space

SX = ca.SX
UNIT_TOL = 1e-9
"""A stored rotation (c, s) is on the group if |c² + s² − 1| ≤ UNIT_TOL."""


def _exp_rotate(c: SX, s: SX, phi: SX) -> tuple[SX, SX]:
    """(c, s) rotated by φ and renormalised."""
    cp, sp = ca.cos(phi), ca.sin(phi)
    c1, s1 = c * cp - s * sp, s * cp + c * sp
    n = ca.sqrt(c1 * c1 + s1 * s1)
    return c1 / n, s1 / n


def _so2_retract(k: SX, xi: SX) -> SX:
    c, s = _exp_rotate(k[0], k[1], xi[0])
    return ca.vertcat(c, s)


def _v_entries(phi: SX) -> tuple[SX, SX]:
    """(sin φ/φ, (1 − cos φ)/φ) with their series near 0."""
    small = ca.fabs(phi) < 1e-4
    p2 = phi * phi
    a = ca.if_else(small, 1.0 - p2 / 6.0 + p2 * p2 / 120.0, ca.sin(phi) / phi)
    half = ca.sin(0.5 * phi)
    b = ca.if_else(small, phi / 2.0 - phi * p2 / 24.0, 2.0 * half * half / phi)  # no cancellation
    return a, b


def _se2_retract(k: SX, xi: SX) -> SX:
    x, y, c, s = k[0], k[1], k[2], k[3]
    a, b = _v_entries(xi[2])
    dx, dy = a * xi[0] - b * xi[1], b * xi[0] + a * xi[1]  # V(φ)·(ξ_x, ξ_y), body frame
    c1, s1 = _exp_rotate(c, s, xi[2])
    return ca.vertcat(x + c * dx - s * dy, y + s * dx + c * dy, c1, s1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.hypot(float(v[0]), float(v[1]))


SO2 = Space("SO(2)", 2, 1, _so2_retract, _unit)
"""Rotations as (c, s); tangent: ω."""
SE2 = Space("SE(2)", 4, 3, _se2_retract,
            lambda v: np.concatenate([v[:2], _unit(np.asarray(v[2:], dtype=float))]))
"""Poses as (x, y, c, s); tangent: (v_x, v_y, ω) in the body frame."""


def _names(name: str, parts: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{name}_{p}" for p in parts)


def so2_block(name: str, angle: float = 0.0) -> ParamBlock:
    """A rotation parameter starting at ``angle`` [rad] (coordinates ``<name>_c``, ``_s``)."""
    if not math.isfinite(angle):
        raise ProblemError(f"rotation parameter {name!r}: the angle must be finite")
    names = _names(name, ("c", "s"))
    return ParamBlock(names, SX.sym(name, 2), np.array([math.cos(angle), math.sin(angle)]),
                      SO2)


def se2_block(name: str, pose: Any = (0.0, 0.0, 0.0)) -> ParamBlock:
    """A pose parameter starting at ``pose`` = (x, y, θ) [m, m, rad].

    Coordinates ``<name>_x``, ``_y``, ``_c``, ``_s``.
    """
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ProblemError(f"pose parameter {name!r}: pose must be three finite numbers "
                           f"(x, y, θ), got {np.asarray(pose).tolist()}")
    names = _names(name, ("x", "y", "c", "s"))
    init = np.array([p[0], p[1], math.cos(p[2]), math.sin(p[2])])
    return ParamBlock(names, SX.sym(name, 4), init, SE2)


def rotation(q: SX) -> SX:
    """The 2×2 rotation matrix of an SO(2) (c, s) or SE(2) (x, y, c, s) parameter."""
    c, s = (q[0], q[1]) if q.numel() == 2 else (q[2], q[3])
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def inverse_apply(q: SX, p: SX) -> SX:
    """q⁻¹ ∘ p: the point p (world frame) in the frame of the pose q = (x, y, c, s)."""
    c, s = q[2], q[3]
    dx, dy = p[0] - q[0], p[1] - q[1]
    return ca.vertcat(c * dx + s * dy, -s * dx + c * dy)


def relative_heading(q: SX, heading: SX) -> tuple[SX, SX]:
    """Cos and sin of a world-frame heading [rad] in the frame of q (SO(2) or SE(2))."""
    c, s = (q[0], q[1]) if q.numel() == 2 else (q[2], q[3])
    ch, sh = ca.cos(heading), ca.sin(heading)
    return ch * c + sh * s, sh * c - ch * s


def off_group(space: Space, values: np.ndarray) -> float:
    """How far stored values are off their group: |c² + s² − 1| (0 for other spaces)."""
    if space is SO2:
        c, s = values[0], values[1]
    elif space is SE2:
        c, s = values[2], values[3]
    else:
        return 0.0
    return abs(float(c) * float(c) + float(s) * float(s) - 1.0)
