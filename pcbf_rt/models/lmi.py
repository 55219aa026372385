"""Constraining a linear system with LMI parameter constraints (paper §4.2, eqs. 15–25).

    ẋ = Ax + Bu,  A = [[0, 1], [0, 0]],  B = [0, 1]ᵀ,  u ∈ [−1, 1]      (eq. 15)
    goal |x1| ≤ 1 (eq. 16),  u_ref(t) = 0.5 + cos 6t,  t ∈ [0, 2.5],  x(0) = 0
    h(x, k) = b − ½ xᵀPx                                                (eq. 17)
    R1 = −P(A − BK) − (A − BK)ᵀP ⪰ 0                                     (eq. 20)
    R2 = P − 2b KᵀK ⪰ 0                                                  (eq. 22)
    R3 = P − diag(2b, 0) ⪰ 0                                             (eq. 24)

Parameter packing (``PARAM_NAMES``, :meth:`pcbf_rt.symbolic.Model.param_symmetric` and
``param_matrix``): k = (b, P11, P12, P22, K1, K2) — b, the free upper-triangle entries of P
(P12 is both off-diagonal entries) and K = [K1, K2]. R1–R3 are written entry by entry
from the expressions above; their derivatives ∂R/∂k_l come from the symbolic front end.
k(0) = (b0, P, K) with P, K from LQR for the weights
(Q, R) (default Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3]); P solves the Riccati
equation AᵀP + PA − PBR⁻¹BᵀP + Q = 0 so R1(k0) = Q + KᵀRK ≻ 0.

Why D_h(k) stays inside |x1| ≤ 1: R3 ⪰ 0 gives b·x1² ≤ ½xᵀPx, so h ≥ 0 implies x1² ≤ 1; and
R3 ⪰ 0 ⇔ 2b (P⁻¹)₁₁ ≤ 1, i.e. the ellipse's x1-extent √(2b (P⁻¹)₁₁) is ≤ 1.

Sampled-data barrier row (design §3, §5). The published row (eq. 9) is a continuous-time
condition; at x = 0 it does not see u at all (∂h/∂x = 0), so one held step of u = 1 already
drives h = b − ½dt²·P22 < 0 when b = 1e-6 (h falls to −1.4e-3 at dt = 1e-2). The row
used here is a *sufficient condition for h⁺ ≥ h − dt·α(h)* under zero-order hold of u and the
Euler step k⁺ = k + dt·k̇. The plant step is exact: x⁺ = a + f·u with a = (x1 + dt·x2, x2) and
f = (½dt², dt). With P⁺ = P + dt·Ṗ,

    h⁺ = b + dt·ḃ − ½aᵀP⁺a − u·aᵀP⁺f − ½u²·fᵀP⁺f,

and three bounds make it linear in z = (u, k̇): (i) −½u²fᵀP⁺f ≥ −½ū²fᵀP⁺f (u² ≤ ū², and
fᵀP⁺f ≥ 0 because the guard keeps R3(k⁺) ⪰ 0); (ii) the bilinear −dt·u·aᵀṖf ≥ −dt·ū·κ·Σ_l
|aᵀE_l f| under the rate limit |Ṗ_l| ≤ κ (hard rows ``rate_P11`` … that k̇ = 0 always
satisfies); (iii) the rest is exactly linear. Dividing by dt, the row is

    ḃ − ½Σ_l Ṗ_l (aᵀE_l a + ū² fᵀE_l f) − u·aᵀPf/dt
        ≥ (h − b − dt·α(h) + ½aᵀPa + ½ū²fᵀPf)/dt + ū·κ·Σ_l |aᵀE_l f|,

which tends to eq. 9 as dt → 0. One row (not one per sign of aᵀṖf): near-duplicate rows break
OSQP's polishing and DAQP's active set (``docs/lmi.md`` §3). With
``sampled=False`` the barrier gets the default row of eq. 9 instead, made sample-exact by the
library's one-step check (docs/sampled.md).

Defaults (the measurements behind them are in ``docs/lmi.md``): μ = 0.2, γ_h = γ_R = 5,
κ = 5, ten refinement rows per LMI. A small μ lets the ellipse grow fast, the state runs to
|x1| ≈ 1 and must then brake against u_ref for the rest of the horizon.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.linalg

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi_layout import DEFAULT_N_REFINE
from pcbf_rt.errors import ProblemError
from pcbf_rt.signals import Signal, SinusoidSum
from pcbf_rt.symbolic import Model, Row

X0: tuple[float, float] = (0.0, 0.0)
"""Initial state x(0) (paper §4.2)."""
HORIZON: float = 2.5
"""Final time [s] (paper §4.2)."""
PARAM_NAMES: tuple[str, ...] = ("b", "P11", "P12", "P22", "K1", "K2")
"""Names of k's coordinates, in packing order."""

