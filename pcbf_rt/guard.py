"""The sample-exact guard on the parameter step k⁺ = retract(k, dt·k̇) (docs/sampled.md).

k is the filter's own state, so its constraints can be kept exactly at every sample: after the
answer is chosen, the evaluator's one-step function gives every guard margin at k⁺ (ρ_i and
λ_min of each LMI at (k⁺, t + dt), with the worst next measured inputs). If one is below −τ the
guard backtracks the k-step, s ∈ {½, ¼, …, 2⁻²⁹, 0}, and keeps the largest s whose margins all
pass. Holding k (s = 0) is not always safe: a constraint that moves with time or with a
measured input (an orbiting obstacle) can leave a held k behind. When no candidate passes, the
guard keeps the candidate with the largest smallest margin — a recovery step, never a silent
hold — and says so when that margin is below −safe_tol, the filter's safe-set tolerance (the
step's status becomes ``unsafe``).

τ = GUARD_TOL + row_tol (``Backend.row_tol``): a margin within the solver's accuracy of 0 is 0
to the QP, and halving a step for noise throws away the k̇ the barrier rows counted on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from pcbf_rt.constraints.base import FloatArray

GUARD_TOL = 1e-12
"""Rounding allowance of the guard (constraint units); τ adds the solver's row accuracy."""
HALVINGS = 30
"""Candidates s = 2⁻¹ … 2⁻²⁹, then 0."""


class Guard:
    """Backtracking of the k-step on the filter's buffers.

    Attributes:
        tau: The tolerance τ: a margin passes if it is ≥ −τ.
        safe_tol: A k⁺ whose smallest margin is ≥ −safe_tol is inside the safe set.
        enabled: Whether the guard backtracks (else k⁺ is taken as it is).
    """

    def __init__(self, g: FloatArray, R_next: FloatArray, big: Sequence[tuple[int, int]],
                 kdot: FloatArray, evaluate_next: Callable[[], None], tau: float,
                 safe_tol: float) -> None:
        """Bind to the buffers.

        Args:
            g: Guard margins from the evaluator (placeholders for LMIs larger than 2×2).
            R_next: vec R(k⁺) of those larger LMIs, concatenated.
            big: (index in g, side r) of each larger LMI.
            kdot: The answer's k̇ (scaled in place by a backtracking step).
            evaluate_next: Re-evaluates the one-step outputs at the current answer.
            tau: τ ≥ 0.
            safe_tol: The filter's safe-set tolerance (≥ τ).
        """
        self._g, self._R, self._big = g, R_next, tuple(big)
        self._small = [i for i in range(g.size) if i not in {j for j, _ in big}]
        self._kdot, self._next = kdot, evaluate_next
        self.tau = tau
        self.safe_tol = max(safe_tol, tau)
        self.enabled = True

    def margin(self) -> float:
        """The smallest guard margin at the evaluated k⁺ (−inf if one is NaN)."""
        vals = self._g.tolist()
        if self._big:
            vals = [vals[i] for i in self._small]
            off = 0
            for _, r in self._big:
                R = self._R[off:off + r * r].reshape(r, r)
                off += r * r
                vals.append(float(np.linalg.eigvalsh(R)[0]) if np.isfinite(R).all()
                            else -math.inf)
        total = sum(vals)
        if total != total:  # a NaN (or +inf and −inf together: −inf is the answer then)
            return -math.inf
        return min(vals) if vals else math.inf

    def step(self) -> tuple[float, bool]:
        """Check k⁺ and backtrack if needed (after the one-step outputs are at the answer).

        Returns:
            (s, ok): the fraction of the k-step kept, and whether k⁺ is inside the safe set
            (every margin ≥ −safe_tol).
        """
        first = self.margin()
        if first >= -self.tau or not self.enabled:
            return 1.0, first >= -self.safe_tol
        return self._backtrack(first)

    def _backtrack(self, first: float) -> tuple[float, bool]:
        kd = self._kdot.copy()
        best, best_scale = first, 1.0
        scale = 0.5
        for i in range(HALVINGS):
            s = 0.0 if i == HALVINGS - 1 else scale
            np.multiply(kd, s, out=self._kdot)
            self._next()
            m = self.margin()
            if m >= -self.tau:
                return s, True
            if m > best:
                best, best_scale = m, s
            scale *= 0.5
        np.multiply(kd, best_scale, out=self._kdot)
        self._next()
        return best_scale, best >= -self.safe_tol
