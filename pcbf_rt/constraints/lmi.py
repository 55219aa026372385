"""LMI parameter constraints R(k, t) ⪰ 0 by eigen-decomposition cuts (paper eq. 20–25; docs/lmi.md).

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
refinement slot, else the kept cut slackest at the answer; kept cuts stay and are re-evaluated
at every later step's k (warm cuts, :meth:`LmiRows.fill`); slots never used keep lower bound
−∞. By default (``predict=True``) a 2×2 LMI's null direction extrapolated from the last two
answers replaces its nearest kept cut at each step (:meth:`LmiRows._predict`), which removes
most re-solves (docs/lmi.md §2).

The block reads R, ∂R/∂k and the right-hand sides −γ_R vec R − vec ∂R/∂t from its ``data``
buffer, which the problem's evaluator fills (:mod:`pcbf_rt.evaluation`); it never calls model
code. 2×2 eigen-decompositions are computed in closed form on floats
(:mod:`pcbf_rt.constraints.lmi_small`), larger ones with ``numpy.linalg.eigh``. The
sample-exact guard reads λ_min R(k⁺) from the evaluator too (:mod:`pcbf_rt.guard`).
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi_layout import (
    DEFAULT_N_REFINE,
    DEFAULT_TOL,
    LmiLayout,
    LmiSpec,
    LmiState,
    default_n_refine,
)
from pcbf_rt.constraints.lmi_small import lam_min2, proj2, sym_eig

MERGE_COS = math.cos(1e-3)
"""Cosine of the closest angle (in e = (cos 2θ, sin 2θ)) that a predicting 2×2 LMI lets its
predicted cut come to another of its cuts: a refinement cut closer to the step's predicted
cut overwrites it (:meth:`LmiRows._predict_slot`), and a prediction with two kept cuts
closer is not written (:meth:`LmiRows._predict`): DAQP cycled on such nearly parallel pairs
(docs/lmi.md §2)."""

PREDICT_SLACK = 1e3
"""A 2×2 LMI gets a predicted cut only if λ_min(Ṙ + γ_R R) at the last answer was ≤
PREDICT_SLACK·tol, i.e. its condition was (nearly) binding (docs/lmi.md §2)."""

_NO_LAM: tuple[list[float] | None, float] = (None, 0.0)
"""``LmiState.lam_at`` before refine has evaluated M this step."""

__all__ = ["DEFAULT_N_REFINE", "DEFAULT_TOL", "LmiRows", "LmiSpec", "default_n_refine"]


class LmiRows(LmiLayout):
    """Eigen-cut rows with refinement for one or more LMI constraints (module doc).

    Args and attributes: see :class:`~pcbf_rt.constraints.lmi_layout.LmiLayout`.
    """

    # -------------------------------------------------------------------- step
    def fill(self) -> None:
        """Diagonalise each R (from ``data``), write its r eigen-cuts and re-evaluate kept cuts.

        Every row is a cut vec(ζζᵀ)·(Σ_l ∂vec R/∂k_l k̇_l) ≥ vec(ζζᵀ)·rhs of some direction ζ
        (eq. 25 along ζ), so all rows of all LMIs come from two matrix products with the
        stacked direction matrix Z: A = Z·∂vec R/∂k, lo = Z·rhs. Any direction gives a cut
        that the exact condition implies, so refinement cuts of earlier steps are kept and
        re-evaluated at this step's k (*warm cuts*): that tightens the relaxation without
        changing the exact answer, and the directions that bound the last answer usually
        bound this one's, which saves most re-solves. A slot once used never returns to −∞
        (DAQP 0.11 returns NaN when a bound of a row in its working set becomes infinite).
        """
        Rl = self._Rv.tolist() if self._any_small else []
        Zb = self._Z_bytes
        for s in self._states:
            if s.small:
                o = s.off
                lo, hi, p, q = proj2(Rl[o], Rl[o + 1], Rl[o + 3])
                s.eig[0], s.eig[1] = lo, hi
                s.pack_eig.pack_into(Zb, s.eig_rows_at, 0.5 - p, -q, -q, 0.5 + p,
                                     0.5 + p, q, q, 0.5 - p)
            else:
                sym_eig(s.R, s.eig, s.V)
                V = s.V
                np.multiply(V[:, None, :], V[None, :, :], out=s.W3)  # W[:, j] = vec(ξ_jξ_jᵀ)
                self._Z[s.row0:s.row0 + s.r, s.off:s.off + s.rr] = s.W.T
            s.used = 0
            s.lam_at = _NO_LAM
        if self._any_small:
            self._rhs_l = self._rhs.tolist()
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
        takes a row of its own: a second cut almost parallel to a kept one makes DAQP cycle
        (exit −2) on some steps of randomized campaigns. So the prediction is not written at
        all where a second kept cut is also within :data:`MERGE_COS` of it (the kept cuts
        stand in), and :meth:`refine` overwrites the predicted cut with a refinement cut that
        close to it (:meth:`_predict_slot`). Any direction gives a cut the exact condition
        implies, so this only moves the relaxation; it saves most re-solves where an active
        LMI's null direction turns smoothly (docs/lmi.md §2). Floats only (the slots'
        directions are kept as ``slot_pq``).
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

    def refine(self, kdot: FloatArray) -> bool:
        """Add the cut of λ_min(Ṙ(k̇*) + γ_R R) for every LMI where it is < −tol.

        An LMI larger than 2×2 gets one cut per eigenvalue of M below −tol (most negative
        first, within its per-step budget of n_refine cuts): at a repeated λ_min(R) = 0 the
        exact condition bounds a whole eigenspace of Ṙ, and one direction per re-solve used up
        the budget first (docs/lmi.md §2). A 2×2 LMI gets λ_min's cut.

        Args:
            kdot: The answer's k̇, shape (n_kd,).

        Returns:
            Whether rows changed (the QP must be solved again).
        """
        kd = kdot.tolist()
        Ml = self._rates(kdot)
        changed = False
        for s in self._states:
            if s.used >= s.n_refine:
                continue
            if s.small:
                o = s.off
                lam, _, p, q = proj2(Ml[o], Ml[o + 1], Ml[o + 3])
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
            slot = self._predict_slot(s, p, q) if s.predicts else self._slot(s)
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
        overwrites it instead of taking a row next to it: DAQP can cycle (exit −2) on the
        nearly parallel pair, the predicted cut within a few 1e-5 rad of the refinement cut
        (docs/lmi.md §2). The refinement cut is the exact condition's own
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

        All of them for r > 2; λ_min's alone for r = 2 (as the closed-form path, which 2×2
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

    def matrices(self, i: int) -> tuple[FloatArray, FloatArray]:
        """(γ_R R + ∂R/∂t, ∂R/∂k) of LMI i at this step, shapes (r, r) and (n_kd, r, r).

        For the exact-SDP reference (:mod:`pcbf_rt.sdp`): Ṙ(k̇) + γ_R R = M0 + Σ_l dR_l k̇_l.
        """
        s = self._states[i]
        cols = slice(s.off, s.off + s.rr)
        M0 = -self._rhs[cols].reshape(s.r, s.r)
        dR = self._DR[cols].T.reshape(-1, s.r, s.r)
        return M0, dR

    def lam_min(self) -> float:
        """Smallest eigenvalue over the LMIs' R at this step (after :meth:`fill`)."""
        return min(float(s.eig[0]) for s in self._states)

    def report(self, out: FloatArray, kdot: FloatArray) -> None:
        """Per LMI: eigenvalues of R (ascending), λ_min(Ṙ(k̇) + γ_R R), refinement cuts added.

        The last is named ``<lmi>.rounds``: one cut per round for a 2×2 LMI, one per negative
        eigenvalue of M and round for a larger one.

        Args:
            out: Output, shape (len(report_names),).
            kdot: The chosen answer's k̇, shape (n_kd,).
        """
        kd = kdot.tolist()
        Ml: list[float] | None = None
        vals: list[float] = []
        for s in self._states:
            vals += s.eig.tolist()
            at, lam = s.lam_at  # refine's last evaluation is usually at the final k̇
            if at != kd:
                if Ml is None:
                    Ml = self._rates(kdot)
                lam = self._lam_min(s, Ml)
            vals += (lam, s.used)
        out[:] = vals