DEFAULT_MU = 0.2
DEFAULT_GAMMA_H = 5.0
DEFAULT_GAMMA_R = 5.0
DEFAULT_RATE_LIMIT = 5.0

A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])


def lqr(Q: object = None, R: object = None) -> tuple[FloatArray, FloatArray]:
    """Continuous-time LQR of (A, B): the Riccati solution P and the gain K = R⁻¹BᵀP.

    Args:
        Q: State weight, shape (2, 2), symmetric positive semidefinite with q11 > 0 (the
            position weighted, so that (A, Q) is detectable; default I).
        R: Input weight, scalar or shape (1, 1), > 0 (default 1).

    Returns:
        (P, K) with shapes (2, 2) and (1, 2).

    Raises:
        ProblemError: If Q or R is not finite or not of the kind above.
    """
    Qm = np.eye(2) if Q is None else np.asarray(Q, dtype=np.float64).reshape(2, 2)
    Rm = np.eye(1) if R is None else np.asarray(R, dtype=np.float64).reshape(1, 1)
    r = float(Rm[0, 0])
    if not (math.isfinite(r) and r > 0.0):
        raise ProblemError(f"lqr_R = {r!r}: must be a finite number > 0")
    q11, q12, q21, q22 = (float(v) for v in Qm.ravel())
    scale = max(abs(q11), abs(q22), 1.0)
    if not all(map(math.isfinite, (q11, q12, q21, q22))) or abs(q12 - q21) > 1e-12 * scale:
        raise ProblemError(f"lqr_Q = {Qm.tolist()}: must be a finite symmetric 2×2 matrix")
    if not (q11 > 0.0 and q22 >= 0.0 and q11 * q22 - q12 * q12 >= -1e-12 * scale * scale):
        raise ProblemError(f"lqr_Q = {Qm.tolist()}: must be positive semidefinite with "
                           "q11 > 0 (the position weighted)")
    P = scipy.linalg.solve_continuous_are(A, B, Qm, Rm)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(Rm, B.T @ P)
    return P, K


def reference() -> Signal:
    """The paper's reference input u_ref(t) = 0.5 + cos 6t."""
    return SinusoidSum(0.5, (1.0,), (6.0,))


def _sampled_row(m: Model, x: ca.SX, b: ca.SX, P: ca.SX, h: ca.SX, gamma_h: float,
                 kappa: float) -> Row:
    """The sampled-data row of the module doc (ū = 1: u ∈ [−1, 1])."""
    dt = m.dt
    x0, x1 = x[0], x[1]
    p1, p2, p3 = P[0, 0], P[0, 1], P[1, 1]
    a0, a1 = x0 + dt * x1, x1                     # x⁺ = a + f·u exactly (eq. 15, ZOH)
    f0, f1 = 0.5 * dt * dt, dt
    uu = 1.0
    aPa = p1 * a0 * a0 + 2.0 * p2 * a0 * a1 + p3 * a1 * a1
    aPf = p1 * a0 * f0 + p2 * (a0 * f1 + a1 * f0) + p3 * a1 * f1
    fPf = p1 * f0 * f0 + 2.0 * p2 * f0 * f1 + p3 * f1 * f1
    # −½(aᵀE_l a + ū² fᵀE_l f) for l = P11, P12, P22
    c1 = -0.5 * (a0 * a0 + uu * f0 * f0)
    c2 = -(a0 * a1 + uu * f0 * f1)
    c3 = -0.5 * (a1 * a1 + uu * f1 * f1)
    # reserve for −dt·u·aᵀṖf with |u| ≤ ū, |Ṗ_l| ≤ κ: ū κ Σ_l |aᵀE_l f|
    w1 = ca.fabs(a0 * f0) + ca.fabs(a0 * f1 + a1 * f0) + ca.fabs(a1 * f1)
    lo = (h - b - dt * (gamma_h * h) + 0.5 * aPa + 0.5 * uu * fPf) / dt + kappa * w1
    return Row(u=-aPf / dt, kdot=[1.0, c1, c2, c3, 0.0, 0.0], lo=lo)


