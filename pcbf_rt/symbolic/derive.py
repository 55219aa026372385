"""Derive a symbolic model's rows and one-step values as two CasADi Functions (design §1–5).

The filter's evaluation contract (:mod:`pcbf_rt.evaluation`) is one flat input vector

    inp = (x, k, t, w, dt, u_ref, s, z)

and two functions of it, built here once per model:

* ``rows``: every smooth row's coefficients, lower and upper bounds (pieces with their
  activity and ρ, then the extra rows apart; eq. 9 with the margins s), the record's piece /
  ρ values and
  imposed flags, the LMIs' vec R, ∂vec R/∂k and right-hand side −γ_R vec R − vec ∂R/∂t
  (eq. 25), q = (−2W·u_ref, 0), and one finiteness checksum;
* ``next``: at the answer z = (u, k̇), the one-step condition D = (φ⁺ − φ)/dt + α(φ) of every
  checked row and its truncation E = (row value at z) − D, with φ⁺ at x̂⁺ = RK4(x, u, dt),
  k⁺ = retract(k, dt·k̇), t + dt and the worst next w (docs/sampled.md); the guard margins
  ρ_i(k⁺) and λ_min R(k⁺) (2×2 in closed form, larger R as vec R(k⁺)); k⁺ and x̂⁺;
* ``cut``: ∂D/∂z of the pieces' and ρ rows at z, the coefficients of the sample-exact cuts
  (:mod:`pcbf_rt.sampled`). A checked row's sparsity pattern is its own joined with its cut's,
  so a cut fits the QP's fixed pattern.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca

from pcbf_rt.errors import ProblemError
from pcbf_rt.evaluation import RowSpec
from pcbf_rt.symbolic.checks import affine_dynamics, check_dependence, coefficients
from pcbf_rt.symbolic.degree import relative_degree
from pcbf_rt.symbolic.measured import rate_term, worst_next
from pcbf_rt.symbolic.model import Model, Row

SX = ca.SX
INF = math.inf


@dataclass(frozen=True)
class Derived:
    """The compiled form of a model: row layout, LMI layout and the two functions."""

    rows: tuple[RowSpec, ...]
    lmi_sizes: tuple[int, ...]
    lmi_depends: tuple[tuple[int, ...], ...]
    n_in: int
    rows_fn: ca.Function
    next_fn: ca.Function
    cut_fn: ca.Function
    piece_degrees: tuple[int, ...] = ()


class _Symbols:
    """The model's symbols and the pieces of the input vector."""

    def __init__(self, model: Model) -> None:
        self.m = model
        self.x, self.k, self.t, self.w, self.dt = model.x, model.k, model.t, model.w, model.dt
        self.n_u = model.u.numel()
        self.n_kd = sum(b.tangent_dim for b in model.blocks)
        self.uref = SX.sym("u_ref", self.n_u)
        self.xi = SX.sym("xi", self.n_kd)
        self.z = SX.sym("z", self.n_u + self.n_kd)


def _retract(model: Model, k: SX, xi: SX) -> SX:
    if model.retract_fn is not None:
        return SX(model.retract_fn(k, xi))
    parts, i, j = [], 0, 0
    for b in model.blocks:
        parts.append(SX(b.space.retract(k[i:i + b.dim], xi[j:j + b.tangent_dim])))
        i, j = i + b.dim, j + b.tangent_dim
    return ca.vertcat(*parts) if parts else SX(0, 1)


def _tangent_jac(sy: _Symbols, e: SX) -> SX:
    """∂e/∂k in tangent coordinates: ∂e(retract(k, ξ))/∂ξ at ξ = 0 (∂e/∂k when Euclidean)."""
    if sy.m.euclidean:
        return ca.jacobian(e, sy.k)
    moved = ca.substitute(e, sy.k, _retract(sy.m, sy.k, sy.xi))
    return ca.substitute(ca.jacobian(moved, sy.xi), sy.xi, ca.DM.zeros(sy.n_kd))


