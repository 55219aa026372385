"""The filter's k-step k⁺ = retract(k, dt·k̇) and its sample-exact guard (design §5).

:class:`KStep` is a part of :class:`pcbf_rt.filter.SafetyFilter`: after the solve the filter
advances the parameter along the chosen k̇ and, if some block has a guard margin (ρ_i ≥ 0,
λ_min(R_i) ≥ 0), halves the step until every margin at k⁺ passes, so every parameter
constraint holds at every sample by construction.

A margin passes at k⁺ if it is ≥ −τ, τ = GUARD_TOL + row_tol (``Backend.row_tol``, how far the
solver's answers may miss a row: DAQP's primal tolerance 1e-8, the iterative solvers' eps
1e-9). The guard is for what the continuous-time rows cannot see — the curvature of ρ or
λ_min(R) along the Euler step — and a margin within the solver's accuracy of 0 is 0 to the QP:
backtracking for it shrinks the barrier's k-terms for nothing. Measured with τ = 1e-12
(ProxSuite, adaptive-cruise campaign seed 7, run 114): ρ3 = v_max − v0 sat at 0, each
ProxSuite answer moved it by ≈ −9e-13 (its row error ≈ 1e-10 times dt), the guard halved 11
steps (down to 1/512) and h0 fell to −0.031 (allowance −1e-3), where DAQP on the same case
kept h0 ≥ 3.2e-3. τ does not scale with dt: under a persistent row error ε the rows
(ρ̇ ≥ −α(ρ)) hold ρ near −ε/γ_ρ, whatever the step. Every accepted k⁺ has margins ≥ −τ, so
halving down to k⁺ = k (margins non-decreasing in t) always ends the backtracking.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray, RowBlock, StepContext, flat_view

_GUARD_HALVINGS = 30
GUARD_TOL = 1e-12
"""Rounding allowance of the guard: rounding of ρ = 0 (e.g. d − p0 − ½v0² at a few metres,
ulp ≈ 1e-15) must not halve a step whose barrier rows counted on the full k̇ (measured: a
start exactly on ρ1 = 0 had its first step halved and h0 fell to −4e-4). The guard's
tolerance adds the solver's row accuracy (module doc)."""


class KStep:
    """The k-step and the guard's backtracking (design §5), on the filter's buffers."""

    dt: float
    _ctx: StepContext
    _check_guard: bool
    _guarded: Sequence[RowBlock]
    _guard_tau: float = GUARD_TOL

    def _bind_k_step(self, space: Any, k: FloatArray, k_next: FloatArray) -> None:
        """Keep views of k and k⁺ (the record snapshot's) and the retraction's fast paths.

        Args:
            space: The problem's parameter space (``retract``, optional ``retract_floats``).
            k: The current parameter, shape (n_k,).
            k_next: Where k⁺ is written, shape (n_k,).
        """
        self._retract: Callable[[FloatArray, FloatArray, FloatArray], None] = space.retract
        self._retract_floats: Callable[[list[float], list[float]], list[float]] | None = (
            getattr(space, "retract_floats", None))
        self._k, self._k_next = k, k_next
        self._k_bytes, self._k_next_bytes = k.data.cast("B"), k_next.data.cast("B")
        """Byte views: k⁺ is packed into k_next, and k ← k⁺ is one byte copy."""
        self._pack_k = struct.Struct(f"{space.dim}d").pack_into
        """Writes retract_floats' k⁺ into k_next (one call; it raises on a wrong length)."""
        self._dk = np.zeros(space.tangent_dim)
        self._dk_flat = flat_view(self._dk)

    @property
    def guard_tol(self) -> float:
        """The guard's tolerance τ = GUARD_TOL + row_tol (constraint units, module doc).

        A margin passes at k⁺ if it is ≥ −τ.
        """
        return self._guard_tau

    def _bind_guard(self, row_tol: float) -> None:
        """The guard's tolerance τ = GUARD_TOL + row_tol for a solver of that row accuracy."""
        self._guard_tau = GUARD_TOL + row_tol

    def _advance_k(self, kdot: FloatArray, t: float) -> float:
        """k_next = retract(k, s·dt·k̇) with the largest s ∈ {1, ½, ¼, …, 0} keeping ρ ≥ 0.

        ``kdot`` (a view of the snapshot) is scaled by the returned s in place.
        """
        dt = self.dt
        kd = kdot.tolist()
        rf = self._retract_floats
        if rf is not None:  # floats all the way (the step's k is ctx.ks)
            self._pack_k(self._k_next_bytes, 0, *rf(self._ctx.ks, [v * dt for v in kd]))
        else:
            self._retract_scaled(kd, dt)
        t_next = t + dt
        if not self._check_guard or self._guard_holds(t_next):
            return 1.0
        return self._backtrack(kdot, kd, t_next)

    def _retract_scaled(self, kd: list[float], h: float) -> None:
        """k_next = retract(k, h·k̇) through the arrays (k̇ given as floats)."""
        dk = self._dk_flat
        for i, v in enumerate(kd):
            dk[i] = v * h
        self._retract(self._k, self._dk, self._k_next)

    def _guard_holds(self, t_next: float) -> bool:
        """Whether every guarded block's margin at (k_next, t_next) is ≥ −τ."""
        floor = -self._guard_tau
        for block in self._guarded:
            if not block.guard_margin(self._k_next, t_next) >= floor:  # NaN fails too
                return False
        return True

    def _backtrack(self, kdot: FloatArray, kd: list[float], t_next: float) -> float:
        """The guard's halvings after the full step failed (design §5)."""
        scale = 0.5
        for _ in range(_GUARD_HALVINGS - 1):
            self._retract_scaled(kd, scale * self.dt)
            if self._guard_holds(t_next):
                kdot *= scale
                return scale
            scale *= 0.5
        self._k_next[:] = self._k
        kdot *= 0.0
        return 0.0
