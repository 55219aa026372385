"""Constraining a linear system with LMI parameter constraints (paper §4.2, eqs. 15–25).

    ẋ = Ax + Bu,  A = [[0, 1], [0, 0]],  B = [0, 1]ᵀ,  u ∈ [−1, 1]      (eq. 15)
    goal |x1| ≤ 1 (eq. 16),  u_ref(t) = 0.5 + cos 6t,  t ∈ [0, 2.5],  x(0) = 0
    h(x, k) = b − ½ xᵀPx                                                (eq. 17)
    R1 = −P(A − BK) − (A − BK)ᵀP ⪰ 0                                     (eq. 20)
    R2 = P − 2b KᵀK ⪰ 0                                                  (eq. 22)
    R3 = P − diag(2b, 0) ⪰ 0                                             (eq. 24)

Parameter packing (``PARAM_NAMES``, via :class:`pcbf_rt.matrix.MatrixPacking`):
k = (b, P11, P12, P22, K1, K2) — b, the free upper-triangle entries of P (P12 is both
off-diagonal entries) and K = [K1, K2]. k(0) = (b0, P, K) with P, K from LQR for the weights
(Q, R) (default Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3]); P solves the Riccati
equation AᵀP + PA − PBR⁻¹BᵀP + Q = 0 so R1(k0) = Q + KᵀRK ≻ 0.

Why D_h(k) stays inside |x1| ≤ 1: R3 ⪰ 0 gives b·x1² ≤ ½xᵀPx, so h ≥ 0 implies x1² ≤ 1; and
R3 ⪰ 0 ⇔ 2b (P⁻¹)₁₁ ≤ 1, i.e. the ellipse's x1-extent √(2b (P⁻¹)₁₁) is ≤ 1.

Sampled-data barrier row (design §3, §5). The published row (eq. 9) is a continuous-time
condition; at x = 0 it does not see u at all (∂h/∂x = 0), so one held step of u = 1 already
drives h = b − ½dt²·P22 < 0 when b = 1e-6 (measured: h down to −1.4e-3 at dt = 1e-2). The row
used here is a *sufficient condition for h⁺ ≥ h − dt·α(h)* under zero-order hold of u and the
Euler step k⁺ = k + dt·k̇. The plant step is exact: x⁺ = a + f·u with a = (x1 + dt·x2, x2) and
f = (½dt², dt). With P⁺ = P + dt·Ṗ,

    h⁺ = b + dt·ḃ − ½aᵀP⁺a − u·aᵀP⁺f − ½u²·fᵀP⁺f,

and three bounds make it linear in z = (u, k̇): (i) −½u²fᵀP⁺f ≥ −½ū²fᵀP⁺f (u² ≤ ū², and
fᵀP⁺f ≥ 0 because the guard keeps R3(k⁺) ⪰ 0); (ii) the bilinear −dt·u·aᵀṖf ≥ −dt·ū·κ·Σ_l
|aᵀE_l f| under the rate limit |Ṗ_l| ≤ κ (:class:`RateLimit`, hard rows that k̇ = 0 always
satisfies); (iii) the rest is exactly linear. Dividing by dt, the row is

    ḃ − ½Σ_l Ṗ_l (aᵀE_l a + ū² fᵀE_l f) − u·aᵀPf/dt
        ≥ (h − b − dt·α(h) + ½aᵀPa + ½ū²fᵀPf)/dt + ū·κ·Σ_l |aᵀE_l f|,

which tends to eq. 9 as dt → 0. One row (not one per sign of aᵀṖf): near-duplicate rows broke
OSQP's polishing and DAQP's active set in measurements (``docs/lmi.md``).

Defaults (measured in ``docs/lmi.md``): μ = 0.2, γ_h = γ_R = 5, κ = 5, ten refinement rows
per LMI. Tracking RMS(u − clip(u_ref)) is smallest near μ ≈ 0.2 (0.379 at dt = 1e-2): a small μ
lets the ellipse grow fast, the state runs to |x1| ≈ 1 and must then brake against u_ref for
the rest of the horizon (RMS 0.73 at μ = 0.001).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from pcbf_rt.classk import Linear
from pcbf_rt.constraints.barrier import BarrierPiece, MinBarrier
from pcbf_rt.constraints.base import BoolArray, FloatArray, Layout, RowBlock, StepContext
from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.constraints.lmi import DEFAULT_N_REFINE, LmiRows, MatrixConstraint
from pcbf_rt.constraints.matrix_constraint import write2
from pcbf_rt.errors import ModelError, ProblemError
from pcbf_rt.matrix import MatrixPacking
from pcbf_rt.problem import Problem
from pcbf_rt.signals import Signal, SinusoidSum

X0: tuple[float, float] = (0.0, 0.0)
"""Initial state x(0) (paper §4.2)."""
HORIZON: float = 2.5
"""Final time [s] (paper §4.2)."""
PACKING = MatrixPacking().scalar("b").symmetric("P", 2).general("K", 1, 2)
"""k = (b, P11, P12, P22, K1, K2)."""
PARAM_NAMES: tuple[str, ...] = ("b", "P11", "P12", "P22", "K1", "K2")
"""Names of k's coordinates, in packing order."""

