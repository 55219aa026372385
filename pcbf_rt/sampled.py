"""Sample-exact rows without hand-derived margins (docs/sampled.md).

The rows of eq. 9 are continuous-time conditions: at a fixed step, under zero-order hold of u
and k̇, the change of a piece h_j (or of a ρ_i) over one step differs from dt times its rate
by a truncation of order dt². A row is *sample-exact* when the answer z satisfies the exact
one-step condition

    D_j(z) = (φ_j(x̂⁺, k⁺, t + dt, w⁺) − φ_j)/dt + α(φ_j) ≥ 0,

with x̂⁺ the model's RK4 step, k⁺ = retract(k, dt·k̇) and w⁺ the worst next measured input
(:mod:`pcbf_rt.symbolic.measured`); for linear α and γ·dt ≤ 1 it gives φ_j⁺ ≥ (1 − γdt)·φ_j,
so φ_j ≥ 0 carries from sample to sample.

After each solve the evaluator's one-step function gives D_j and the truncation
E_j = (a_j·z − lo⁰_j) − D_j at the answer. For every checked row with D_j < −ε a *cut* — the
exact condition linearised at the answer,

    ∂D_j/∂z(z)·(z' − z) + D_j(z) ≥ ε,

goes into a pool of cut rows (:class:`CutRows`, emptied at the start of each step), the row
itself is lifted for the rest of the step (its cuts stand for it), and the QP is solved
again, warm, within a bounded number of rounds. The answer is accepted on D_j ≥ −ε itself,
whatever the rows were. Where D_j is concave in z (a ρ
concave in k, an LMI-like condition) every cut keeps the exact feasible set, so the cuts close
in on it from outside (Kelley's method); where D_j is convex (a piece convex in x or k) a cut
lies inside the exact set and one round is enough. Raising the row's own bound by E_j instead
is a fixed-point iteration that diverges when the truncation grows with the answer — a
concave ρ whose single row lets k̇ run along a narrow wedge that another row opens.

Between steps each checked row keeps a margin s_j = max(E_j, 0)·(1 + CUSHION) + ε from the
kept answer's truncation (the row's bound is lo⁰_j + s_j at the next step), since the
truncation changes by O(dt) per step: most steps then need no cut. A row that needed cuts
starts the next step with a *predicted cut* at the last answer (:meth:`SampleExact.begin`). A
step that does not end optimal carries neither, and a solve that fails under carried margins
is repeated without them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock, flat_view

CUSHION = 0.25
"""Relative cushion on a margin: s_j = E_j·(1 + CUSHION) + ε. The truncation at the next
step's answer differs by O(dt); without a cushion, margins carried over at exactly E_j needed
a re-solve on most binding steps (docs/sampled.md)."""
OVERSHOOT = 0.5
"""A cut of a row whose one-step condition is not affine in z aims past its linearisation by
this fraction of the violation: ∂D_j/∂z·(z' − z) + D_j(z) ≥ ε + OVERSHOOT·|D_j(z)|. Where the
exact set meets another row at a tangency, plain cuts close in only linearly (the violation
falls about fourfold per round); aiming past it reaches D_j ≥ −ε within the round
budget. The cut of a row whose D_j is affine in z is exact and aims at ε: an overshoot would
only over-tighten it — by a quarter of the leader's speed when a leader stops in the
high-order cruise (a ρ linear in k whose rate jumps), which made that step infeasible
(docs/sampled.md)."""
ROUNDS = 6
"""Most cut rounds (re-solves) per step."""


def shortfall_text(owner: str, d: float, rounds: int) -> str:
    """The record's words for a kept answer whose row ``owner`` misses D ≥ −ε by −d."""
    return f"{owner} misses its one-step condition by {-d:.3g} after {rounds} cut rounds"


class CutRows(RowBlock):
    """The pool of sample-exact cuts (module doc): rows unbounded until a round writes one.

    Attributes:
        owner_rows: The smooth row whose cut each pool row holds (−1: none), int32 — shared
            with the native engine, which writes it too.
        row_names: The smooth rows' owners (for messages).
    """

    name = "cuts"
    soft = True

    def __init__(self, n_rows: int, columns: BoolArray, row_names: tuple[str, ...]) -> None:
        """A pool of ``n_rows`` cuts that may touch ``columns`` (shape (n_z,))."""
        self.n_rows = n_rows
        self.columns = np.asarray(columns, dtype=bool)
        self.row_names = row_names
        self.owner_rows = np.full(n_rows, -1, dtype=np.int32)

    def pattern(self, layout: Layout) -> BoolArray:
        """Every cut may touch the checked rows' columns."""
        return np.tile(self.columns, (self.n_rows, 1))

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind; every cut starts unbounded."""
        super().bind(A, lo, hi)
        self.reset()

    def owner(self, row: int) -> str:
        """The row whose cut sits in pool row ``row``."""
        i = int(self.owner_rows[row])
        return f"sample-exact cut of {self.row_names[i]!r}" if i >= 0 else "sample-exact cut"

    def reset(self) -> None:
        """Empty the pool."""
        self.A[:] = 0.0
        self.lo[:] = -INF
        self.hi[:] = INF
        self.owner_rows[:] = -1


class SampleExact:
    """The margins s and cuts of the checked rows, on the evaluator's and the QP's buffers.

    Attributes:
        rows: Indices of the checked rows (in the smooth block).
        tol: ε, the tolerance on D [units of φ per s].
        rounds: Cut rounds of the current step.
        cuts: The pool of cut rows.
    """

    def __init__(self, rows: list[int], s: FloatArray, lo: FloatArray,
                 D: FloatArray, E: FloatArray, J: FloatArray, z: FloatArray,
                 cut: Callable[[], None], cuts: CutRows, tol: float,
                 affine: list[bool] | None = None) -> None:
        """Bind to the buffers.

        Args:
            rows: Indices of the checked rows.
            s: The margins (the evaluator's input), shape (n_s,).
            lo: The pieces' and ρ rows' lower bounds in the QP, shape (n_main,).
            D: One-step conditions (evaluator output), shape (n_s,).
            E: Truncations (evaluator output), shape (n_s,).
            J: ∂D/∂z (evaluator output of ``cut``), shape (n_main, n_z).
            z: The QP's solution buffer, shape (n_z,).
            cut: Evaluates J at the input vector's z (the answer).
            cuts: The pool the cuts go into (bound to the QP).
            tol: ε > 0.
            affine: Per smooth row, whether its one-step condition is affine in z (its cuts
                then aim at ε, else :data:`OVERSHOOT` past it); none by default.
        """
        self.rows = rows
        self.tol = tol
        self.rounds = 0
        self.cuts = cuts
        self._s, self._lo = flat_view(s), flat_view(lo)
        self._J, self._z, self._cut = J, z, cut
        self._D, self._E = D, E
        self._sv = s
        self._over = [0.0 if a else OVERSHOOT for a in (affine or [False] * s.size)]
        self._used = self._written = 0
        self._cut_rows: set[int] = set()  # rows cut in a round of this step
        self._sticky: list[int] = []  # rows that start the next step with a predicted cut

    def begin(self, evaluate_next: Callable[[], None]) -> None:
        """Start a step: no rounds yet, an empty pool, and the predicted cuts.

        A row that needed a cut in a round of the last step (which ended optimal) starts this
        one with a *predicted cut*: its cut at the last answer — still in the solution
        buffer — evaluated at this step's point. The last answer is within O(dt) of this one,
        so the first solve starts next to the exact set instead of wherever the plain row lets
        it run (on a concave ρ between two nearly opposite rows, without it the first answer
        runs to |k̇| ≈ 12 and six rounds do not bring it back; docs/sampled.md).
        """
        self.rounds = 0
        if self._used:
            pool = self.cuts
            pool.A[:self._used] = 0.0
            pool.lo[:self._used] = -INF
            self._used = self._written = 0
        self._cut_rows.clear()
        sticky = self._sticky
        if not sticky:
            return
        evaluate_next()
        self._cut()
        D = self._D.tolist()
        for i in sticky:
            if -INF < D[i] < INF:
                self._write(i, D[i])

    def _write(self, i: int, d: float) -> None:
        """Put row i's cut at the answer (D_i(z) = d) into the pool (:data:`OVERSHOOT`).

        Row i itself is lifted for the rest of the step: its cuts stand for it, and the
        first-order row can contradict the exact condition it approximates (a target that
        jumps between t and t + dt).
        """
        self._lo[i] = -INF
        pool, J = self.cuts, self._J
        slot = self._written % pool.n_rows
        pool.A[slot] = J[i]
        pool.lo[slot] = (float(J[i] @ self._z) - d + self.tol + self._over[i] * max(-d, 0.0)
                         if d > -INF else INF)
        pool.owner_rows[slot] = i
        self._written += 1
        self._used = min(pool.n_rows, self._written)

    def tighten(self) -> bool:
        """Cut every checked row whose one-step condition misses by more than ε; whether any.

        Called after a one-step evaluation at the answer; a cut means the QP must be solved
        again. When the pool is full the oldest cut is replaced.
        """
        D = self._D.tolist()
        if min(D) >= -self.tol:
            return False
        self._cut()
        tol = self.tol
        changed = False
        for i in self.rows:
            d = D[i]
            if d < -tol:
                self._write(i, d)
                self._cut_rows.add(i)
                changed = True
        self.rounds += changed
        return changed

    def shortfall(self) -> str:
        """Which row misses its one-step condition at the kept answer, and by how much.

        Returns:
            The record's error text, or '' when every checked row meets D ≥ −ε.
        """
        D = self._D.tolist()
        worst = min((D[i], i) for i in self.rows)
        if worst[0] >= -self.tol:
            return ""
        return shortfall_text(self.cuts.row_names[worst[1]], worst[0], self.rounds)

    def drop(self) -> bool:
        """Remove the carried margins from the QP's bounds; whether there were any."""
        s, lo = self._s, self._lo
        had = False
        for i in self.rows:
            if s[i] != 0.0:
                lo[i] = lo[i] - s[i]
                s[i] = 0.0
                had = True
        return had

    def carry(self, kept: bool) -> None:
        """Set the margins for the next step from the truncation at the kept answer.

        s_j = max(E_j, 0)·(1 + CUSHION) + ε: at least ε, so that a row binding at the next
        step's first answer meets D_j ≥ 0 rather than D_j ≥ −ε (accepting −ε step after step
        would let φ drift down to −ε/γ). A step that did not end optimal (``kept`` False)
        carries none.
        """
        s, tol = self._s, self.tol
        self._sticky = sorted(self._cut_rows) if kept else []
        if not kept:
            for i in self.rows:
                s[i] = 0.0
            return
        E = self._E.tolist()
        for i in self.rows:
            e = E[i]
            s[i] = e * (1.0 + CUSHION) + tol if e > 0.0 else tol

    def reset(self) -> None:
        """Forget the margins and cuts (a fresh filter)."""
        self._sv[:] = 0.0
        self.rounds = 0
        self.cuts.reset()
        self._used = self._written = 0
        self._cut_rows.clear()
        self._sticky = []
