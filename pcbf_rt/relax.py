"""Exact-penalty slack relaxation of an infeasible PCBF-QP step (design §6).

The relaxed QP adds one slack s_i ≥ 0 per soft row (barrier and parameter rows):

    minimise ½ zᵀPz + qᵀz + w·Σ s_i + ½ε‖s‖²   s.t.  lo_i ≤ a_iᵀz + s_i (soft rows),
                                                       input rows unchanged, s ≥ 0.

For w larger than the largest multiplier of the soft rows the penalty is exact: the relaxed
solution has s = 0 and equals the PCBF-QP solution whenever the PCBF-QP is feasible. The
quadratic term keeps the Hessian positive definite (DAQP needs it) without affecting exactness,
because ∂(½ε s²)/∂s = 0 at s = 0: the optimality condition for s_i = 0 is λ_i ≤ w whatever ε.
So ε = 1 keeps the QP well scaled (with ε = 1e-6 and w = 1e6 every backend fails on it).
Multipliers of the adaptive-cruise rows reach ≈ 4/dt near a stop (the h0/ρ1 rows meet at an
angle ≈ dt), so w = 1e5 covers dt ≥ 1e-4. It is compiled once, next to the
main QP, and only solved (cold) on steps where the main QP fails.

The parameter constraints' rows weigh ``RHO_PRIORITY`` times more: a ρ row alone can always be
met by moving k, so when the barrier rows cannot all be met the relaxation lets h fall faster
than α allows rather than let k leave D_ρ — a k outside D_ρ loses the guarantee even where
h is large (on equal weights a double integrator closing too fast for α keeps k̇ = 0 while
an orbiting obstacle moves out of the keep-out disk).
"""

from __future__ import annotations

import numpy as np

from pcbf_rt.compiler import CompiledQP, QpData
from pcbf_rt.constraints.base import FloatArray, IntArray

DEFAULT_WEIGHT = 1e5
RHO_PRIORITY = 100.0
"""Weight of a ρ row's slack relative to a barrier row's."""
_EPS = 1.0


class SlackQP(QpData):
    """Relaxed copy of a compiled QP with one ℓ1-penalised slack per soft row.

    Attributes:
        weight: Penalty w on Σ s_i.
        n_slack: Number of slack variables.
    """

    def __init__(self, qp: CompiledQP, weight: float = DEFAULT_WEIGHT,
                 heavy_rows: IntArray | None = None) -> None:
        """Build the relaxation of ``qp``.

        Args:
            qp: The main compiled QP.
            weight: Exact-penalty weight w (> largest expected multiplier).
            heavy_rows: Rows of ``qp`` whose slack weighs RHO_PRIORITY·w (module doc).
        """
        self.main = qp
        self.weight = weight
        soft = np.flatnonzero(qp.soft_rows)
        self.n_slack = soft.size
        nz, ns, nr = qp.n_z, soft.size, qp.n_rows
        P = np.zeros((nz + ns, nz + ns))
        P[:nz, :nz] = qp.P
        P[nz:, nz:] = _EPS * np.eye(ns)
        pattern = np.zeros((nr + ns, nz + ns), dtype=bool)
        pattern[:nr, :nz] = qp.pattern
        pattern[soft, nz + np.arange(ns)] = True
        pattern[nr + np.arange(ns), nz + np.arange(ns)] = True
        super().__init__(P, pattern)
        self.A[soft, nz + np.arange(ns)] = 1.0
        self.A[nr + np.arange(ns), nz + np.arange(ns)] = 1.0
        self.lo[nr:] = 0.0
        self.q[nz:] = weight
        if heavy_rows is not None and len(heavy_rows):
            self.q[nz:][np.isin(soft, heavy_rows)] = weight * RHO_PRIORITY
        self._soft = soft

    def sync(self) -> None:
        """Copy the main QP's current values in (rare path: only after a failed solve)."""
        qp = self.main
        nz, nr = qp.n_z, qp.n_rows
        self.q[:nz] = qp.q
        self.A[:nr, :nz] = qp.A
        self.lo[:nr] = qp.lo
        self.hi[:nr] = qp.hi

    def slack(self, z: FloatArray) -> float:
        """Total slack Σ s_i of a relaxed solution ``z`` (shape (n_z + n_slack,))."""
        return float(np.sum(np.maximum(z[self.main.n_z:], 0.0)))
