"""The leash and unicycle examples written by hand: their ``floor:daqp`` methods.

Each is the QP :mod:`pcbf_rt.bench.problems` declares, with the rows derived by hand and
computed inline in Python floats, solved against one warm ``daqp.Model``, with the library's
sample-exact cuts, guard and margin carry (:mod:`pcbf_rt.bench.hand_base`). Rows in the
library's order (inputs, pieces, ρ, then the pool of cut rows), z = (u, k̇), cost
‖u − u_ref‖² + μ‖k̇‖². The gradients ∂D/∂z of the cuts are derived by hand (forward mode
through the RK4 step).

**Leash** (μ = 0.5, α(h) = 2h, α_ρ(ρ) = ρ), x, k ∈ R², d = x − k, h = 1 − ‖d‖²:

* rows 0, 1: |u_i| ≤ 1;
* row 2 (checked): −2dᵀu + 2dᵀk̇ ≥ −2h + s;
* rows 3–6: the rail k̇_x ≥ −k_x, −k̇_x ≥ −(3 − k_x), k̇_y ≥ −(0.5 + k_y),
  −k̇_y ≥ −(0.5 − k_y); affine in k, so under k⁺ = k + dt·k̇ they are exact by construction
  (the library does not check them, and neither does the floor);
* one step: x̂⁺ = x + dt·u (the RK4 step of ẋ = u is exact), D = (h(x̂⁺, k⁺) − h)/dt + 2h;
  with e⁺ = x̂⁺ − k⁺, ∂D/∂u = −2e⁺ and ∂D/∂k̇ = 2e⁺;
* rows 7–12: the pool of ROUNDS × 1 cut rows.

**Unicycle** (μ = 1, α(h) = 5h, α_ρ(ρ) = 2ρ), x = (p_x, p_y, θ), u = (v, ω), look-ahead point
l = p + 0.2(cos θ, sin θ), e = l − k, h = ‖e‖² − 1, centre c(t) = 0.8(cos 0.4t, sin 0.4t),
f = k − c, ρ = 0.25 − ‖f‖²:

* rows 0, 1: |v| ≤ 1, |ω| ≤ 3;
* row 2 (checked): 2eᵀ(cos θ, sin θ)·v + 0.4(e_y cos θ − e_x sin θ)·ω − 2eᵀk̇ ≥ −5h + s;
* row 3 (checked): −2fᵀk̇ ≥ −∂ρ/∂t − 2ρ + s, ∂ρ/∂t = 2fᵀċ;
* one step: x̂⁺ the classic RK4 step of (v cos θ, v sin θ, ω) under the held u (the library's
  formula), h at (x̂⁺, k⁺) and ρ at (k⁺, t + dt); the guard on ρ(k⁺, t + dt);
* gradients, with e⁺ = l(x̂⁺) − k⁺ and f⁺ = k⁺ − c(t + dt): ∂D_h/∂(v, ω) = 2e⁺ᵀ∂l(x̂⁺)/∂(v, ω)/dt
  (:func:`unicycle_rk4_jacobian`), ∂D_h/∂k̇ = −2e⁺, ∂D_ρ/∂u = 0, ∂D_ρ/∂k̇ = −2f⁺;
* rows 4–15: the pool of ROUNDS × 2 cut rows.
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.bench.hand_base import SampleExactFloor, pool_size
from pcbf_rt.constraints.base import FloatArray

_NINF = -math.inf


def _buffers(n_rows: int, n_z: int, weights: list[float]) -> tuple[FloatArray, ...]:
    H = np.diag([2.0 * w for w in weights])
    return H, np.zeros(n_z), np.zeros((n_rows, n_z)), np.full(n_rows, _NINF), \
        np.full(n_rows, math.inf)


class LeashFloor(SampleExactFloor):
    """``floor:daqp`` of the leash scenario (module doc)."""

    n_u = 2

    def __init__(self, dt: float) -> None:
        """Allocate the rows once (the constant entries written here)."""
        self.dt = dt
        H, q, A, lo, hi = _buffers(7 + pool_size(1), 4, [1.0, 1.0, 0.5, 0.5])
        A[0, 0] = A[1, 1] = 1.0
        lo[0] = lo[1] = -1.0
        hi[0] = hi[1] = 1.0
        A[3, 2], A[4, 2], A[5, 3], A[6, 3] = 1.0, -1.0, 1.0, -1.0
        self.A, self.q = A, q
        # the barrier's D is not affine in z (φ is quadratic in x̂⁺ = x + dt·u): cuts overshoot
        super().__init__([0.0, 0.0], [2], H, q, A, lo, hi, affine=[False])

    def fill(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray | None) -> None:
        """Barrier row, rail rows and q."""
        px, py = x.tolist()
        kx, ky = self.k
        dx, dy = px - kx, py - ky
        h = 1.0 - (dx * dx + dy * dy)
        self.x, self.h = (px, py), h
        A, lo = self.A, self.lo
        self.a = a = (-2.0 * dx, -2.0 * dy, 2.0 * dx, 2.0 * dy)
        A[2] = a
        self.lo0 = -(2.0 * h)
        lo[2] = self.lo0 + self.s[0]
        lo[3], lo[4], lo[5], lo[6] = -kx, -(3.0 - kx), -(0.5 + ky), -(0.5 - ky)
        self.q[0], self.q[1] = -2.0 * float(u_ref[0]), -2.0 * float(u_ref[1])

    def one_step(self, z: FloatArray, kd: list[float]) -> tuple[list[float], list[float]]:
        """D and E of the barrier row."""
        dt = self.dt
        u0, u1 = float(z[0]), float(z[1])
        px, py = self.x
        kx, ky = self.k
        xn, yn = px + dt * u0, py + dt * u1
        self.xn = (xn, yn)
        ex, ey = xn - (kx + dt * kd[0]), yn - (ky + dt * kd[1])
        self.e_next = (ex, ey)
        h = self.h
        D = (1.0 - (ex * ex + ey * ey) - h) / dt + 2.0 * h
        a = self.a
        az = a[0] * u0 + a[1] * u1 + a[2] * kd[0] + a[3] * kd[1]
        return [D], [az - self.lo0 - D]

    def cut(self) -> list[list[float]]:
        """∂D/∂(u, k̇) of the barrier row: (−2e⁺, 2e⁺), e⁺ = x̂⁺ − k⁺ of the last one step."""
        ex, ey = self.e_next
        return [[-2.0 * ex, -2.0 * ey, 2.0 * ex, 2.0 * ey]]

    def guard(self, k_next: list[float]) -> float:
        """The smallest rail margin at k⁺."""
        kx, ky = k_next
        return min(kx, 3.0 - kx, 0.5 + ky, 0.5 - ky)


def unicycle_rk4(x: tuple[float, float, float], v: float, om: float, dt: float
                 ) -> tuple[float, float, float]:
    """One classic RK4 step of the unicycle under held (v, ω), the model's x̂⁺.

    Stages k1…k4 of (v cos θ, v sin θ, ω) at θ, θ + ½dt·ω, θ + ½dt·ω, θ + dt·ω (the positions
    do not enter), then x + dt/6·(k1 + 2k2 + 2k3 + k4).
    """
    px, py, th = x
    cos, sin = math.cos, math.sin
    a0, a1 = v * cos(th), v * sin(th)
    t1 = th + 0.5 * dt * om
    b0, b1 = v * cos(t1), v * sin(t1)
    t2 = th + 0.5 * dt * om
    c0, c1 = v * cos(t2), v * sin(t2)
    t3 = th + dt * om
    d0, d1 = v * cos(t3), v * sin(t3)
    w = dt / 6.0
    return (px + w * (a0 + 2.0 * b0 + 2.0 * c0 + d0), py + w * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            th + w * (om + 2.0 * om + 2.0 * om + om))


def unicycle_rk4_jacobian(x: tuple[float, float, float], v: float, om: float, dt: float
                          ) -> tuple[tuple[float, float], tuple[float, float],
                                     tuple[float, float]]:
    """∂x̂⁺/∂(v, ω) of :func:`unicycle_rk4`: rows (p_x, p_y, θ), columns (v, ω).

    Forward mode through the stages: stage i's heading θ_i = θ + c_i·dt·ω (c = 0, ½, ½, 1)
    moves with ω by c_i·dt, so ∂(v cos θ_i)/∂ω = −v sin θ_i·c_i·dt, and θ⁺ = θ + dt·ω.
    """
    th = x[2]
    cos, sin = math.cos, math.sin
    t1 = th + 0.5 * dt * om
    t3 = th + dt * om
    c0, c1, c3 = cos(th), cos(t1), cos(t3)
    s0, s1, s3 = sin(th), sin(t1), sin(t3)
    w = dt / 6.0
    h = 0.5 * dt
    return ((w * (c0 + 4.0 * c1 + c3), w * v * (-4.0 * s1 * h - s3 * dt)),
            (w * (s0 + 4.0 * s1 + s3), w * v * (4.0 * c1 * h + c3 * dt)),
            (0.0, 6.0 * w))


class UnicycleFloor(SampleExactFloor):
    """``floor:daqp`` of the unicycle scenario (module doc)."""

    n_u = 2

    def __init__(self, dt: float) -> None:
        """Allocate the rows once (the constant entries written here)."""
        self.dt = dt
        H, q, A, lo, hi = _buffers(4 + pool_size(2), 4, [1.0, 1.0, 1.0, 1.0])
        A[0, 0] = A[1, 1] = 1.0
        lo[0], hi[0], lo[1], hi[1] = -1.0, 1.0, -3.0, 3.0
        self.A, self.q = A, q
        # neither D is affine in z (the RK4 step of the heading; ρ quadratic in k⁺)
        super().__init__([0.8, 0.0], [2, 3], H, q, A, lo, hi, affine=[False, False])

    def _rho(self, kx: float, ky: float, t: float) -> float:
        fx, fy = kx - 0.8 * math.cos(0.4 * t), ky - 0.8 * math.sin(0.4 * t)
        return 0.25 - (fx * fx + fy * fy)

    def fill(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray | None) -> None:
        """Barrier row, ρ row and q."""
        px, py, th = x.tolist()
        kx, ky = self.k
        c, s = math.cos(th), math.sin(th)
        ex, ey = px + 0.2 * c - kx, py + 0.2 * s - ky
        h = ex * ex + ey * ey - 1.0
        st, ct = math.sin(0.4 * t), math.cos(0.4 * t)
        fx, fy = kx - 0.8 * ct, ky - 0.8 * st
        rho = 0.25 - (fx * fx + fy * fy)
        rho_t = 2.0 * fx * (-0.32 * st) + 2.0 * fy * (0.32 * ct)
        A, lo = self.A, self.lo
        self.a2 = a2 = (2.0 * ex * c + 2.0 * ey * s, 0.4 * (ey * c - ex * s), -2.0 * ex,
                        -2.0 * ey)
        self.a3 = a3 = (-2.0 * fx, -2.0 * fy)
        A[2] = a2
        A[3, 2:] = a3
        self.lo0 = (-(5.0 * h), -rho_t - 2.0 * rho)
        lo[2] = self.lo0[0] + self.s[0]
        lo[3] = self.lo0[1] + self.s[1]
        self.x, self.h, self.rho = (px, py, th), h, rho
        self.q[0], self.q[1] = -2.0 * float(u_ref[0]), -2.0 * float(u_ref[1])

    def one_step(self, z: FloatArray, kd: list[float]) -> tuple[list[float], list[float]]:
        """D and E of the barrier and ρ rows."""
        dt = self.dt
        v, om = float(z[0]), float(z[1])
        xn = unicycle_rk4(self.x, v, om, dt)
        self.xn = xn
        kx, ky = self.k[0] + dt * kd[0], self.k[1] + dt * kd[1]
        c, s = math.cos(xn[2]), math.sin(xn[2])
        ex = xn[0] + 0.2 * c - kx
        ey = xn[1] + 0.2 * s - ky
        self.at = (v, om, c, s, ex, ey, kx, ky)
        h, rho = self.h, self.rho
        Dh = (ex * ex + ey * ey - 1.0 - h) / dt + 5.0 * h
        Dr = (self._rho(kx, ky, self.t + dt) - rho) / dt + 2.0 * rho
        a2, a3 = self.a2, self.a3
        az2 = a2[0] * v + a2[1] * om + a2[2] * kd[0] + a2[3] * kd[1]
        az3 = a3[0] * kd[0] + a3[1] * kd[1]
        return [Dh, Dr], [az2 - self.lo0[0] - Dh, az3 - self.lo0[1] - Dr]

    def cut(self) -> list[list[float]]:
        """∂D/∂(v, ω, k̇) of the barrier and ρ rows at the last one step (module doc)."""
        dt = self.dt
        v, om, c, s, ex, ey, kx, ky = self.at
        (xv, xw), (yv, yw), (_, tw) = unicycle_rk4_jacobian(self.x, v, om, dt)
        lw_x, lw_y = xw - 0.2 * s * tw, yw + 0.2 * c * tw  # ∂l(x̂⁺)/∂ω
        t = self.t + dt
        fx, fy = kx - 0.8 * math.cos(0.4 * t), ky - 0.8 * math.sin(0.4 * t)
        return [[2.0 * (ex * xv + ey * yv) / dt, 2.0 * (ex * lw_x + ey * lw_y) / dt,
                 -2.0 * ex, -2.0 * ey],
                [0.0, 0.0, -2.0 * fx, -2.0 * fy]]

    def guard(self, k_next: list[float]) -> float:
        """ρ at (k⁺, t + dt)."""
        return self._rho(k_next[0], k_next[1], self.t + self.dt)
