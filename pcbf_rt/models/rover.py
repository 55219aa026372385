"""A rover in clutter: a pose parameter q ∈ SE(2) and one separating hyperplane per obstacle.

State x = (x1, x2, x3, x4): position [m], speed [m/s], heading [rad]; inputs u = (u1, u2) ∈
[−1, 1]²: acceleration [m/s²] and steering (heading) rate [rad/s]. Dynamics (eq. 1):

    ẋ1 = x3 cos x4,   ẋ2 = x3 sin x4,   ẋ3 = u1,   ẋ4 = u2.

Lyapunov-like function, in the frame of a pose q = (t_q, R_q) ∈ SE(2) (ε = 0.01 m):

    p = R_qᵀ (x1 − t_q1, x2 − t_q2),   ψ = x4 − θ_q,
    V(q⁻¹ ∘ x) = √(p1² + 4 p2² + ε²) − ε + ½ x3² + 1 − cos ψ,

barrier h(x, k) = b − V(q⁻¹ ∘ x) (one piece of eq. 12), parameter k = (b, q, η_1..η_N) with
η_j = (n_j ∈ SO(2), c_j ∈ R) the hyperplane {y : n_jᵀ y = c_j}, and the ρ rows (eq. 13)

    ρ_b,min = b − b_min ≥ 0,   ρ_b,max = b_max − b ≥ 0,
    ρ_obs,j = n_jᵀ o_j − c_j − r_j ≥ 0          (disc j on the far side),
    ρ_set,j = c_j − σ_D(n_j) ≥ 0                 (D_h(k) on the near side),
    σ_D(n) = nᵀ t_q + a(b) √(m1² + m2²/4),  m = R_qᵀ n,  a(b) = √((b + ε)² − ε²),

σ_D the support function of the ellipse that contains the positions of D_h(k)
(docs/rover.md §2). α(y) = α_ρ(y) = 2y. b ≥ b_min > 0 keeps a′(b) = (b + ε)/a(b) finite;
b ≤ b_max = ½ keeps |x3| ≤ 1 on D_h(k), which makes h(·, k) a CBF for every k ∈ D_ρ
(docs/rover.md §3), so Proposition 1 applies. Position and heading of k move by the
exponential maps of SE(2) and SO(2) (:mod:`pcbf_rt.symbolic.lie`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError
from pcbf_rt.symbolic import Model
from pcbf_rt.symbolic.lie import inverse_apply, relative_heading, rotation

EPS = 0.01
"""ε of V's smoothed norm [m]."""


@dataclass(frozen=True)
class Field:
    """A field of disc obstacles.

    Attributes:
        centres: Centres o_j [m], shape (N, 2).
        radius: Radius r_j of every disc [m].
    """

    centres: FloatArray
    radius: float

    @property
    def n(self) -> int:
        """Number of obstacles N."""
        return int(self.centres.shape[0])

    def clearance(self, positions: FloatArray) -> FloatArray:
        """min_j ‖p − o_j‖ − r_j of each position, shape (T,) for positions (T, 2) [m]."""
        p = np.asarray(positions, dtype=float).reshape(-1, 2)
        d = np.linalg.norm(p[:, None, :] - self.centres[None, :, :], axis=2)
        return d.min(axis=1) - self.radius


