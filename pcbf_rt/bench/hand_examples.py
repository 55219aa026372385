"""The leash and unicycle examples written by hand: their ``floor:daqp`` methods.

Each is the QP :mod:`pcbf_rt.bench.problems` declares, with the rows derived by hand and
computed inline in Python floats, solved against one warm ``daqp.Model``, with the library's
sample-exact rounds, guard and margin carry (:mod:`pcbf_rt.bench.hand_base`). Rows in the
library's order (inputs, pieces, ρ), z = (u, k̇), cost ‖u − u_ref‖² + μ‖k̇‖².

**Leash** (μ = 0.5, α(h) = 2h, α_ρ(ρ) = ρ), x, k ∈ R², d = x − k, h = 1 − ‖d‖²:

* rows 0, 1: |u_i| ≤ 1;
* row 2 (checked): −2dᵀu + 2dᵀk̇ ≥ −2h + s;
* rows 3–6: the rail k̇_x ≥ −k_x, −k̇_x ≥ −(3 − k_x), k̇_y ≥ −(0.5 + k_y),
  −k̇_y ≥ −(0.5 − k_y); linear in k under k⁺ = k + dt·k̇, so their truncation is rounding
  (≪ ε): the library's margins on them stay 0 and they never tighten, so they are not checked
  here;
* one step: x̂⁺ = x + dt·u (the RK4 step of ẋ = u is exact), D = (h(x̂⁺, k⁺) − h)/dt + 2h.

**Unicycle** (μ = 1, α(h) = 5h, α_ρ(ρ) = 2ρ), x = (p_x, p_y, θ), u = (v, ω), look-ahead point
l = p + 0.2(cos θ, sin θ), e = l − k, h = ‖e‖² − 1, centre c(t) = 0.8(cos 0.4t, sin 0.4t),
f = k − c, ρ = 0.25 − ‖f‖²:

* rows 0, 1: |v| ≤ 1, |ω| ≤ 3;
* row 2 (checked): 2eᵀ(cos θ, sin θ)·v + 0.4(e_y cos θ − e_x sin θ)·ω − 2eᵀk̇ ≥ −5h + s;
* row 3 (checked): −2fᵀk̇ ≥ −∂ρ/∂t − 2ρ + s, ∂ρ/∂t = 2fᵀċ;
* one step: x̂⁺ the classic RK4 step of (v cos θ, v sin θ, ω) under the held u (the library's
  formula), h at (x̂⁺, k⁺) and ρ at (k⁺, t + dt); the guard on ρ(k⁺, t + dt).
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.bench.hand_base import SampleExactFloor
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
        H, q, A, lo, hi = _buffers(7, 4, [1.0, 1.0, 0.5, 0.5])
        A[0, 0] = A[1, 1] = 1.0
        lo[0] = lo[1] = -1.0
        hi[0] = hi[1] = 1.0
        A[3, 2], A[4, 2], A[5, 3], A[6, 3] = 1.0, -1.0, 1.0, -1.0
        self.A, self.q = A, q
        super().__init__([0.0, 0.0], [2], H, q, A, lo, hi)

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
        h = self.h
        D = (1.0 - (ex * ex + ey * ey) - h) / dt + 2.0 * h
        a = self.a
        az = a[0] * u0 + a[1] * u1 + a[2] * kd[0] + a[3] * kd[1]
        return [D], [az - self.lo0 - D]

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


class UnicycleFloor(SampleExactFloor):
    """``floor:daqp`` of the unicycle scenario (module doc)."""

    n_u = 2

    def __init__(self, dt: float) -> None:
        """Allocate the rows once (the constant entries written here)."""
        self.dt = dt
        H, q, A, lo, hi = _buffers(4, 4, [1.0, 1.0, 1.0, 1.0])
        A[0, 0] = A[1, 1] = 1.0
        lo[0], hi[0], lo[1], hi[1] = -1.0, 1.0, -3.0, 3.0
        self.A, self.q = A, q
        super().__init__([0.8, 0.0], [2, 3], H, q, A, lo, hi)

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
        ex = xn[0] + 0.2 * math.cos(xn[2]) - kx
        ey = xn[1] + 0.2 * math.sin(xn[2]) - ky
        h, rho = self.h, self.rho
        Dh = (ex * ex + ey * ey - 1.0 - h) / dt + 5.0 * h
        Dr = (self._rho(kx, ky, self.t + dt) - rho) / dt + 2.0 * rho
        a2, a3 = self.a2, self.a3
        az2 = a2[0] * v + a2[1] * om + a2[2] * kd[0] + a2[3] * kd[1]
        az3 = a3[0] * kd[0] + a3[1] * kd[1]
        return [Dh, Dr], [az2 - self.lo0[0] - Dh, az3 - self.lo0[1] - Dr]

    def guard(self, k_next: list[float]) -> float:
        """ρ at (k⁺, t + dt)."""
        return self._rho(k_next[0], k_next[1], self.t + self.dt)
