"""The LMI example (paper §4.2) written by hand: the cut-QP floor and the user-written SDP.

The same QP :func:`pcbf_rt.models.lmi.make_model` compiles, with every number computed
inline in plain Python floats for this one problem. z = (u, ḃ, Ṗ11, Ṗ12, Ṗ22, K̇1, K̇2), 41 rows:

* row 0: u ∈ [−1, 1];
* row 1: the sampled-data barrier row of h = b − ½xᵀPx (see ``pcbf_rt.models.lmi``);
* rows 2–13, 14–25, 26–37: R1 = −P(A − BK) − (A − BK)ᵀP, R2 = P − 2b KᵀK, R3 = P − diag(2b, 0),
  each with its two eigen-cuts ξᵀ(Σ_l ∂R/∂k_l k̇_l)ξ ≥ −γ_R λ(R) and ten refinement slots: a
  cut is added while λ_min(Ṙ(k̇*) + γ_R R) < −1e-6 (up to ten re-solves) into a free slot, else
  over the kept cut slackest at the answer; kept cuts are re-evaluated at each step's k (warm
  cuts, as ``pcbf_rt.constraints.lmi``) and never parked again; with ``predict`` (the
  library's default) each step first writes the null direction extrapolated from the last two
  answers over the nearest kept cut, under the library's rules (``MERGE_COS``);
* rows 38–40: |Ṗ_l| ≤ κ;

with ∂R/∂k written out analytically, 2×2 eigen-decompositions in closed form, the Euler step
k⁺ = k + dt·k̇ and the sample-exact guard on λ_min(R_i(k⁺)). :class:`LmiFloor` solves with one
warm ``daqp.Model`` (``floor:daqp``), :class:`LmiQpsolvers` with ``qpsolvers.solve_qp`` from
scratch (``qpsolvers:<solver>``, every refinement round again), and :class:`LmiCvxpy`
imposes the three LMIs as exact PSD constraints in a parametrised cvxpy problem
(``cvxpy:<solver>``, the "what a user writes for the exact SDP" baseline, no cuts).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.bench.hand_acc import GUARD_FLOOR, qpsolvers_tolerances, solve_qp_rows
from pcbf_rt.constraints.base import FloatArray, flat_view
from pcbf_rt.constraints.lmi import MERGE_COS, PREDICT_SLACK

_NINF = -math.inf
_TOL = 1e-6
_STARTS = (2, 14, 26)
_N_REFINE = 10
Sym = tuple[float, float, float]


def _eig(m11: float, m12: float, m22: float) -> tuple[float, float, float, float, float]:
    """(λ_min, λ_max, c, s, ·): eigenvalues with ξ_min = (−s, c), ξ_max = (c, s) (as sym_eig)."""
    mean, half = 0.5 * (m11 + m22), 0.5 * (m11 - m22)
    rad = math.hypot(half, m12)
    theta = 0.5 * math.atan2(m12, half)
    return mean - rad, mean + rad, math.cos(theta), math.sin(theta), rad


def _lmis(k: list[float]) -> tuple[Sym, Sym, Sym]:
    """R1, R2, R3 at k as (m11, m12, m22)."""
    b, p1, p2, p3, k1, k2 = k
    return ((2.0 * p2 * k1, p3 * k1 + p2 * k2 - p1, 2.0 * (p3 * k2 - p2)),
            (p1 - 2.0 * b * k1 * k1, p2 - 2.0 * b * k1 * k2, p3 - 2.0 * b * k2 * k2),
            (p1 - 2.0 * b, p2, p3))


def _cut(i: int, k: list[float], c1: float, c2: float) -> tuple[float, ...]:
    """Coefficients ξᵀ ∂R_i/∂k_l ξ (l = b, P11, P12, P22, K1, K2) for ξ = (c1, c2)."""
    b, _, p2, p3, k1, k2 = k
    s11, s12, s22 = c1 * c1, 2.0 * c1 * c2, c2 * c2
    if i == 0:
        return (0.0, -s12, 2.0 * k1 * s11 + k2 * s12 - 2.0 * s22, k1 * s12 + 2.0 * k2 * s22,
                2.0 * p2 * s11 + p3 * s12, p2 * s12 + 2.0 * p3 * s22)
    if i == 1:
        return (-2.0 * (k1 * k1 * s11 + k1 * k2 * s12 + k2 * k2 * s22), s11, s12, s22,
                -2.0 * b * (2.0 * k1 * s11 + k2 * s12), -2.0 * b * (k1 * s12 + 2.0 * k2 * s22))
    return (-2.0 * s11, s11, s12, s22, 0.0, 0.0)


def _derivs(i: int, k: list[float]) -> list[float]:
    """∂R_i/∂k_l as rows (d11, d12, d12, d22) for l = b, P11, P12, P22, K1, K2, flattened."""
    b, _, p2, p3, k1, k2 = k
    if i == 0:
        return [0.0, 0.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 2.0 * k1, k2, k2, -2.0,
                0.0, k1, k1, 2.0 * k2, 2.0 * p2, p3, p3, 0.0, 0.0, p2, p2, 2.0 * p3]
    if i == 1:
        d12, e12, f12 = -2.0 * k1 * k2, -2.0 * b * k2, -2.0 * b * k1
        return [-2.0 * k1 * k1, d12, d12, -2.0 * k2 * k2, 1.0, 0.0, 0.0, 0.0,
                0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                -4.0 * b * k1, e12, e12, 0.0, 0.0, f12, f12, -4.0 * b * k2]
    return [-2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def _rate(i: int, k: list[float], kd: list[float], g: float, R: Sym) -> Sym:
    """M = Ṙ_i(k̇) + γ_R R_i as (m11, m12, m22)."""
    b, _, p2, p3, k1, k2 = k
    db, dp1, dp2, dp3, dk1, dk2 = kd
    r11, r12, r22 = R
    if i == 0:
        return (g * r11 + 2.0 * k1 * dp2 + 2.0 * p2 * dk1,
                g * r12 - dp1 + k2 * dp2 + k1 * dp3 + p3 * dk1 + p2 * dk2,
                g * r22 - 2.0 * dp2 + 2.0 * k2 * dp3 + 2.0 * p3 * dk2)
    if i == 1:
        return (g * r11 - 2.0 * k1 * k1 * db + dp1 - 4.0 * b * k1 * dk1,
                g * r12 - 2.0 * k1 * k2 * db + dp2 - 2.0 * b * (k2 * dk1 + k1 * dk2),
                g * r22 - 2.0 * k2 * k2 * db + dp3 - 4.0 * b * k2 * dk2)
    return (g * r11 - 2.0 * db + dp1, g * r12 + dp2, g * r22 + dp3)


class LmiHand:
    """Inline rows, refinement cuts and guarded k-update of the §4.2 cut QP.

    Attributes:
        A: Rows, shape (41, 7).
        lo: Lower bounds, shape (41,).
        hi: Upper bounds, shape (41,).
        q: Linear cost, shape (7,).
        H: Hessian 2·diag(1, μ, …, μ).
    """

    def __init__(self, dt: float, k0: FloatArray, *, mu: float = 0.2, gamma_h: float = 5.0,
                 gamma_R: float = 5.0, kappa: float = 5.0, refine: bool = True,
                 predict: bool = True) -> None:
        """Allocate the rows once; ``k0`` = (b, P11, P12, P22, K1, K2)."""
        self.dt, self.gh, self.gR, self.kappa, self.refine = dt, gamma_h, gamma_R, kappa, refine
        self.predict = predict and refine
        self.k0 = [float(v) for v in k0]
        self.H = np.diag([2.0] + [2.0 * mu] * 6)
        self.A = np.zeros((41, 7))
        self.lo = np.full(41, _NINF)
        self.hi = np.full(41, math.inf)
        self.A[0, 0], self.lo[0], self.hi[0] = 1.0, -1.0, 1.0
        self.A[1, 1] = 1.0
        for i in range(3):
            self.A[38 + i, 2 + i] = 1.0
        self.lo[38:41], self.hi[38:41] = -kappa, kappa
        self.q = np.zeros(7)
        self.used = [0, 0, 0]
        # kept refinement cuts (warm cuts, as pcbf_rt.constraints.lmi): per LMI the slots'
        # vec(ζζᵀ), how many are filled, and ∂R/∂k as (6, 4) for re-evaluating them
        self.Z = np.zeros((3, _N_REFINE, 4))
        self._Zf = flat_view(self.Z)
        self.filled = [0, 0, 0]
        self.D = np.zeros((3, 6, 4))
        self.slack = np.zeros(_N_REFINE)
        self.R: tuple[Sym, Sym, Sym] = _lmis(self.k0)
        self.reset()

    def reset(self) -> None:
        """Back to k0 with no kept cuts."""
        self.k = list(self.k0)
        self.used, self.filled = [0, 0, 0], [0, 0, 0]
        # the prediction's state per LMI: (p, q) of the null direction at the last two
        # answers, of each kept cut, and the slot of this step's predicted cut (−1: none)
        self.final: list[tuple[float, float] | None] = [None, None, None]
        self.prev: list[tuple[float, float] | None] = [None, None, None]
        self.final_lam = [0.0, 0.0, 0.0]
        self.pqs: list[list[tuple[float, float]]] = [[], [], []]
        self.pred_slot = [-1, -1, -1]
        self.pred_pq = [(0.0, 0.0)] * 3
        self.Z[:] = 0.0
        self.A[2:38] = 0.0
        self.lo[2:38] = _NINF

    def fill(self, x: FloatArray, u_ref: float) -> None:
        """Barrier row, eigen-cuts, parked refinement rows, q."""
        x1, x2 = x.tolist()
        k, dt, A, lo = self.k, self.dt, self.A, self.lo
        b, p1, p2, p3 = k[0], k[1], k[2], k[3]
        h = b - 0.5 * (p1 * x1 * x1 + 2.0 * p2 * x1 * x2 + p3 * x2 * x2)
        a0, a1 = x1 + dt * x2, x2
        f0, f1 = 0.5 * dt * dt, dt
        aPa = (a0 * p1 + a1 * p2) * a0 + (a0 * p2 + a1 * p3) * a1
        aPf = (a0 * p1 + a1 * p2) * f0 + (a0 * p2 + a1 * p3) * f1
        fPf = (f0 * p1 + f1 * p2) * f0 + (f0 * p2 + f1 * p3) * f1
        A[1, 0] = -aPf / dt
        A[1, 2:5] = (-0.5 * (a0 * a0 + f0 * f0), -(a0 * a1 + f0 * f1), -0.5 * (a1 * a1 + f1 * f1))
        w1 = abs(a0 * f0) + abs(a0 * f1 + a1 * f0) + abs(a1 * f1)
        lo[1] = (h - b - dt * (self.gh * h) + 0.5 * aPa + 0.5 * fPf) / dt + self.kappa * w1
        self.R = R = _lmis(k)
        g = self.gR
        for i, start in enumerate(_STARTS):
            w0, w1_, c, s, _ = _eig(*R[i])
            A[start, 1:] = _cut(i, k, -s, c)
            A[start + 1, 1:] = _cut(i, k, c, s)
            lo[start], lo[start + 1] = -g * w0, -g * w1_
            self.used[i] = 0
            if self.predict:
                self._predict(i)
            f = self.filled[i]
            if f:  # re-evaluate the kept cuts at this step's k
                D = self.D[i]
                D.flat[:] = _derivs(i, k)
                r11, r12, r22 = R[i]
                Z = self.Z[i, :f]
                A[start + 2:start + 2 + f, 1:] = Z @ D.T
                lo[start + 2:start + 2 + f] = Z @ np.array([-g * r11, -g * r12, -g * r12,
                                                            -g * r22])
        self.q[0] = -2.0 * u_ref

    def _predict(self, i: int) -> None:
        """LMI i's predicted cut: e_pred = e₁²·ē₀ over the nearest kept cut (library rules)."""
        self.pred_slot[i] = -1
        fin = self.final[i]
        if fin is None:
            return
        prev, self.prev[i] = self.prev[i], fin
        pqs = self.pqs[i]
        if not pqs or self.final_lam[i] > PREDICT_SLACK * _TOL:  # never cut, or not binding
            return
        p, q = fin
        if prev is not None and prev is not fin:
            a, b, c, d = 2.0 * p, 2.0 * q, 2.0 * prev[0], 2.0 * prev[1]
            re, im = a * c + b * d, b * c - a * d
            x, y = a * re - b * im, a * im + b * re
            n = math.hypot(x, y)
            if n > 0.0:
                p, q = 0.5 * (x / n), 0.5 * (y / n)
        slot, best, second = 0, -2.0, -2.0
        for j, (pj, qj) in enumerate(pqs):  # nearest: largest e_j·e_pred
            dot = pj * p + qj * q
            if dot > best:
                slot, best, second = j, dot, best
            elif dot > second:
                second = dot
        if 4.0 * second > MERGE_COS:
            return
        pqs[slot] = (p, q)
        o = (i * _N_REFINE + slot) * 4
        Zf = self._Zf
        Zf[o], Zf[o + 1], Zf[o + 2], Zf[o + 3] = 0.5 - p, -q, -q, 0.5 + p
        self.pred_slot[i], self.pred_pq[i] = slot, (p, q)

    def add_cuts(self, z: FloatArray) -> bool:
        """Refinement: the cut of λ_min(Ṙ(k̇*) + γ_R R) for every LMI where it is < −tol."""
        kd = z[1:].tolist()
        k, g, R = self.k, self.gR, self.R
        changed = False
        for i, start in enumerate(_STARTS):
            used = self.used[i]
            if used >= _N_REFINE:
                continue
            m11, m12, m22 = _rate(i, k, kd, g, R[i])
            w0, _, c, s, _ = _eig(m11, m12, m22)
            p, q = 0.5 - s * s, s * c  # ζζᵀ = (½ − p, −q, −q, ½ + p) for ζ = (−s, c)
            self.final[i], self.final_lam[i] = (p, q), w0
            if w0 >= -_TOL:
                continue
            z1, z2 = -s, c
            r11, r12, r22 = R[i]
            f, ps = self.filled[i], self.pred_slot[i]
            pp, qp = self.pred_pq[i]
            if ps >= 0 and 4.0 * (p * pp + q * qp) > MERGE_COS:  # over the predicted cut
                slot, self.pred_slot[i] = ps, -1
            elif f < _N_REFINE:  # a free slot, else the kept cut slackest at the answer
                slot, self.filled[i] = f, f + 1
            else:
                np.matmul(self.Z[i], [m11, m12, m12, m22], out=self.slack)
                slot = int(np.argmax(self.slack))
                if slot == ps:
                    self.pred_slot[i] = -1
            if self.predict:
                pqs = self.pqs[i]
                if slot < len(pqs):
                    pqs[slot] = (p, q)
                else:
                    pqs.append((p, q))
            z12 = z1 * z2
            self.Z[i, slot] = (z1 * z1, z12, z12, z2 * z2)
            row = start + 2 + slot
            self.A[row, 1:] = _cut(i, k, z1, z2)
            self.lo[row] = -g * (r11 * z1 * z1 + 2.0 * r12 * z1 * z2 + r22 * z2 * z2)
            self.used[i] = used + 1
            changed = True
        return changed

    def advance(self, z: FloatArray) -> None:
        """Advance k ← k + s·dt·k̇, the largest s ∈ {1, ½, …} keeping each λ_min(R_i(k⁺)) ≥ −τ."""
        kd = z[1:].tolist()
        k, dt = self.k, self.dt
        s = 1.0
        for _ in range(30):
            h = s * dt
            kn = [ki + h * di for ki, di in zip(k, kd, strict=True)]
            if all(_eig(*R)[0] >= GUARD_FLOOR for R in _lmis(kn)):
                self.k = kn
                return
            s *= 0.5

    def solve(self) -> FloatArray:
        """Solve the current QP (implemented by subclasses)."""
        raise NotImplementedError

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        """One filter step; returns z."""
        self.fill(x, u_ref[0])
        z = self.solve()
        if self.refine:
            for _ in range(_N_REFINE):
                if not self.add_cuts(z):
                    break
                z = self.solve()
        self.advance(z)
        return z