def generate_field(seed: int, n: int, radius: float, box: Sequence[float], gap: float,
                   keep_clear: Sequence[Sequence[float]], clear: float,
                   tries: int = 100_000) -> Field:
    """Draw N disc centres uniformly in a box, by rejection (reproducible from ``seed``).

    Args:
        seed: Seed of NumPy's default generator.
        n: Number of discs N ≥ 1.
        radius: Disc radius r [m].
        box: (x_lo, x_hi, y_lo, y_hi) of the centres [m].
        gap: Least free space between two discs [m] (centres ≥ 2r + gap apart).
        keep_clear: Points (start, goal) no disc may come near, shape (P, 2) [m].
        clear: Least distance from those points to a disc's edge [m].
        tries: Draws before giving up.

    Returns:
        The field.

    Raises:
        ProblemError: If N discs do not fit (names the keys to change).
    """
    x_lo, x_hi, y_lo, y_hi = (float(v) for v in box)
    if not (x_lo < x_hi and y_lo < y_hi):
        raise ProblemError(f"field box {list(box)} is empty; allowed: x_lo < x_hi, y_lo < y_hi")
    rng = np.random.default_rng(seed)
    pts = np.asarray(keep_clear, dtype=float).reshape(-1, 2)
    out: list[FloatArray] = []
    for _ in range(tries):
        if len(out) == n:
            break
        c = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
        if np.any(np.linalg.norm(pts - c, axis=1) < radius + clear):
            continue
        if out and np.min(np.linalg.norm(np.array(out) - c, axis=1)) < 2 * radius + gap:
            continue
        out.append(c)
    if len(out) < n:
        raise ProblemError(f"only {len(out)} of n_obstacles = {n} discs of radius {radius} fit "
                           f"in the box {list(box)} with gap {gap}; allowed: fewer or smaller "
                           f"discs, a smaller gap or a larger field")
    return Field(np.array(out), float(radius))


def ellipse_radius(b: float | ca.SX, eps: float = EPS) -> float | ca.SX:
    """a(b) = √((b + ε)² − ε²): the ellipse p1² + 4p2² ≤ a² holds every position with V ≤ b."""
    return (b * (b + 2.0 * eps)) ** 0.5 if isinstance(b, ca.SX) else math.sqrt(b * (b + 2 * eps))


def support(n: FloatArray, q: FloatArray, b: float, eps: float = EPS) -> float:
    """σ_D(n) of the ellipse carried by q = (x, y, c, s) at level b (unit n, shape (2,))."""
    c, s = q[2], q[3]
    m1, m2 = c * n[0] + s * n[1], -s * n[0] + c * n[1]
    return float(n[0] * q[0] + n[1] * q[1]
                 + ellipse_radius(b, eps) * math.sqrt(m1 * m1 + 0.25 * m2 * m2))


def initial_planes(field: Field, q: FloatArray, b: float, eps: float = EPS
                   ) -> list[tuple[float, float]]:
    """(angle of n_j, c_j) of each hyperplane at k(0): n_j points from t_q to o_j, c_j halfway.

    Raises:
        ProblemError: If a disc meets the start set (no separating plane of that normal).
    """
    planes = []
    for j, o in enumerate(field.centres):
        d = o - q[:2]
        n = d / np.linalg.norm(d)
        lo, hi = support(n, q, b, eps), float(n @ o) - field.radius
        if not lo < hi:
            raise ProblemError(f"obstacle {j} at {o.tolist()} meets the start set D_h(k(0)); "
                               f"allowed: discs farther from the start or a smaller b0")
        planes.append((math.atan2(n[1], n[0]), 0.5 * (lo + hi)))
    return planes