DEFAULT_MU = 0.2
DEFAULT_GAMMA_H = 5.0
DEFAULT_GAMMA_R = 5.0
DEFAULT_RATE_LIMIT = 5.0

A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])
_R3_DERIVS = (-2.0, 0.0, 0.0,  1.0, 0.0, 0.0,  0.0, 1.0, 0.0,  0.0, 0.0, 1.0,
              0.0, 0.0, 0.0,  0.0, 0.0, 0.0)
"""∂R3/∂k_l as (d11, d12, d22) for l = b, P11, P12, P22, K1, K2 (constant)."""


class _Float2Lmi(MatrixConstraint):
    """A 2×2 LMI defined by its float methods ``value2`` and ``evaluate2``."""

    size = 2

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write R(k) into ``R``."""
        r11, r12, r22 = self.value2(k.tolist(), t)
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = r11, r12, r12, r22

    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """R and ∂R/∂k (:meth:`evaluate2`) into the arrays."""
        write2(self.evaluate2(k.tolist(), t), R, dR)


class LyapunovLmi(_Float2Lmi):
    """R1 = −P(A − BK) − (A − BK)ᵀP (eq. 20): V = ½xᵀPx decreases under u = −Kx.

    With P = [[p1, p2], [p2, p3]] and K = [k1, k2], A − BK = [[0, 1], [−k1, −k2]] and

        R1 = [[2p2k1, −p1 + p2k2 + p3k1], [·, −2p2 + 2p3k2]],

    bilinear in (P, K); its derivatives along the packed coordinates are written in closed
    form (checked against :class:`pcbf_rt.matrix.DualMatrix` and finite differences).
    """

    depends_on = (1, 2, 3, 4, 5)

    def __init__(self, name: str = "R1") -> None:
        self.name = name

    def value2(self, k: list[float], t: float) -> tuple[float, float, float]:
        """R1(k) as (r11, r12, r22)."""
        _, p1, p2, p3, k1, k2 = k
        return 2.0 * p2 * k1, -p1 + p2 * k2 + p3 * k1, 2.0 * (p3 * k2 - p2)

    def evaluate2(self, k: list[float], t: float) -> tuple[float, ...]:
        """R1 and ∂R1/∂k = −(E_l A_cl + A_clᵀE_l) for P, P B F_l + (P B F_l)ᵀ for K."""
        _, _, p2, p3, k1, k2 = k
        return (*self.value2(k, t),
                0.0, 0.0, 0.0,                      # b
                0.0, -1.0, 0.0,                     # P11
                2.0 * k1, k2, -2.0,                 # P12
                0.0, k1, 2.0 * k2,                  # P22
                2.0 * p2, p3, 0.0,                  # K1
                0.0, p2, 2.0 * p3)                  # K2


class InputLmi(_Float2Lmi):
    """R2 = P − 2b KᵀK (eq. 22): |Kx| ≤ 1 on D_h(k), so u = −Kx is admissible there.

    Cubic in k through 2b·KᵀK: ∂/∂b = −2KᵀK, ∂/∂P_l = E_l, ∂/∂K_l = −2b(KᵀF_l + F_lᵀK).
    """


    def __init__(self, name: str = "R2") -> None:
        self.name = name

    def value2(self, k: list[float], t: float) -> tuple[float, float, float]:
        """R2(k) as (r11, r12, r22)."""
        b, p1, p2, p3, k1, k2 = k
        return p1 - 2.0 * b * k1 * k1, p2 - 2.0 * b * k1 * k2, p3 - 2.0 * b * k2 * k2

    def evaluate2(self, k: list[float], t: float) -> tuple[float, ...]:
        """R2 and its derivatives (class doc)."""
        b, _, _, _, k1, k2 = k
        e12, f12 = -2.0 * b * k2, -2.0 * b * k1
        return (*self.value2(k, t),
                -2.0 * k1 * k1, -2.0 * k1 * k2, -2.0 * k2 * k2,   # b
                1.0, 0.0, 0.0,                                    # P11
                0.0, 1.0, 0.0,                                    # P12
                0.0, 0.0, 1.0,                                    # P22
                -4.0 * b * k1, e12, 0.0,                          # K1
                0.0, f12, -4.0 * b * k2)                          # K2


class StateLmi(_Float2Lmi):
    """R3 = P − diag(2b, 0) (eq. 24): D_h(k) ⊆ {|x1| ≤ 1}; affine in k."""

    depends_on = (0, 1, 2, 3)

    def __init__(self, name: str = "R3") -> None:
        self.name = name

    def value2(self, k: list[float], t: float) -> tuple[float, float, float]:
        """R3(k) as (r11, r12, r22)."""
        b, p1, p2, p3 = k[:4]
        return p1 - 2.0 * b, p2, p3

    def evaluate2(self, k: list[float], t: float) -> tuple[float, ...]:
        """R3 and its constant derivatives."""
        return (*self.value2(k, t), *_R3_DERIVS)


def _h(x0: float, x1: float, b: float, p1: float, p2: float, p3: float) -> float:
    """Return h = b − ½xᵀPx (eq. 17) on floats."""
    return b - 0.5 * (p1 * x0 * x0 + 2.0 * p2 * x0 * x1 + p3 * x1 * x1)


class EllipseBarrier(BarrierPiece):
    """h = b − ½xᵀPx (eq. 17) with the sampled-data row of the module doc.

    Attributes:
        sampled: Use the sampled-data row (True) or the published row of eq. 9 (False).
        rate_limit: κ, the bound |Ṗ_l| ≤ κ that :class:`RateLimit` imposes [1/s].
    """

    def __init__(self, u_min: float, u_max: float, rate_limit: float, *,
                 sampled: bool = True) -> None:
        self.name = "h"
        self.u_abs = max(abs(u_min), abs(u_max))
        self.rate_limit = rate_limit
        self.sampled = sampled
        self.uses_dynamics = not sampled
        self.writes_finite = sampled
        """The sampled-data row checks its own numbers (fill_rows raises ModelError)."""

    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h(x, k) = b − ½xᵀPx."""
        x0, x1 = x.tolist()
        b, p1, p2, p3 = k.tolist()[:4]
        return _h(x0, x1, b, p1, p2, p3)

    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h/∂x = −Px."""
        return np.array([-(k[1] * x[0] + k[2] * x[1]), -(k[2] * x[0] + k[3] * x[1])])

    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h/∂k = (1, −½x1², −x1x2, −½x2², 0, 0)."""
        return np.array([1.0, -0.5 * x[0] * x[0], -x[0] * x[1], -0.5 * x[1] * x[1], 0.0, 0.0])

    def fill_alone(self, ctx: StepContext, group: MinBarrier, A: FloatArray, lo: FloatArray,
                   hi: FloatArray) -> float:
        """Compute h and write the sampled-data row in one pass on floats (its only piece)."""
        if not self.sampled:
            return BarrierPiece.fill_alone(self, ctx, group, A, lo, hi)
        x0, x1 = ctx.xs
        b, p1, p2, p3 = ctx.ks[:4]
        h = _h(x0, x1, b, p1, p2, p3)
        if not math.isfinite(h):
            raise ModelError(self.name, f"value is not finite ({h})")
        self._sampled_row(ctx, h, group, A, lo)
        return h

    def fill_rows(self, ctx: StepContext, h: float, imposed: bool, group: MinBarrier,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Write the sampled-data row (or the published row when ``sampled`` is False)."""
        if not self.sampled or not imposed:
            BarrierPiece.fill_rows(self, ctx, h, imposed, group, A, lo, hi)
            return
        self._sampled_row(ctx, h, group, A, lo)

    def _sampled_row(self, ctx: StepContext, h: float, group: MinBarrier, A: FloatArray,
                     lo: FloatArray) -> None:
        """The sampled-data row on floats (the hot path; formulas of the class doc)."""
        dt = ctx.dt
        x0, x1 = ctx.xs
        b, p1, p2, p3 = ctx.ks[:4]
        a0, a1 = x0 + dt * x1, x1                     # x⁺ = a + f·u exactly (eq. 15, ZOH)
        f0, f1 = 0.5 * dt * dt, dt
        ua, kappa = self.u_abs, self.rate_limit
        alpha = group.alpha
        a_h = alpha.gamma * h if type(alpha) is Linear else alpha(h)
        aPa = p1 * a0 * a0 + 2.0 * p2 * a0 * a1 + p3 * a1 * a1
        aPf = p1 * a0 * f0 + p2 * (a0 * f1 + a1 * f0) + p3 * a1 * f1
        fPf = p1 * f0 * f0 + 2.0 * p2 * f0 * f1 + p3 * f1 * f1
        uu = ua * ua
        c_u = -aPf / dt
        # −½(aᵀE_l a + ū² fᵀE_l f) for l = P11, P12, P22
        c1 = -0.5 * (a0 * a0 + uu * f0 * f0)
        c2 = -(a0 * a1 + uu * f0 * f1)
        c3 = -0.5 * (a1 * a1 + uu * f1 * f1)
        # reserve for −dt·u·aᵀṖf with |u| ≤ ū, |Ṗ_l| ≤ κ: ū κ Σ_l |aᵀE_l f|
        w1 = abs(a0 * f0) + abs(a0 * f1 + a1 * f0) + abs(a1 * f1)
        lo0 = (h - b - dt * a_h + 0.5 * aPa + 0.5 * uu * fPf) / dt + ua * kappa * w1
        if not math.isfinite(lo0 + c_u + c1 + c2 + c3):  # overflow, or a user α(h)
            raise ModelError(self.name, f"sampled-data row not finite or overflowing (coefficients "
                             f"{[c_u, 1.0, c1, c2, c3]}, lower bound {lo0})")
        row = A[0]
        row[0], row[1], row[2], row[3], row[4] = c_u, 1.0, c1, c2, c3
        lo[0] = lo0


class RateLimit(RowBlock):
    """Hard rows |Ṗ_l| ≤ κ on the P-coordinates of k̇ (the sampled-data row's trust region).

    k̇ = 0 satisfies them, so they never make a step infeasible; they are not soft.
    """

    constant = True

    def __init__(self, kappa: float) -> None:
        self.name = "rate_limit"
        self.uses_dynamics = False
        self.n_rows = 3
        self.kappa = kappa

    def pattern(self, layout: Layout) -> BoolArray:
        """Row i touches the k̇ column of P's i-th coordinate."""
        mask = np.zeros((3, layout.n_z), dtype=bool)
        for i in range(3):
            mask[i, layout.n_u + 1 + i] = True
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Write the constant rows."""
        super().bind(A, lo, hi)
        m = A.shape[1] - PACKING.dim
        for i in range(3):
            A[i, m + 1 + i] = 1.0
        lo[:] = -self.kappa
        hi[:] = self.kappa

    def fill(self, ctx: StepContext) -> None:
        """Nothing to refresh: the rows are constant."""


def lqr(Q: object = None, R: object = None) -> tuple[FloatArray, FloatArray]:
    """Continuous-time LQR of (A, B): the Riccati solution P and the gain K = R⁻¹BᵀP.

    Args:
        Q: State weight, shape (2, 2), SPD (default I).
        R: Input weight, scalar or shape (1, 1), > 0 (default 1).

    Returns:
        (P, K) with shapes (2, 2) and (1, 2).
    """
    Qm = np.eye(2) if Q is None else np.asarray(Q, dtype=np.float64).reshape(2, 2)
    Rm = np.eye(1) if R is None else np.asarray(R, dtype=np.float64).reshape(1, 1)
    P = scipy.linalg.solve_continuous_are(A, B, Qm, Rm)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(Rm, B.T @ P)
    return P, K


def reference() -> Signal:
    """The paper's reference input u_ref(t) = 0.5 + cos 6t."""
    return SinusoidSum(0.5, (1.0,), (6.0,))


def make_problem(
    *,
    mu: float = DEFAULT_MU,
    gamma_h: float = DEFAULT_GAMMA_H,
    gamma_R: float = DEFAULT_GAMMA_R,
    n_refine: int = DEFAULT_N_REFINE,
    predict: bool = True,
    lqr_Q: object = None,
    lqr_R: object = None,
    b0: float = 1e-6,
    sampled: bool = True,
    rate_limit: float = DEFAULT_RATE_LIMIT,
) -> Problem:
    """Build the §4.2 PCBF-QP with the three LMIs as eigen-cut rows.

    Args:
        mu: Weight μ on ‖k̇‖².
        gamma_h: Gain of α(h) = γ_h·h [1/s].
        gamma_R: Gain of the LMI condition Ṙ + γ_R R ⪰ 0 (eq. 25) [1/s].
        n_refine: Refinement rows per LMI.
        predict: Predicted cut per LMI (``LmiRows``, the default; docs/lmi.md §2).
        lqr_Q: LQR state weight for k(0) (default I).
        lqr_R: LQR input weight for k(0) (default 1).
        b0: Initial b (paper: 1e-6).
        sampled: Sampled-data barrier row (default) or the published row of eq. 9.
        rate_limit: κ of the rate limit |Ṗ_l| ≤ κ [1/s] (module doc).

    Returns:
        The problem; ``problem.k0`` = (b0, P, K) from LQR.

    Raises:
        ProblemError: For a non-positive or non-finite rate limit or b0 (other settings are
            checked by :class:`~pcbf_rt.problem.Problem` and the row blocks).
    """
    if not (math.isfinite(rate_limit) and rate_limit > 0):
        raise ProblemError(f"rate_limit must be finite and > 0 [1/s], got {rate_limit!r}")
    if not (math.isfinite(b0) and b0 > 0):
        raise ProblemError(f"b0 must be finite and > 0, got {b0!r}")
    P0, K0 = lqr(lqr_Q, lqr_R)
    k0 = PACKING.pack(b=b0, P=P0, K=K0)
    piece = EllipseBarrier(-1.0, 1.0, rate_limit, sampled=sampled)
    lmis = LmiRows([LyapunovLmi(), InputLmi(), StateLmi()], gamma_R, n_refine=n_refine,
                   predict=predict)
    return Problem(
        f=lambda x: A @ x, g=lambda x: B, n_x=2, inputs=InputPolytope.box(-1.0, 1.0),
        params=PACKING.dim, barrier=[piece], blocks=[lmis, RateLimit(rate_limit)], mu=mu,
        alpha=gamma_h, k0=k0,
        state_names=("x1", "x2"), input_names=("u",), param_names=PARAM_NAMES, name="lmi")


def violations(t: FloatArray, x: FloatArray, u: FloatArray, tol: float = 1e-9
               ) -> dict[str, int]:
    """Count samples breaking the safety limits of §4.2 (eq. 16 and the input bound).

    Args:
        t: Sample times [s], shape (N,).
        x: States, shape (N, 2).
        u: Inputs, shape (N, 1) (NaN rows are skipped).
        tol: Tolerance on each limit.

    Returns:
        Counts for ``|x1|<=1`` and ``|u|<=1``.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(len(x), -1)
    uu = u[~np.isnan(u[:, 0]), 0]
    return {"|x1|<=1": int(np.sum(np.abs(x[:, 0]) > 1.0 + tol)),
            "|u|<=1": int(np.sum(np.abs(uu) > 1.0 + tol))}


def ellipse(k: FloatArray) -> tuple[float, FloatArray]:
    """Return (b, P) so that D_h(k) = {x : ½ xᵀPx ≤ b}, for plotting (Fig. 5).

    Args:
        k: Parameter, shape (6,).

    Returns:
        b and P (shape (2, 2)).
    """
    k = np.asarray(k, dtype=np.float64)
    return float(k[0]), PACKING.field("P").get(k)


def x1_extent(k: FloatArray) -> float:
    """Half-width √(2b (P⁻¹)₁₁) of D_h(k) along x1 (≤ 1 ⇔ R3 ⪰ 0 for P ≻ 0); NaN if P ⊁ 0."""
    b, P = ellipse(k)
    if b < 0 or np.linalg.eigvalsh(P)[0] <= 0:
        return math.nan
    return math.sqrt(2.0 * b * np.linalg.inv(P)[0, 0])