class LmiFloor(LmiHand):
    """``floor:daqp``: the cut QP against one warm-started ``daqp.Model``."""

    def __init__(self, dt: float, k0: FloatArray, **kwargs: Any) -> None:
        """Set the DAQP model up once (pcbf_rt's DAQP settings)."""
        super().__init__(dt, k0, **kwargs)
        self._new_model()

    def _new_model(self) -> None:
        import daqp

        self.model = daqp.Model()
        self.model.setup(self.H, self.q, self.A, self.hi, self.lo, np.zeros(41, dtype=np.int32))
        settings = self.model.settings
        settings["iter_limit"] = 4000
        settings["primal_tol"] = PRIMAL_TOL  # as pcbf_rt.backends.daqp_
        self.model.settings = settings

    def reset(self) -> None:
        """Back to k0 with a cold solver."""
        super().reset()
        if hasattr(self, "model"):
            self._new_model()

    def solve(self) -> FloatArray:
        """Update and solve the warm model."""
        model = self.model
        model.update(f=self.q, A=self.A, bupper=self.hi, blower=self.lo)
        z, _, flag, _ = model.solve()
        if flag < 1:
            raise RuntimeError(f"daqp exit flag {flag}")
        return z


class LmiQpsolvers(LmiHand):
    """``qpsolvers:<solver>``: the cut QP solved from scratch (every refinement round too)."""

    def __init__(self, solver: str, dt: float, k0: FloatArray, **kwargs: Any) -> None:
        """Remember the solver and its tolerances."""
        super().__init__(dt, k0, **kwargs)
        self.solver = solver
        self.tol = qpsolvers_tolerances(solver)

    def solve(self) -> FloatArray:
        """One from-scratch qpsolvers call."""
        z = solve_qp_rows(self.solver, self.H, self.q, self.A, self.lo, self.hi, self.tol)
        if z is None:
            raise RuntimeError(f"qpsolvers/{self.solver} found no solution")
        return z