def make_model(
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
) -> Model:
    """Build the §4.2 PCBF-QP with the three LMIs as eigen-cut rows.

    Args:
        mu: Weight μ on ‖k̇‖².
        gamma_h: Gain of α(h) = γ_h·h [1/s].
        gamma_R: Gain of the LMI condition Ṙ + γ_R R ⪰ 0 (eq. 25) [1/s].
        n_refine: Refinement rows per LMI.
        predict: Predicted cut per LMI (docs/lmi.md §2).
        lqr_Q: LQR state weight for k(0) (default I).
        lqr_R: LQR input weight for k(0) (default 1).
        b0: Initial b (paper: 1e-6).
        sampled: The sampled-data barrier row (default) or the default row of eq. 9 made
            sample-exact by the library (docs/sampled.md).
        rate_limit: κ of the rate limit |Ṗ_l| ≤ κ [1/s] (module doc).

    Returns:
        The model; its parameters' ``init`` is (b0, P, K) from LQR.

    Raises:
        ProblemError: For a non-positive or non-finite rate limit or b0.
    """
    if not (math.isfinite(rate_limit) and rate_limit > 0):
        raise ProblemError(f"rate_limit must be finite and > 0 [1/s], got {rate_limit!r}")
    if not (math.isfinite(b0) and b0 > 0):
        raise ProblemError(f"b0 must be finite and > 0, got {b0!r}")
    P0, K0 = lqr(lqr_Q, lqr_R)
    m = Model("lmi", mu=mu, alpha=gamma_h, lmi_refine=n_refine, lmi_predict=predict)
    x = m.state("x1", "x2")
    u = m.input("u", lo=-1.0, hi=1.0)
    b = m.param("b", init=b0)
    P = m.param_symmetric("P", 2, init=P0)
    K = m.param_matrix("K", 1, 2, init=K0)
    m.dynamics(ca.mtimes(A, x) + ca.mtimes(B, u))
    x0, x1 = x[0], x[1]
    h = b - 0.5 * (P[0, 0] * x0 * x0 + 2.0 * P[0, 1] * x0 * x1 + P[1, 1] * x1 * x1)  # eq. 17
    if sampled:
        m.barrier("h", h, rows=[_sampled_row(m, x, b, P, h, gamma_h, rate_limit)])
    else:
        m.barrier("h", h)
    # R1..R3 entry by entry: the same matrices as −P·Acl − Aclᵀ·P, P − 2b·KᵀK and
    # P − diag(2b, 0) with Acl = A − BK = [[0, 1], [−k1, −k2]], in the arithmetic order of the
    # shipped trajectories (written as matrix products they agree to rounding, and the
    # refinement's tolerance then lets u move by up to ~1e-4 over a replay)
    p1, p2, p3, k1, k2 = P[0, 0], P[0, 1], P[1, 1], K[0, 0], K[0, 1]
    r12 = -p1 + p2 * k2 + p3 * k1
    m.lmi("R1", ca.blockcat([[2.0 * p2 * k1, r12], [r12, 2.0 * (p3 * k2 - p2)]]),     # eq. 20
          gamma=gamma_R)
    e11, e12, e22 = p1 - 2.0 * b * k1 * k1, p2 - 2.0 * b * k1 * k2, p3 - 2.0 * b * k2 * k2
    m.lmi("R2", ca.blockcat([[e11, e12], [e12, e22]]), gamma=gamma_R)                  # eq. 22
    m.lmi("R3", ca.blockcat([[p1 - 2.0 * b, p2], [p2, p3]]), gamma=gamma_R)            # eq. 24
    for name in ("P11", "P12", "P22"):  # the sampled-data row's trust region (hard rows)
        m.row(f"rate_{name}", kdot={name: 1.0}, lo=-rate_limit, hi=rate_limit, soft=False)
    return m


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
    return float(k[0]), np.array([[k[1], k[2]], [k[2], k[3]]])


def x1_extent(k: FloatArray) -> float:
    """Half-width √(2b (P⁻¹)₁₁) of D_h(k) along x1 (≤ 1 ⇔ R3 ⪰ 0 for P ≻ 0); NaN if P ⊁ 0."""
    b, P = ellipse(k)
    if b < 0 or np.linalg.eigvalsh(P)[0] <= 0:
        return math.nan
    return math.sqrt(2.0 * b * np.linalg.inv(P)[0, 0])