def _rk4(f: SX, g: SX, sy: _Symbols, u: SX) -> SX:
    """x̂⁺: one classic RK4 step of ẋ = f(x) + g(x)u under held u (the stepper's formula)."""
    v = SX.sym("v", sy.n_u)
    rhs = ca.Function("rhs", [sy.x, v], [f + ca.mtimes(g, v)])
    dt, x = sy.dt, sy.x
    k1 = rhs(x, u)
    k2 = rhs(x + 0.5 * dt * k1, u)
    k3 = rhs(x + 0.5 * dt * k2, u)
    k4 = rhs(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def derive(model: Model, W: ca.DM) -> Derived:
    """Build the two functions of ``model`` (validated here; errors name the declaration).

    Args:
        model: The symbolic model.
        W: The input weight (the cost's q = −2W·u_ref).

    Raises:
        ProblemError: For a dependence a declaration may not have, wrong dimensions,
            non-affine dynamics or an invalid retraction.
    """
    sy = _Symbols(model)
    f, g = affine_dynamics(model)
    n_u, n_kd = sy.n_u, sy.n_kd
    check_dependence(model)
    degrees = [relative_degree(model, p, p.expr, f, g) if p.rows is None else 1
               for p in model.pieces]
    s = SX.sym("s", _n_rows(model, degrees))
    names = {p.name for p in model.pieces}
    for flag in model.flags:
        if flag not in names:
            raise ProblemError(f"imposed({flag!r}): no barrier piece of that name; pieces: "
                               f"{', '.join(sorted(names))}")

    # pieces: values and which are imposed (eq. 12, design §3)
    h = [p.expr for p in model.pieces]
    hmin = h[0]
    for e in h[1:]:
        hmin = ca.fmin(hmin, e)
    on = [SX(1) if p.activity_margin == INF or len(h) == 1 else
          ca.if_else(e <= hmin + p.activity_margin, 1, 0) for p, e in zip(model.pieces, h,
                                                                            strict=True)]
    flag_syms = [model.flags[n] for n in model.flags]
    flag_vals = [on[[p.name for p in model.pieces].index(n)] for n in model.flags]

    def resolve(e: SX) -> SX:
        """``e`` with the :meth:`Model.imposed` flags replaced by the activity rule."""
        return ca.substitute([SX(e)], flag_syms, flag_vals)[0] if flag_syms else SX(e)

    a_rows: list[SX] = []
    lo_rows: list[SX] = []
    hi_rows: list[SX] = []
    chk: list[SX] = []
    specs: list[RowSpec] = []
    d_rows, e_rows = [], []
    x_next = _rk4(f, g, sy, sy.z[:n_u])
    k_next = _retract(model, sy.k, sy.dt * sy.z[n_u:])
    t_next = sy.t + sy.dt

    def one_step(phi: SX, alpha: Callable[[SX], SX], with_x: bool) -> SX:
        w, w_next = worst_next(model, phi)
        old = [sy.k, sy.t, w, *([sy.x] if with_x else [])]
        new = [k_next, t_next, w_next, *([x_next] if with_x else [])]
        return (ca.substitute([phi], old, new)[0] - phi) / sy.dt + alpha(phi)

    def add(owner: str, kind: str, soft: bool, row: Row, lo0: SX, imposed: SX,
            phi: SX | None, alpha: Callable[[SX], SX] | None, with_x: bool) -> None:
        i = len(specs)
        au, ak = coefficients(model, row, n_u, n_kd, owner)
        a = ca.horzcat(au, ak)
        lo = lo0 + s[i]
        if row.when == "imposed":
            lo = ca.if_else(imposed, lo, -INF)
        checked = phi is not None
        affine = False
        if checked:
            assert alpha is not None and phi is not None
            d = one_step(phi, alpha, with_x)
            affine = not ca.depends_on(ca.jacobian(d, sy.z), sy.z)
            d_rows.append(ca.if_else(imposed, d, INF))
            e_rows.append(ca.if_else(imposed, ca.mtimes(a, sy.z) - lo0 - d, 0))
        else:
            d_rows.append(SX(INF))
            e_rows.append(SX(0))
        a_rows.append(a)
        lo_rows.append(lo)
        hi_rows.append(SX(row.hi))
        chk.append(ca.sum1(ca.vec(a)) + lo0 + (SX(0) if math.isinf(_const(row.hi)) else row.hi))
        pattern = tuple(not a[0, c].is_zero() for c in range(n_u + n_kd))
        specs.append(RowSpec(owner, kind, soft, checked, pattern, affine))

    alpha = ca.Function("alpha", [y := SX.sym("y")], [model.alpha_fn(y)])
    alpha_rho = ca.Function("alpha_rho", [y], [model.alpha_rho_fn(y)])
    for p, e, imp, r in zip(model.pieces, h, on, degrees, strict=True):
        if p.rows is None:
            phi = e
            for j in range(1, r):  # the high-order chain (docs/hocbf.md)
                a_j = p.alphas[j - 1] if j <= len(p.alphas) else alpha
                nxt = (ca.mtimes(ca.jacobian(phi, sy.x), f) + ca.jacobian(phi, sy.t)
                       + rate_term(model, phi, p.name) + a_j(phi))
                check = p.sample_exact and not _exact(sy, phi, f, g)
                add(p.name, "piece", True, Row(kdot=_tangent_jac(sy, phi)), -nxt, imp,
                    phi if check else None, a_j, True)
                phi = nxt
            hx = ca.jacobian(phi, sy.x)
            lo0 = (-ca.mtimes(hx, f) - ca.jacobian(phi, sy.t) - rate_term(model, phi, p.name)
                   - alpha(phi) + p.sampled_margin * sy.dt)
            row = Row(u=ca.mtimes(hx, g), kdot=_tangent_jac(sy, phi))
            check = p.sample_exact and not _exact(sy, phi, f, g)
            add(p.name, "piece", True, row, lo0, imp, phi if check else None, alpha, True)
        else:
            for j, cr in enumerate(p.rows):
                add(p.name, "piece", True, cr, SX(cr.lo), imp,
                    e if p.sample_exact and j == 0 else None, alpha, True)
    for c in model.rhos:
        e = c.expr
        if c.rows is None:
            lo0 = (-ca.jacobian(e, sy.t) - rate_term(model, e, c.name) - alpha_rho(e)
                   + c.sampled_margin * sy.dt)
            check = c.sample_exact and not _exact(sy, e, f, g)
            add(c.name, "rho", True, Row(kdot=_tangent_jac(sy, e)), lo0, SX(1),
                e if check else None, alpha_rho, False)
        else:
            for j, cr in enumerate(c.rows):
                add(c.name, "rho", True, cr, SX(cr.lo), SX(1),
                    e if c.sample_exact and j == 0 else None, alpha_rho, False)
    for ex in model.extras:
        add(ex.name, "row", ex.soft, ex.row, SX(ex.row.lo), SX(1), None, None, False)

    # LMIs (eq. 25): vec R, ∂vec R/∂k as (n_kd × C), rhs; guard margins at k⁺
    lmi_R, lmi_D, lmi_rhs, lmi_next, sizes, depends = [], [], [], [], [], []
    lam_now: list[SX] = []
    lam_next: list[SX] = []
    for L in model.lmis:
        R = L.R
        vR = ca.vec(R)
        J = _tangent_jac(sy, vR)  # (r², n_kd)
        lmi_R.append(vR)
        lmi_D.append(J.T)
        lmi_rhs.append(-L.gamma * vR - ca.jacobian(vR, sy.t))
        sizes.append(R.size1())
        depends.append(tuple(c for c in range(n_kd)
                             if not all(J[i, c].is_zero() for i in range(J.size1()))))
        Rn = ca.substitute(R, ca.vertcat(sy.k, sy.t), ca.vertcat(k_next, t_next))
        if R.size1() <= 2:
            lam_now.append(_lam_min(R))
            lam_next.append(_lam_min(Rn))
        else:
            lam_next.append(SX(math.nan))
            lmi_next.append(ca.vec(Rn))
    rho_next = []
    for c in model.rhos:
        w, w_next = worst_next(model, c.expr)
        rho_next.append(ca.substitute([c.expr], [sy.k, sy.t, w], [k_next, t_next, w_next])[0])

    n_z = n_u + n_kd
    n_main = len(specs) - len(model.extras)
    cut = ca.jacobian(_dense(d_rows[:n_main]), sy.z) if n_main else SX(0, n_z)
    specs = [_joined(spec, cut, i) if spec.checked else spec for i, spec in enumerate(specs)]

    def block(parts: list[SX]) -> SX:
        return ca.densify(ca.vertcat(*parts).T) if parts else SX(n_z, 0)

    lmi = ca.vertcat(*lmi_R, ca.vec(ca.horzcat(*lmi_D)), *lmi_rhs) if lmi_R else SX(0, 1)
    rec = ca.vertcat(*h, *on, *[c.expr for c in model.rhos])
    q = ca.vertcat(-2.0 * ca.mtimes(W, sy.uref), SX.zeros(n_kd))
    checksum = ca.sum1(ca.vertcat(*chk, rec, lmi, q))
    margin = h[0]
    for e in [*h[1:], *[c.expr for c in model.rhos], *lam_now]:
        margin = ca.fmin(margin, e)
    inp = ca.vertcat(sy.x, sy.k, sy.t, sy.w, sy.dt, sy.uref, s, sy.z)
    rows_out = [block(a_rows[:n_main]), _dense(lo_rows[:n_main]), _dense(hi_rows[:n_main]),
                block(a_rows[n_main:]), _dense(lo_rows[n_main:]), _dense(hi_rows[n_main:]),
                rec, lmi, q, ca.vertcat(margin, checksum)]
    next_out = [_dense(d_rows), _dense(e_rows), _dense(rho_next + lam_next), k_next,
                _dense(lmi_next), x_next]
    rows_fn = ca.Function(f"{model.name}_rows", [inp], [ca.densify(resolve(e)) for e in rows_out])
    next_fn = ca.Function(f"{model.name}_next", [inp], [ca.densify(resolve(e)) for e in next_out])
    cut_fn = ca.Function(f"{model.name}_cut", [inp], [ca.densify(resolve(cut.T))])
    return Derived(tuple(specs), tuple(sizes), tuple(depends), inp.numel(), rows_fn, next_fn,
                   cut_fn, tuple(degrees))


def _joined(spec: RowSpec, cut: SX, i: int) -> RowSpec:
    """``spec`` with its pattern joined with row ``i`` of the cut Jacobian's."""
    sp = cut.sparsity()
    cols = {c for c in range(cut.size2()) if sp.has_nz(i, c)}
    pattern = tuple(p or c in cols for c, p in enumerate(spec.pattern))
    return RowSpec(spec.owner, spec.kind, spec.soft, spec.checked, pattern, spec.affine)


def _exact(sy: _Symbols, phi: SX, f: SX, g: SX) -> bool:
    """Whether φ's default row is its exact one-step condition (so it needs no check).

    It is when ψ(x, ξ, t) = φ(x, retract(k, ξ), t) is affine in (x, ξ, t) jointly (for a
    Euclidean k: φ affine in (x, k, t)), no measured input enters and f, g are constant where
    φ depends on x: then φ(x̂⁺, k⁺, t + dt) − φ is dt times the row's rate exactly, since RK4 of
    a constant field is the Euler step.
    """
    if sy.w.numel() and ca.depends_on(phi, sy.w):
        return False
    psi = ca.substitute(phi, sy.k, _retract(sy.m, sy.k, sy.xi))
    xxt = ca.vertcat(sy.x, sy.xi, sy.t)
    if ca.depends_on(ca.jacobian(psi, xxt), xxt):
        return False
    if sy.x.numel() and ca.depends_on(phi, sy.x):
        return not (ca.depends_on(f, sy.x) or ca.depends_on(g, sy.x))
    return True


def _lam_min(R: SX) -> SX:
    """λ_min of a 1×1 or symmetric 2×2 matrix in closed form (mean − radius)."""
    if R.size1() == 1:
        return R[0, 0]
    half = 0.5 * (R[0, 0] - R[1, 1])
    return 0.5 * (R[0, 0] + R[1, 1]) - ca.sqrt(half * half + R[0, 1] * R[0, 1])


def _dense(parts: list[SX]) -> SX:
    return ca.densify(ca.vertcat(*parts)) if parts else SX(0, 1)


def _const(e: Any) -> float:
    """The value of a constant bound, NaN for an expression."""
    sx = SX(e)
    return float(sx) if sx.is_constant() else math.nan


def _n_rows(model: Model, degrees: list[int]) -> int:
    return (sum(r if p.rows is None else len(p.rows) for p, r in zip(model.pieces, degrees,
                                                                     strict=True))
            + sum(1 if c.rows is None else len(c.rows) for c in model.rhos)
            + len(model.extras))