class LmiCvxpy(LmiHand):
    """``cvxpy:<solver>``: the three LMIs as exact PSD constraints, cvxpy Parameters (DPP).

    Constraints: |u| ≤ 1, the barrier row, |Ṗ_l| ≤ κ and γ_R R_i + Σ_l k̇_l ∂R_i/∂k_l ⪰ 0 for
    i = 1, 2, 3 (eq. 25 exactly; no cuts, no refinement). Solver settings are cvxpy's defaults.
    """

    def __init__(self, solver: str, dt: float, k0: FloatArray, **kwargs: Any) -> None:
        """Build and compile the parametrised problem once."""
        import cvxpy as cp

        super().__init__(dt, k0, refine=False, **kwargs)
        self.solver = solver
        z = cp.Variable(7)
        self._z = z
        self._row = cp.Parameter(7)
        self._lo = cp.Parameter()
        self._uref = cp.Parameter()
        self._M0 = [cp.Parameter((2, 2), symmetric=True) for _ in range(3)]
        self._D = [[cp.Parameter((2, 2), symmetric=True) for _ in range(6)] for _ in range(3)]
        cons = [cp.abs(z[0]) <= 1.0, self._row @ z >= self._lo, cp.abs(z[2:5]) <= self.kappa]
        for i in range(3):
            cons.append(self._M0[i] + sum(z[1 + l] * self._D[i][l] for l in range(6)) >> 0)
        mu = self.H[1, 1] / 2.0
        cost = cp.square(z[0] - self._uref) + mu * cp.sum_squares(z[1:])
        self._problem = cp.Problem(cp.Minimize(cost), cons)
        self._basis = np.eye(6)

    def _derivatives(self, i: int) -> list[FloatArray]:
        """∂R_i/∂k_l as 2×2 arrays: the cut formula read back on the unit vectors."""
        k = self.k
        e1, e2, e3 = (_cut(i, k, 1.0, 0.0), _cut(i, k, 0.0, 1.0), _cut(i, k, 1.0, 1.0))
        out = []
        for l in range(6):
            d11, d22 = e1[l], e2[l]
            d12 = 0.5 * (e3[l] - d11 - d22)
            out.append(np.array([[d11, d12], [d12, d22]]))
        return out

    def solve(self) -> FloatArray:
        """Write the parameters and re-solve."""
        self._row.value = self.A[1]
        self._lo.value = float(self.lo[1])
        self._uref.value = -0.5 * float(self.q[0])
        g = self.gR
        for i in range(3):
            r11, r12, r22 = self.R[i]
            self._M0[i].value = np.array([[g * r11, g * r12], [g * r12, g * r22]])
            for par, val in zip(self._D[i], self._derivatives(i), strict=True):
                par.value = val
        self._problem.solve(solver=self.solver, warm_start=True)
        z = self._z.value
        if z is None or self._problem.status != "optimal":
            raise RuntimeError(f"cvxpy/{self.solver} status {self._problem.status}")
        return np.asarray(z)
