"""LMI parameter constraints R(k, t) ⪰ 0 by eigen-decomposition cuts (paper eq. 20–25; design §4).

The PCBF-QP condition of an LMI constraint is Ṙ + γ_R R ⪰ 0 (eq. 25), with

    Ṙ(k̇) = Σ_l (∂R/∂k_l) k̇_l + ∂R/∂t,

linear in k̇ at fixed (k, t). Every step the block diagonalises R = Σ_j λ_j ξ_j ξ_jᵀ and imposes
one scalar row per eigenvector (an *eigen-cut*, eq. 25 restricted to ξ = ξ_j):

    Σ_l (ξ_jᵀ ∂R/∂k_l ξ_j) k̇_l ≥ −ξ_jᵀ (∂R/∂t) ξ_j − γ_R λ_j.

The cuts are necessary conditions of the LMI, so they relax it (an outer approximation).
**Refinement** recovers the exact condition: after a solve, M = Ṙ(k̇*) + γ_R R is formed; if
λ_min(M) < −tol, the cut of its eigenvector ζ (ζᵀṘ(k̇)ζ ≥ −γ_R ζᵀRζ) is added (for an LMI
larger than 2×2, one per eigenvalue below −tol) and the QP is re-solved warm. Each LMI owns
r + n_refine rows from compile time, so the sparsity never changes: a new cut takes a free
refinement slot, else the kept cut slackest at the answer;
kept cuts stay and are re-evaluated at every later step's k (warm cuts, :meth:`LmiRows.fill`);
slots never used keep lower bound −∞. By default (``predict=True``) a 2×2 LMI's
null direction extrapolated from the last two answers replaces its nearest kept cut at each
step (:meth:`LmiRows._predict`), which removes most re-solves (docs/lmi.md §2).

**Sampled-data guard.** The cuts are a continuous-time condition (d/dt λ_min = ξᵀṘξ ≥ −γλ_min
at a simple eigenvalue), but k moves by an Euler step. :meth:`LmiRows.guard_margin` returns
min_i λ_min(R_i(k, t)) so the filter's sample-exact guard backtracks any k-step that would leave
the cone. Backtracking is a last resort: it also shrinks the barrier's k-terms, so the defaults
(10 refinement rows per 2×2 LMI, r(r+1)/2 + r for a larger one, tol 1e-6) are chosen so
that it never fired in any measured replay.
``docs/lmi.md`` records the measurements behind the defaults.

Hot path: every buffer is preallocated at compile time (:mod:`pcbf_rt.constraints.lmi_layout`)
and all rows of the block come from two matrix products with its direction matrix; 2×2
eigen-projectors are computed in closed form on floats
(:func:`pcbf_rt.constraints.lmi_small.proj2`), larger eigen-decompositions with
``numpy.linalg.eigh``; 2×2 time-invariant LMIs offering ``evaluate2`` are filled on floats.
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.constraints.base import INF, FloatArray, StepContext
from pcbf_rt.constraints.lmi_layout import (
    DEFAULT_N_REFINE,
    DEFAULT_TOL,
    LmiLayout,
    LmiState,
    default_n_refine,
)
from pcbf_rt.constraints.lmi_small import lam_min2, proj2
from pcbf_rt.constraints.matrix_constraint import LmiConstraint, MatrixConstraint, sym_eig
from pcbf_rt.errors import ModelError

MERGE_COS = math.cos(1e-3)
"""Cosine of the closest angle (in e = (cos 2θ, sin 2θ)) that a predicting 2×2 LMI lets its
predicted cut come to another of its cuts: a refinement cut closer to the step's predicted
cut overwrites it (:meth:`LmiRows._predict_slot`), and a prediction with two kept cuts
closer is not written (:meth:`LmiRows._predict`). DAQP cycled (exit −2) on pairs 5e-5 rad
apart (seed-71 campaign, 46 of 5,000 runs); with the rule, none of the 5,000 (docs/lmi.md §2)."""

PREDICT_SLACK = 1e3
"""A 2×2 LMI gets a predicted cut only if λ_min(Ṙ + γ_R R) at the last answer was ≤
PREDICT_SLACK·tol, i.e. its condition was (nearly) binding. Measured on the §4.2 replay (500
steps): λ_min there is either within ±1e-6 of 0 or above 0.1 (R1: 438 steps, R2: 227, R3:
361), and a step after one above 1e-3 needed a refinement cut 4 times in 1,026, so the
prediction would have been wasted on two LMIs in three."""

_NO_LAM: tuple[list[float] | None, float] = (None, 0.0)
"""``LmiState.lam_at`` before refine has evaluated M this step."""

__all__ = ["DEFAULT_N_REFINE", "DEFAULT_TOL", "LmiConstraint", "LmiRows", "MatrixConstraint",
           "default_n_refine",
           "sym_eig"]


class LmiRows(LmiLayout):
    """Eigen-cut rows with refinement for one or more LMI constraints (module doc).

    Args and attributes: see :class:`~pcbf_rt.constraints.lmi_layout.LmiLayout`.
    """

    # -------------------------------------------------------------------- step
    def fill(self, ctx: StepContext) -> None:
        """Evaluate each R, diagonalise it, write its r eigen-cuts and re-evaluate kept cuts.

        Every row is a cut vec(ζζᵀ)·(Σ_l ∂vec R/∂k_l k̇_l) ≥ vec(ζζᵀ)·rhs of some direction ζ
        (eq. 25 along ζ), so all rows of all LMIs come from two matrix products with the
        stacked direction matrix Z: A = Z·∂vec R/∂k, lo = Z·rhs. Any direction gives a cut
        that the exact condition implies, so refinement cuts of earlier steps are kept and
        re-evaluated at this step's k (*warm cuts*): that tightens the relaxation without
        changing the exact answer, and the directions that bound the last answer usually
        bound this one's, which saves most re-solves. A slot once used never returns to −∞
        (DAQP 0.11 returns NaN when a bound of a row in its working set becomes infinite).
        """
        self._ctx = ctx
        if self._floats:
            self._fill_floats(ctx.ks, ctx.t)
        else:
            self._fill_arrays(ctx.k, ctx.t)
        if self._pred_states:
            self._predict()
        np.matmul(self._Z, self._DR, out=self._Ak)
        np.matmul(self._Z, self._rhs, out=self.lo)
        if self._n_free:
            self.lo += self._pen

    def _predict(self) -> None:
        """Write each 2×2 LMI's predicted cut: its null direction extrapolated one step.

        With e = (cos 2θ, sin 2θ) = 2(p, q) of λ_min's eigenvector of M at the last two steps'
        answers (``final_pq``, ``prev_pq``), the prediction advances the angle by its last
        step, e_pred = e₁²·ē₀ (unit complex numbers; e₁ alone after one step). It replaces the
        kept cut nearest to it (largest e_j·e_pred, i.e. (ζ_jᵀζ)²); an LMI without a kept cut
        (refinement never needed one) gets none, and no extra row to re-evaluate, nor one
        whose condition did not bind at the last answer (:data:`PREDICT_SLACK`). It never
        takes a row of its own: a second cut almost parallel to a kept one made DAQP cycle
        (exit −2, measured in campaigns). So the prediction is not written at all where a
        second kept cut is also within :data:`MERGE_COS` of it (the kept cuts stand in), and
        :meth:`refine` overwrites the predicted cut with a refinement cut that close to it
        (:meth:`_predict_slot`). Any direction gives a cut the exact condition implies, so
        this only moves the relaxation; it saves most re-solves where an active LMI's null
        direction turns smoothly (docs/lmi.md §2). Floats only (the slots' directions are
        kept as ``slot_pq``).
        """
        Zf, C = self._Zf, self._C
        slack = PREDICT_SLACK * self.tol
        for s in self._pred_states:
            fin = s.final_pq
            s.pred_slot = -1
            if fin is None:
                continue
            prev, s.prev_pq = s.prev_pq, fin
            pqs = s.slot_pq
            if not pqs or s.final_lam > slack:  # never cut, or not binding at the last answer
                continue
            p, q = fin
            if prev is not None and prev is not fin:
                a, b, c, d = 2.0 * p, 2.0 * q, 2.0 * prev[0], 2.0 * prev[1]
                re, im = a * c + b * d, b * c - a * d  # e₁·ē₀
                x, y = a * re - b * im, a * im + b * re
                n = math.hypot(x, y)
                if n > 0.0:
                    p, q = 0.5 * (x / n), 0.5 * (y / n)
            slot, best, second = 0, -2.0, -2.0
            for j, (pj, qj) in enumerate(pqs):  # ¼ e_j·e_pred, nearest = largest
                dot = pj * p + qj * q
                if dot > best:
                    slot, best, second = j, dot, best
                elif dot > second:
                    second = dot
            if 4.0 * second > MERGE_COS:  # two kept cuts are the prediction already
                continue
            pqs[slot] = (p, q)
            s.pred_slot, s.pred_pq = slot, (p, q)
            i = (s.first_slot + slot) * C + s.off
            Zf[i], Zf[i + 1], Zf[i + 2], Zf[i + 3] = 0.5 - p, -q, -q, 0.5 + p

    def _fill_floats(self, ks: list[float], t: float) -> None:
        """R, ∂R/∂k and rhs of every (2×2) LMI from ``evaluate2``, in one write; eigen-cuts."""
        g, n2 = self.gamma, self._n2
        Rs: list[float] = []
        Ds: list[float] = []
        Zb, hypot = self._Z_bytes, math.hypot
        for s, evaluate2, pack_eig, eig_at in self._float_plan:
            try:
                v = evaluate2(ks, t)
            except ModelError:
                raise
            except Exception as exc:  # a user model may raise anything: name the LMI
                raise ModelError(s.c.name, f"evaluate2 raised {type(exc).__name__}: "
                                           f"{exc}") from exc
            if len(v) != n2 or not math.isfinite(sum(v)):
                raise ModelError(s.c.name, f"evaluate2 must return {n2} finite numbers "
                                           f"(3 + 3·n_kd), got {v!r}")
            r11, r12, r22 = v[0], v[1], v[2]
            Rs += (r11, r12, r12, r22)
            d12 = v[4::3]
            Ds += v[3::3]
            Ds += d12
            Ds += d12
            Ds += v[5::3]
            # eigenvalues and eigen-cut rows: _eigen_cuts2 (proj2) written out, same operations
            # (the float and array paths' rows are compared bit for bit in test_lmi_floats;
            # the calls cost ≈ 1 µs of the §4.2 call, measured in alternating processes)
            mean, half = 0.5 * (r11 + r22), 0.5 * (r11 - r22)
            rad = hypot(half, r12)
            if rad > 0.0:
                p, q = 0.5 * (half / rad), 0.5 * (r12 / rad)
            else:
                p, q = math.copysign(0.5, half), 0.0
            s.eig2 = (mean - rad, mean + rad)
            pack_eig(Zb, eig_at, 0.5 - p, -q, -q, 0.5 + p, 0.5 + p, q, q, 0.5 - p)
            s.used = 0
            s.lam_at = _NO_LAM
        self._rhs_l = rhs = [-g * r for r in Rs]
        self._pack_data.pack_into(self._data_bytes, 0, *Rs, *Ds, *rhs)

    def _fill_arrays(self, k: FloatArray, t: float) -> None:
        """R, ∂R/∂k, ∂R/∂t through ``evaluate`` into the buffers; eigen-cuts; rhs."""
        for s in self._states:
            try:
                s.c.evaluate(k, t, s.R, s.dR, s.dRt)
            except ModelError:
                raise
            except Exception as exc:  # a user model may raise anything: name the LMI
                raise ModelError(s.c.name, f"evaluate raised {type(exc).__name__}: "
                                           f"{exc}") from exc
        data = self._data
        if not math.isfinite(float(np.dot(data, data))) and not np.isfinite(data).all():
            self._name_bad()
        Rl = self._Rv.tolist() if self._any_small else []
        for s in self._states:
            if s.small:
                o = s.off
                self._eigen_cuts2(s, Rl[o], Rl[o + 1], Rl[o + 3])
            else:
                sym_eig(s.R, s.eig, s.V)
                V = s.V
                np.multiply(V[:, None, :], V[None, :, :], out=s.W3)  # W[:, j] = vec(ξ_jξ_jᵀ)
                self._Z[s.row0:s.row0 + s.r, s.off:s.off + s.rr] = s.W.T
            s.used = 0
            s.lam_at = _NO_LAM
        rhs = self._rhs
        np.multiply(self._Rv, -self.gamma, out=rhs)
        if self._time_varying:
            rhs -= self._dRtv
        if self._any_small:
            self._rhs_l = rhs.tolist()

    def _eigen_cuts2(self, s: LmiState, r11: float, r12: float, r22: float) -> None:
        """A 2×2 LMI's eigenvalues and its two eigen-cut rows of Z (ξ_min, then ξ_max).

        One struct write; its padding zeroes the other LMIs' columns of these two rows, which
        are zero (Z is block-diagonal).
        """
        lo, hi, p, q = proj2(r11, r12, r22)
        s.eig2 = (lo, hi)
        s.pack_eig.pack_into(self._Z_bytes, s.eig_rows_at, 0.5 - p, -q, -q, 0.5 + p,
                             0.5 + p, q, q, 0.5 - p)

    def _name_bad(self) -> None:
        """Raise ModelError naming the first LMI whose R, ∂R/∂k or ∂R/∂t is not finite."""
        for s in self._states:
            if not (np.isfinite(s.R).all() and np.isfinite(s.dR).all()
                    and np.isfinite(s.dRt).all()):
                raise ModelError(s.c.name, "R, ∂R/∂k or ∂R/∂t is not finite")

    def _kdot_of(self, z: FloatArray) -> FloatArray:
        """The k̇ part of z = (u, k̇) (a view, kept while the caller passes the same buffer)."""
        if z is not self._z_of_kdot:
            self._z_of_kdot, self._kdot = z, z[self._m:]
        return self._kdot

    def _rates(self, kdot: FloatArray) -> list[float]:
        """Stacked vec M = Σ_l ∂vec R/∂k_l k̇_l − rhs = vec(Ṙ(k̇) + γ_R R) (eq. 25) in ``_Mv``.

        Returns:
            ``_Mv`` as floats if some LMI is 2×2 (else empty).
        """
        M = self._Mv
        np.matmul(self._DR, kdot, out=M)
        M -= self._rhs
        return M.tolist() if self._any_small else []

    def _lam_min(self, s: LmiState, Ml: list[float]) -> float:
        """λ_min of LMI s's M (from :meth:`_rates`); for r > 2 its eigenvector is in s.VM[:, 0]."""
        if s.small:
            o = s.off
            return lam_min2((Ml[o], Ml[o + 1], Ml[o + 3]))
        sym_eig(self._Mv[s.off:s.off + s.rr].reshape(s.r, s.r), s.wM, s.VM)
        return float(s.wM[0])

    def _slot(self, s: LmiState) -> int:
        """Refinement slot for a new cut: a free one, else the kept cut slackest at M.

        ``_Mv`` holds vec(Ṙ(k̇*) + γ_R R) at the current answer, so the slack of slot j is
        Z_j·vec(M) = ζ_jᵀMζ_j. Cuts added this step bind the answer (slack ≈ 0), so they are
        not the ones replaced.
        """
        f = s.filled
        if f < s.n_refine:
            s.filled = f + 1
            self._n_free -= 1
            return f
        np.matmul(s.Z_slots, s.M, out=s.slack)
        return int(s.slack.argmax())

    def refine(self, ctx: StepContext) -> bool:
        """Add the cut of λ_min(Ṙ(k̇*) + γ_R R) for every LMI where it is < −tol.

        An LMI larger than 2×2 gets one cut per eigenvalue of M below −tol (most negative
        first, within its per-step budget of n_refine cuts): at a repeated λ_min(R) = 0 the
        exact condition bounds a whole eigenspace of Ṙ, and one direction per re-solve used up
        the budget first (docs/lmi.md §2). A 2×2 LMI gets λ_min's cut.
        """
        kdot = self._kdot_of(ctx.z)
        kd = kdot.tolist()
        Ml = self._rates(kdot)
        changed = False
        hypot = math.hypot
        for s in self._states:
            if s.used >= s.n_refine:
                continue
            if s.small:  # proj2 of M written out, same operations (test_lmi_predict checks)
                o = s.off
                m11, m12, m22 = Ml[o], Ml[o + 1], Ml[o + 3]
                half = 0.5 * (m11 - m22)
                rad = hypot(half, m12)
                lam = 0.5 * (m11 + m22) - rad
                if rad > 0.0:
                    p, q = 0.5 * (half / rad), 0.5 * (m12 / rad)
                else:
                    p, q = math.copysign(0.5, half), 0.0
                if s.predicts:
                    s.final_pq, s.final_lam = (p, q), lam
            else:
                lam = self._lam_min(s, Ml)
            s.lam_at = (kd, lam)
            if lam >= -self.tol:
                continue
            changed = True
            if not s.small:
                self._add_cuts(s)
                continue
            if s.predicts:
                slot = self._predict_slot(s, p, q)
            else:
                slot = self._slot(s)
            row = s.first_slot + slot
            z_row, a_row = self._row_views[row]
            # vec(ζζᵀ) of λ_min's eigenvector ζ, written on floats
            xx, xy, yy = 0.5 - p, -q, 0.5 + p
            i = row * self._C + o
            Zf = self._Zf
            Zf[i], Zf[i + 1], Zf[i + 2], Zf[i + 3] = xx, xy, xy, yy
            rl = self._rhs_l
            self._lof[row] = xx * rl[o] + xy * rl[o + 1] + xy * rl[o + 2] + yy * rl[o + 3]
            np.matmul(z_row, self._DR, out=a_row)
            self._pen_f[row] = 0.0
            s.used += 1
        return changed

    def _predict_slot(self, s: LmiState, p: float, q: float) -> int:
        """The slot for a predicting LMI's new cut (p, q); keeps ``slot_pq`` up to date.

        A cut almost parallel to this step's predicted cut (e·e_pred > :data:`MERGE_COS`)
        overwrites it instead of taking a row next to it: DAQP cycled (exit −2) on the nearly
        parallel pair, the predicted cut within a few 1e-5 rad of the refinement cut, in 46 of
        5,000 campaign runs (docs/lmi.md §2). The refinement cut is the exact condition's own
        direction at the answer, the predicted one a guess, so nothing the exact answer needs
        is lost; the refinement's criterion is unchanged.
        """
        ps = s.pred_slot
        if ps >= 0:
            pp, qp = s.pred_pq
            if 4.0 * (p * pp + q * qp) > MERGE_COS:
                s.pred_slot = -1
                s.slot_pq[ps] = (p, q)
                return ps
        slot = self._slot(s)
        if slot == ps:
            s.pred_slot = -1
        pqs = s.slot_pq
        if slot < len(pqs):
            pqs[slot] = (p, q)
        else:
            pqs.append((p, q))
        return slot

    def _add_cuts(self, s: LmiState) -> None:
        """Cuts of the eigenvectors of M (``_lam_min``'s s.wM, s.VM) with eigenvalue < −tol.

        All of them for r > 2; λ_min's alone for r = 2 (as the float path, which the 2×2
        LMIs normally take).
        """
        last = 0 if s.r == 2 else s.r - 1
        for j, lam in enumerate(s.wM.tolist()):  # ascending
            if lam >= -self.tol or s.used >= s.n_refine or j > last:
                return
            row = s.first_slot + self._slot(s)
            z_row, a_row = self._row_views[row]
            zeta = s.VM[:, j]
            np.multiply(zeta[:, None], zeta[None, :], out=s.ZZ)
            z_row[s.off:s.off + s.rr] = s.ZZ.reshape(-1)
            self._lof[row] = float(np.dot(z_row, self._rhs))
            np.matmul(z_row, self._DR, out=a_row)
            self._pen_f[row] = 0.0
            s.used += 1

    def report(self, out: FloatArray) -> None:
        """Per LMI: eigenvalues of R (ascending), λ_min(Ṙ(k̇) + γ_R R), refinement cuts added.

        The last is named ``<lmi>.rounds``: one cut per round for a 2×2 LMI, one per negative
        eigenvalue of M and round for a larger one.
        """
        ctx = self._ctx  # the filter reports with ctx.z = the chosen solution
        kdot = self._kdot_of(ctx.z) if ctx is not None else None
        kd = kdot.tolist() if kdot is not None else []
        Ml: list[float] | None = None
        vals: list[float] = []
        for s in self._states:
            if s.small:
                vals += s.eig2
            else:
                vals += s.eig.tolist()
            if kdot is None:
                lam = math.nan
            else:
                at, lam = s.lam_at  # refine's last evaluation is usually at the final k̇
                if at != kd:
                    if Ml is None:
                        Ml = self._rates(kdot)
                    lam = self._lam_min(s, Ml)
            vals += (lam, s.used)
        if out is not self._report_out:  # the filter passes the same view at every call
            if not (out.flags.c_contiguous and out.dtype == np.float64):
                out[:] = vals
                return
            self._report_out, self._report_bytes = out, out.data.cast("B")
        self._pack_report.pack_into(self._report_bytes, 0, *vals)

    def guard_margin(self, k: FloatArray, t: float) -> float:
        """Return min_i λ_min(R_i(k, t)) for the sample-exact guard (design §5).

        −inf if some R_i is not finite (the guard then halves the step). Also usable on a
        block that no filter compiled (e.g. to check a start point).
        """
        best = INF
        if not self._states:
            for c in self.constraints:
                R = np.zeros((c.size, c.size))
                c.value(k, t, R)
                best = min(best, float(np.linalg.eigvalsh(R)[0]))
            return best if best == best else -INF
        kl: list[float] | None = None
        for s in self._states:
            if s.value2:  # floats all the way (the §4.2 LMIs)
                if kl is None:
                    kl = k.tolist()
                lam = lam_min2(s.c.value2(kl, t))
            else:
                s.c.value(k, t, s.guard_R)
                if s.r == 2:
                    (a, b), (_, d) = s.guard_R.tolist()
                    lam = lam_min2((a, b, d))
                else:
                    sym_eig(s.guard_R, s.wM, s.VM)
                    lam = float(s.wM[0])
            if not lam >= best:  # also NaN: a non-finite R must not pass the guard
                best = lam if lam == lam else -INF
        return best
