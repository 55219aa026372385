"""The callable front end's evaluator: the evaluation contract (:mod:`pcbf_rt.evaluation`).

It writes the same buffers as the symbolic evaluator, from the user's callables: the rows of
eq. 9 for every piece (with activity) and ρ, the LMIs' R, ∂R/∂k and right-hand sides, and,
at an answer, the one-step conditions at x̂⁺ = RK4(x, u, dt) (the stepper's formula with
f(x) + g(x)u) and k⁺ = retract(k, dt·k̇). Every failure of a user function is a
:class:`~pcbf_rt.errors.ModelError` naming the piece or constraint.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear
from pcbf_rt.constraints.base import INF, FloatArray
from pcbf_rt.constraints.lmi_small import lam_min2
from pcbf_rt.errors import ModelError, PcbfError
from pcbf_rt.evaluation import Evaluator, ModelLayout, Program, RowSpec
from pcbf_rt.problem import Problem


def _a(alpha: ClassKFunction, y: float) -> float:
    return alpha.gamma * y if type(alpha) is Linear else float(alpha(y))


def _call(name: str, fn: Any, *args: object) -> Any:
    try:
        return fn(*args)
    except PcbfError:
        raise
    except Exception as exc:  # a user function may raise anything: name its owner
        raise ModelError(name, f"raised {type(exc).__name__}: {exc}") from exc


class CallableEvaluator(Evaluator):
    """Evaluates a :class:`~pcbf_rt.problem.Problem`'s callables into the bound buffers."""

    def __init__(self, layout: ModelLayout, problem: Problem, inp: FloatArray) -> None:
        super().__init__(layout, inp)
        self.p = problem
        self._rk = np.zeros(layout.n_k)
        self._dk = np.zeros(layout.n_kd)
        sizes = layout.lmi_sizes
        self._R = [np.zeros((r, r)) for r in sizes]
        self._dR = [np.zeros((layout.n_kd, r, r)) for r in sizes]
        self._dRt = [np.zeros((r, r)) for r in sizes]
        self._A0 = np.zeros((layout.n_main, layout.n_z))  # the rows as evaluated (E's)
        self._lo0 = np.zeros(layout.n_main)
        self._D = np.zeros(layout.n_main)

    def _point(self) -> tuple[FloatArray, FloatArray, float, float]:
        return (self.view("x"), self.view("k"), float(self.view("t")[0]),
                float(self.view("dt")[0]))

    def rows(self) -> None:
        """Rows of eq. 9 (pieces with activity, ρ), LMI data, q, margin and checksum."""
        out = self.out
        assert out is not None
        p, L = self.p, self.layout
        x, k, t, dt = self._point()
        s = self.view("s")
        m = L.n_u
        fx, gx = p.drift(x), p.input_matrix(x)
        hs = [float(_call(q.name, q.value, x, k, t)) for q in p.barrier]
        for q, h in zip(p.barrier, hs, strict=True):
            if not math.isfinite(h):
                raise ModelError(q.name, f"value is not finite ({h})")
        hmin = min(hs)
        n_p = len(hs)
        for j, (q, h) in enumerate(zip(p.barrier, hs, strict=True)):
            on = n_p == 1 or h <= hmin + q.activity_margin
            out.rec[j], out.rec[n_p + j] = h, 1.0 if on else 0.0
            hx = np.asarray(_call(q.name, q.grad_x, x, k, t), dtype=float)
            out.A[j, :m] = hx @ gx
            out.A[j, m:] = _call(q.name, q.grad_k, x, k, t)
            lo = (-float(hx @ fx) - float(_call(q.name, q.grad_t, x, k, t))
                  - _a(p.alpha_fn, h) + q.sampled_margin * dt + s[j])
            out.lo[j] = lo if on else -INF
        rho = []
        for i, c in enumerate(p.rho):
            r = float(_call(c.name, c.value, k, t))
            if not math.isfinite(r):
                raise ModelError(c.name, f"value is not finite ({r})")
            rho.append(r)
            row = n_p + i
            out.rec[2 * n_p + i] = r
            out.A[row, :m] = 0.0
            out.A[row, m:] = _call(c.name, c.grad_k, k, t)
            out.lo[row] = (-float(_call(c.name, c.grad_t, k, t)) - _a(p.alpha_rho_fn, r)
                           + c.sampled_margin * dt + s[row])
        out.hi[:] = INF
        np.copyto(self._A0, out.A)
        np.subtract(out.lo, s[:L.n_main], out=self._lo0)
        lam = self._lmi_rows(k, t)
        np.dot(-2.0 * p.W, self.view("u_ref"), out=out.q[:m])
        out.stats[0] = min([hmin, *rho, *lam])
        out.stats[1] = float(np.sum(out.A)) + float(np.sum(out.lmi))

    def _lmi_rows(self, k: FloatArray, t: float) -> list[float]:
        out, L = self.out, self.layout
        assert out is not None
        if not L.lmi_names:
            return []
        C = sum(r * r for r in L.lmi_sizes)
        Rv, DR, rhs = out.lmi[:C], out.lmi[C:C * (L.n_kd + 1)].reshape(C, L.n_kd), \
            out.lmi[C * (L.n_kd + 1):]
        off, lam = 0, []
        for c, R, dR, dRt in zip(self.p.lmis, self._R, self._dR, self._dRt, strict=True):
            dRt[:] = 0.0
            _call(c.name, c.evaluate, k, t, R, dR, dRt)
            rr = c.size * c.size
            if not (np.isfinite(R).all() and np.isfinite(dR).all() and np.isfinite(dRt).all()):
                raise ModelError(c.name, "R, ∂R/∂k or ∂R/∂t is not finite")
            Rv[off:off + rr] = R.reshape(-1)
            DR[off:off + rr] = dR.reshape(L.n_kd, rr).T
            rhs[off:off + rr] = -self.p.gamma_R * R.reshape(-1) - dRt.reshape(-1)
            if c.size == 2:
                lam.append(lam_min2((R[0, 0], R[0, 1], R[1, 1])))
            elif c.size == 1:
                lam.append(float(R[0, 0]))
            off += rr
        return lam

    def _one_step(self, z: FloatArray, D: FloatArray) -> tuple[FloatArray, FloatArray]:
        """D of every main row at z into ``D`` (+inf where unchecked or not imposed); (k⁺, x̂⁺)."""
        out = self.out
        assert out is not None
        p, L = self.p, self.layout
        x, k, t, dt = self._point()
        m = L.n_u
        np.multiply(z[m:], dt, out=self._dk)
        p.space.retract(k, self._dk, self._rk)
        kn = self._rk
        xn = _rk4(p, x, z[:m], dt)
        t1 = t + dt
        D[:] = INF
        n_p = len(p.barrier)
        for j, q in enumerate(p.barrier):
            if L.rows[j].checked and self._lo0[j] > -INF:
                h = float(out.rec[j])
                D[j] = (float(_call(q.name, q.value, xn, kn, t1)) - h) / dt + _a(p.alpha_fn, h)
        for i, c in enumerate(p.rho):
            if L.rows[n_p + i].checked:
                r = float(out.rec[2 * n_p + i])
                r_next = float(_call(c.name, c.value, kn, t1))
                D[n_p + i] = (r_next - r) / dt + _a(p.alpha_rho_fn, r)
        return kn, xn

    def next(self) -> None:
        """One-step conditions, guard margins, k⁺ and x̂⁺ at the answer z."""
        out = self.out
        assert out is not None
        p, L = self.p, self.layout
        _, _, t, dt = self._point()
        z = self.view("z")
        n = L.n_main
        kn, xn = self._one_step(z, self._D)
        t1 = t + dt
        out.D[:] = INF
        out.E[:] = 0.0
        for j in range(n):
            d = float(self._D[j])
            if d < INF:
                out.D[j] = d
                out.E[j] = float(self._A0[j] @ z) - self._lo0[j] - d
        for i, c in enumerate(p.rho):
            out.g[i] = float(_call(c.name, c.value, kn, t1))
        off = 0
        for i, (lc, R) in enumerate(zip(p.lmis, self._R, strict=True)):
            _call(lc.name, lc.value, kn, t1, R)
            g = len(p.rho) + i
            if lc.size == 2:
                out.g[g] = lam_min2((R[0, 0], R[0, 1], R[1, 1]))
            elif lc.size == 1:
                out.g[g] = float(R[0, 0])
            else:
                out.g[g] = math.nan
                out.R_next[off:off + lc.size * lc.size] = R.reshape(-1)
                off += lc.size * lc.size
        out.k_next[:] = kn
        out.x_next[:] = xn

    def cut(self) -> None:
        """∂D/∂z by central differences of D, step 1e-6·max(1, |z_c|); z is left as it was.

        The callables give no derivative at x̂⁺ through the RK4 step.
        """
        out = self.out
        assert out is not None
        z = self.view("z")
        keep = z.copy()
        up, down = np.zeros_like(self._D), np.zeros_like(self._D)
        for c in range(z.size):
            step = 1e-6 * max(1.0, abs(float(keep[c])))
            z[c] = keep[c] + step
            self._one_step(z, up)
            z[c] = keep[c] - step
            self._one_step(z, down)
            z[c] = keep[c]
            col = (up - down) / (2.0 * step)
            out.J[:, c] = np.where(np.isfinite(col), col, 0.0)


