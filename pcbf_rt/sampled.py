"""Sample-exact rows without hand-derived margins (docs/design.md §5).

The rows of eq. 9 are continuous-time conditions: at a fixed step, under zero-order hold of u
and k̇, the change of a piece h_j (or of a ρ_i) over one step differs from dt times its rate
by a truncation of order dt². A row is *sample-exact* when the answer z satisfies the exact
one-step condition

    D_j(z) = (φ_j(x̂⁺, k⁺, t + dt, w⁺) − φ_j)/dt + α(φ_j) ≥ 0,

with x̂⁺ the model's RK4 step, k⁺ = retract(k, dt·k̇) and w⁺ the worst next measured input
(:mod:`pcbf_rt.symbolic.measured`); for linear α and γ·dt ≤ 1 it gives φ_j⁺ ≥ (1 − γdt)·φ_j,
so φ_j ≥ 0 carries from sample to sample. After each solve the evaluator's one-step function
gives D_j and the truncation E_j = (a_j·z − lo⁰_j) − D_j at the answer; every checked row with
D_j < −ε is tightened by its margin s_j := E_j + cushion (the lower bound becomes lo⁰_j + s_j)
and the QP is solved again, warm, within a bounded number of rounds. The margins carry over to
the next step (the truncation changes by O(dt) per step), so most steps need no extra solve.
"""

from __future__ import annotations

import math

from pcbf_rt.constraints.base import FloatArray, flat_view

CUSHION = 0.25
"""Relative cushion on a margin: s_j = E_j·(1 + CUSHION) + ε. The truncation at the next
step's answer differs by O(dt); without a cushion, margins carried over at exactly E_j needed
a re-solve on most binding steps (docs/design.md §5)."""
ROUNDS = 6
"""Most tightening re-solves per step."""


class SampleExact:
    """The margins s of the checked rows, on the evaluator's and the QP's buffers.

    Attributes:
        rows: Indices of the checked rows (in the smooth block).
        tol: ε, the tolerance on D [units of φ per s].
        rounds: Tightening re-solves of the current step.
    """

    def __init__(self, rows: list[int], s: FloatArray, lo: FloatArray, D: FloatArray,
                 E: FloatArray, tol: float) -> None:
        """Bind to the buffers.

        Args:
            rows: Indices of the checked rows.
            s: The margins (the evaluator's input), shape (n_s,).
            lo: The smooth rows' lower bounds in the QP, shape (n_s,).
            D: One-step conditions (evaluator output), shape (n_s,).
            E: Truncations (evaluator output), shape (n_s,).
            tol: ε > 0.
        """
        self.rows = rows
        self.tol = tol
        self.rounds = 0
        self._s, self._lo = flat_view(s), flat_view(lo)
        self._D, self._E = D, E
        self._sv = s

    def tighten(self) -> bool:
        """Raise every checked row's margin where D_j < −ε; whether any changed.

        Called after a one-step evaluation at the answer: the new margin is the row's
        truncation plus cushion, and a change means the QP must be solved again.
        """
        D = self._D.tolist()
        if min(D) >= -self.tol:
            return False
        E = self._E.tolist()
        s, lo, tol = self._s, self._lo, self.tol
        changed = False
        for i in self.rows:
            if D[i] < -tol:
                new = E[i] * (1.0 + CUSHION) + tol
                old = s[i]
                if new > old:  # finite or +inf (a worst case without bound): tighten
                    s[i] = new
                    lo[i] = lo[i] + (new - old) if math.isfinite(new) else math.inf
                    changed = True
        self.rounds += changed
        return changed

    def carry(self) -> None:
        """Set the margins for the next step from the truncation at the kept answer.

        A truncation within ε of 0 (an exact row, e.g. a ρ linear in k) needs no margin: the
        row then meets D ≥ −ε on its own, and a margin would only move the answer.
        """
        E = self._E.tolist()
        s, tol = self._s, self.tol
        for i in self.rows:
            e = E[i]
            s[i] = e * (1.0 + CUSHION) + tol if e > tol else 0.0

    def reset(self) -> None:
        """Forget the margins (a fresh filter)."""
        self._sv[:] = 0.0
        self.rounds = 0