def make_model(field: Field, *, start: Sequence[float] = (0.0, 0.0, 0.0), b0: float = 0.3,
               b_min: float = 0.05, b_max: float = 0.5, mu: float = 1.0,
               gamma: float = 2.0, eps: float = EPS) -> Model:
    """Build the rover's PCBF-QP (module doc; eq. 9 with one piece and 2 + 2N ρ rows).

    Args:
        field: The obstacles.
        start: Start pose (x1, x2, x4) [m, m, rad]; q(0) is this pose (the rover starts at rest).
        b0: b(0), in [b_min, b_max].
        b_min: Lower bound of b (> 0: keeps a′(b) finite).
        b_max: Upper bound of b (≤ ½: keeps |x3| ≤ 1 on D_h(k), docs/rover.md §3).
        mu: Weight μ on ‖k̇‖²_V (eq. 9).
        gamma: α(y) = α_ρ(y) = γ·y [1/s].
        eps: ε of V's smoothed norm [m].

    Returns:
        The model; its parameter's ``init`` is k(0).
    """
    if not (0.0 < b_min <= b0 <= b_max <= 0.5):
        raise ProblemError(f"need 0 < b_min ≤ b0 ≤ b_max ≤ 0.5, got b_min = {b_min}, b0 = {b0}, "
                           f"b_max = {b_max}")
    if not (math.isfinite(eps) and eps > 0):
        raise ProblemError(f"eps must be finite and > 0, got {eps}")
    pose = np.asarray(start, dtype=float).reshape(-1)
    if pose.shape != (3,) or not np.isfinite(pose).all():
        raise ProblemError(f"start must be (x1, x2, x4), three finite numbers, got {start}")
    m = Model("rover", mu=mu, alpha=gamma, alpha_rho=gamma)
    x = m.state("x1", "x2", "x3", "x4")
    u = m.input("u1", "u2", lo=-1.0, hi=1.0)
    m.dynamics(ca.vertcat(x[2] * ca.cos(x[3]), x[2] * ca.sin(x[3]), u[0], u[1]))
    b = m.param("b", init=b0)
    q = m.param_se2("q", pose=tuple(pose))
    q0 = np.array([pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2])])
    p = inverse_apply(q, x[:2])
    cos_psi, _ = relative_heading(q, x[3])
    V = ca.sqrt(p[0] ** 2 + 4.0 * p[1] ** 2 + eps**2) - eps + 0.5 * x[2] ** 2 + 1.0 - cos_psi
    m.barrier("h", b - V)
    m.rho("b_min", b - b_min)
    m.rho("b_max", b_max - b)
    a = ellipse_radius(b, eps)
    Rq = rotation(q)
    for j, ((angle, c0), o) in enumerate(zip(initial_planes(field, q0, b0, eps), field.centres,
                                             strict=True), start=1):
        n = m.param_so2(f"n{j}", angle)
        c = m.param(f"c{j}", init=c0)
        mm = Rq.T @ n
        m.rho(f"obs{j}", n[0] * o[0] + n[1] * o[1] - c - field.radius)
        m.rho(f"set{j}", c - (ca.dot(n, q[:2]) + a * ca.sqrt(mm[0] ** 2 + 0.25 * mm[1] ** 2)))
    return m


def violations(x: FloatArray, u: FloatArray, field: Field, tol: float = 1e-9) -> dict[str, int]:
    """Samples breaking each true safety limit.

    Args:
        x: States, shape (T, 4).
        u: Inputs, shape (T, 2) (NaN rows skipped).
        field: The obstacles.
        tol: Tolerance on each limit [m or 1].

    Returns:
        Counts for ``outside_obstacles`` (‖p − o_j‖ ≥ r_j) and ``|u|<=1``.
    """
    uu = u[~np.isnan(u[:, 0])]
    return {"outside_obstacles": int(np.sum(field.clearance(x[:, :2]) < -tol)),
            "|u|<=1": int(np.sum(np.abs(uu) > 1.0 + tol))}


def unfiltered(u_ref: Callable[[float, FloatArray], FloatArray], x0: Sequence[float],
               steps: int, dt: float) -> FloatArray:
    """States of the rover driven by u_ref alone (no filter), RK4 under held u.

    Args:
        u_ref: The reference law (t, x) → u, shape (2,).
        x0: Start state, shape (4,).
        steps: Number of steps.
        dt: Step [s].

    Returns:
        The states x(0..steps·dt), shape (steps + 1, 4).
    """
    from pcbf_rt.stepper import rk4_step

    def plant(t: float, x: FloatArray, u: FloatArray) -> FloatArray:
        return np.array([x[2] * math.cos(x[3]), x[2] * math.sin(x[3]), u[0], u[1]])

    out = np.empty((steps + 1, 4))
    out[0] = x0
    for i in range(steps):
        t = i * dt
        out[i + 1] = rk4_step(plant, t, out[i], np.clip(u_ref(t, out[i]), -1.0, 1.0), dt)
    return out