def _rk4(p: Problem, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """x̂⁺: the stepper's RK4 step of f(x) + g(x)u under held u."""
    k1 = p.xdot(x, u)
    k2 = p.xdot(x + 0.5 * dt * k1, u)
    k3 = p.xdot(x + 0.5 * dt * k2, u)
    k4 = p.xdot(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def compile_problem(p: Problem) -> Program:
    """A :class:`~pcbf_rt.evaluation.Program` for a callable problem."""
    m, n_kd = p.n_u, p.space.tangent_dim
    rows = [RowSpec(q.name, "piece", True, bool(q.sample_exact), (True,) * (m + n_kd))
            for q in p.barrier]
    rows += [RowSpec(c.name, "rho", True, bool(c.sample_exact),
                     (False,) * m + (True,) * n_kd) for c in p.rho]
    layout = ModelLayout(
        name=p.name, state_names=tuple(p.state_names or ()),
        input_names=tuple(p.input_names or ()), param_names=tuple(p.param_names or ()),
        measured_names=(), n_kd=n_kd, piece_names=tuple(q.name for q in p.barrier),
        rho_names=tuple(c.name for c in p.rho), lmi_names=tuple(c.name for c in p.lmis),
        lmi_sizes=tuple(c.size for c in p.lmis),
        lmi_depends=tuple(tuple(range(n_kd)) if c.depends_on is None else tuple(c.depends_on)
                          for c in p.lmis),
        rows=tuple(rows), inputs=p.inputs, W=p.W, V=p.V, mu=p.mu, k0=p.k0, gains=p.gains(),
        lmi_options=p.lmi_options())

    def make(inp: FloatArray) -> Evaluator:
        return CallableEvaluator(layout, p, inp)

    return Program(layout, make, p)
