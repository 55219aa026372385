"""Exact-SDP reference for LMI parameter constraints (eq. 25; docs/lmi.md §5): never the hot path.

The same step the cut QP solves, with every LMI imposed as a true semidefinite constraint:

    minimise ½ zᵀPz + qᵀz   s.t.  lo ≤ A z ≤ hi            (every non-LMI row of the step)
                                  Ṙ_i(k̇) + γ_R R_i ⪰ 0      (eq. 25, one per LMI)

with Ṙ_i(k̇) = Σ_l ∂R_i/∂k_l k̇_l + ∂R_i/∂t read from the :class:`~pcbf_rt.constraints.lmi.LmiRows`
blocks after their ``fill``. Three solvers (optional extra ``sdp``; imported lazily):

* ``"clarabel"`` — Clarabel's own API, set up once; each step updates q, b and A's values in
  place (presolve off and structural zeros kept, which Clarabel requires for updates;
  equilibration off, so an updated solve equals a fresh one — with the scaling of the first
  step reused, answers drifted by 1e-6). The solver is rebuilt only when the set of finite
  row bounds changes (a min-barrier piece switching on or off). The PSD
  triangle cone takes the upper triangle column by column with off-diagonals scaled by √2:
  (m11, √2 m12, m22, √2 m13, √2 m23, m33, …).
* ``"cvxpy-clarabel"`` and ``"cvxpy-scs"`` — a parametrised cvxpy problem compiled once (DPP),
  solved by Clarabel or SCS.

:class:`SdpBackend` is a :class:`~pcbf_rt.backends.base.Backend`, so :func:`exact_filter` gives
a :class:`~pcbf_rt.filter.SafetyFilter` in the paper's exact formulation (the published CVX +
SDPT3 setup) with the same rows, guard, records and stepper as the cut filter.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from pcbf_rt.backends.base import Backend, QpStatus, SolverOptions
from pcbf_rt.compiler import CompiledQP, QpData
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi import LmiRows
from pcbf_rt.errors import BackendError, ProblemError
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.filter_parts import as_program

SOLVERS = ("clarabel", "cvxpy-clarabel", "cvxpy-scs")
"""Exact-SDP solvers."""
ALMOST_TOL = 1e-7
"""Clarabel's "AlmostSolved" (reduced tolerances; cvxpy's "optimal_inaccurate") is accepted
when every LMI holds to this; at eps = 1e-9 it happened on 1 of 2,500 steps of a dt = 1e-3
replay (native route) and on 1 of 250 steps of the dt = 1e-2 replay through cvxpy + Clarabel,
which then fell back to the relaxation (max |u − u_SDP| 2.6e-2 on that step)."""
MIN_EPS = 1e-9
"""Tightest tolerance used: at 1e-10 Clarabel stalled (50+ iterations, wrong or failed
answers) on 1 of 250 steps of the §4.2 replay."""


def svec_indices(r: int) -> tuple[np.ndarray, np.ndarray, FloatArray]:
    """Clarabel's PSD-triangle order: upper triangle, column by column, √2 off the diagonal.

    Args:
        r: Matrix side.

    Returns:
        (rows, cols, scale) of the r(r+1)/2 entries, in cone order.
    """
    rows, cols = [], []
    for j in range(r):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    ri, ci = np.array(rows), np.array(cols)
    return ri, ci, np.where(ri == ci, 1.0, math.sqrt(2.0))


def _lmi_blocks(qp: CompiledQP) -> tuple[list[tuple[int, int, LmiRows]], np.ndarray]:
    """The LMI blocks of ``qp`` with their row spans, and a mask of the other rows."""
    keep = np.ones(qp.n_rows, dtype=bool)
    found = []
    for block, span in zip(qp.blocks, qp.spans, strict=True):
        if isinstance(block, LmiRows):
            keep[span.start:span.stop] = False
            found.append((span.start, span.stop, block))
    return found, keep


class SdpBackend(Backend):
    """Solve the compiled step with its LMI rows replaced by exact PSD constraints.

    Attributes:
        solver: One of :data:`SOLVERS`.
    """

    def __init__(self, solver: str = "clarabel", options: SolverOptions | None = None) -> None:
        """Create the backend.

        Args:
            solver: ``"clarabel"``, ``"cvxpy-clarabel"`` or ``"cvxpy-scs"``.
            options: Shared tolerances (eps → the solver's feasibility/gap tolerances).

        Raises:
            BackendError: For an unknown solver name.
        """
        if solver not in SOLVERS:
            raise BackendError(f"unknown SDP solver {solver!r}; allowed: {', '.join(SOLVERS)}")
        super().__init__(options)
        self.solver = solver
        self.name = f"sdp:{solver}"

    # ------------------------------------------------------------------ setup
    def _setup(self, qp: QpData) -> None:
        if not isinstance(qp, CompiledQP):
            raise ProblemError("SdpBackend solves compiled PCBF-QPs (with their LMI blocks)")
        self._cqp = qp
        self._lmis, self._keep = _lmi_blocks(qp)
        if not self._lmis:
            raise ProblemError("SdpBackend needs a problem with at least one LMI")
        self._rows = np.flatnonzero(self._keep)
        self._m = qp.layout.n_u
        self._states = [s for _, _, blk in self._lmis for s in blk._states]
        self._of = [(blk, j) for _, _, blk in self._lmis for j in range(len(blk._states))]
        self._eps = max(self.options.eps, MIN_EPS)
        self._signature: tuple[bytes, bytes] | None = None

    def _lmi_data(self, i: int) -> tuple[FloatArray, FloatArray]:
        """(M0, dR) of LMI i: M0 = γ_R R + ∂R/∂t, dR of shape (n_kd, r, r)."""
        blk, j = self._of[i]
        return blk.matrices(j)

    def _sides(self, qp: CompiledQP) -> tuple[np.ndarray, np.ndarray]:
        """Rows (of the non-LMI rows) whose lower / upper bound is finite this step."""
        rows = self._rows
        return np.flatnonzero(np.isfinite(qp.lo[rows])), np.flatnonzero(np.isfinite(qp.hi[rows]))

    def _build(self, qp: CompiledQP) -> None:
        """(Re)build the solver for the current set of finite row bounds."""
        self._lo_rows, self._hi_rows = self._sides(qp)
        self._signature = (self._lo_rows.tobytes(), self._hi_rows.tobytes())
        if self.solver == "clarabel":
            self._build_clarabel(qp)
        else:
            self._build_cvxpy(qp)

    def _build_clarabel(self, qp: CompiledQP) -> None:
        import clarabel

        nz, m = qp.n_z, self._m
        pat = qp.pattern[self._rows]
        lo_rows, hi_rows = self._lo_rows, self._hi_rows
        # linear part: −A_lo z + s = −lo and A_hi z + s = hi with s ≥ 0
        blocks = [sp.csc_matrix(pat[lo_rows].astype(float)),
                  sp.csc_matrix(pat[hi_rows].astype(float))]
        self._svec = []
        for s in self._states:
            ri, ci, sc = svec_indices(s.r)
            self._svec.append((ri, ci, sc))
            mask = np.zeros((ri.size, nz))
            mask[:, m:] = 1.0
            blocks.append(sp.csc_matrix(mask))
        structure = sp.vstack(blocks, format="csc")
        structure.data[:] = 1.0
        structure.sort_indices()
        self._A = structure
        self._entry_cols = np.repeat(np.arange(nz), np.diff(structure.indptr))
        self._dense = np.zeros(structure.shape)
        self._b = np.zeros(structure.shape[0])
        self._q = np.zeros(nz)
        self._fill_clarabel(qp)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.input_sparse_dropzeros = False
        settings.chordal_decomposition_enable = False
        settings.equilibrate_enable = False  # an update must not reuse setup's scaling
        eps = self._eps
        settings.tol_gap_abs = eps
        settings.tol_gap_rel = eps
        settings.tol_feas = eps
        settings.max_iter = min(self.options.max_iter, 200)
        if self.options.time_limit > 0:
            settings.time_limit = self.options.time_limit
        cones = [clarabel.NonnegativeConeT(lo_rows.size + hi_rows.size)]
        cones += [clarabel.PSDTriangleConeT(s.r) for s in self._states]
        P = sp.csc_matrix(np.triu(qp.P))
        self._clarabel = clarabel.DefaultSolver(P, self._q, self._A, self._b, cones, settings)

    def _fill_clarabel(self, qp: CompiledQP) -> None:
        """Write this step's values into the fixed-structure A (CSC data), b and q."""
        rows, m = self._rows, self._m
        lo_rows, hi_rows = rows[self._lo_rows], rows[self._hi_rows]
        n1, n2 = lo_rows.size, hi_rows.size
        dense = self._dense
        np.negative(qp.A[lo_rows], out=dense[:n1])
        dense[n1:n1 + n2] = qp.A[hi_rows]
        self._b[:n1] = -qp.lo[lo_rows]
        self._b[n1:n1 + n2] = qp.hi[hi_rows]
        off = n1 + n2
        for i, (ri, ci, sc) in enumerate(self._svec):
            M0, dR = self._lmi_data(i)
            n = ri.size
            self._b[off:off + n] = sc * M0[ri, ci]
            dense[off:off + n, m:] = -(sc[:, None] * dR[:, ri, ci].T)
            off += n
        A = self._A
        A.data[:] = dense[A.indices, self._entry_cols]
        self._q[:] = qp.q

    def _build_cvxpy(self, qp: CompiledQP) -> None:
        import cvxpy as cp

        nz, m = qp.n_z, self._m
        n1, n2 = self._lo_rows.size, self._hi_rows.size
        z = cp.Variable(nz)
        self._cp_q = cp.Parameter(nz)
        self._cp_Alo = cp.Parameter((n1, nz))
        self._cp_Ahi = cp.Parameter((n2, nz))
        self._cp_lo = cp.Parameter(n1)
        self._cp_hi = cp.Parameter(n2)
        L = np.linalg.cholesky(qp.P + 1e-14 * np.eye(nz))
        cons = []
        if n1:
            cons.append(self._cp_Alo @ z >= self._cp_lo)
        if n2:
            cons.append(self._cp_Ahi @ z <= self._cp_hi)
        self._cp_M0, self._cp_dR = [], []
        for s in self._states:
            r = s.r
            M0 = cp.Parameter((r, r), symmetric=True)
            dR = [cp.Parameter((r, r), symmetric=True) for _ in range(qp.layout.n_kd)]
            expr = M0 + sum(z[m + l] * dR[l] for l in range(len(dR)))
            cons.append(expr >> 0)
            self._cp_M0.append(M0)
            self._cp_dR.append(dR)
        objective = cp.Minimize(0.5 * cp.sum_squares(L.T @ z) + self._cp_q @ z)
        self._cp_problem = cp.Problem(objective, cons)
        self._cp_z = z

    # ------------------------------------------------------------------ solve
    def reset(self) -> None:
        """Keep the conic model: it is updated in place by design (interior point, no warm start).

        A reset therefore builds nothing again; only :meth:`reset_warm_start` runs.
        """
        self.reset_warm_start()

    def _solve(self) -> QpStatus:
        qp = self._cqp
        lo_rows, hi_rows = self._sides(qp)
        if self._signature != (lo_rows.tobytes(), hi_rows.tobytes()):
            self._build(qp)  # which bounds are finite changed: new cone sizes
        if self.solver == "clarabel":
            return self._solve_clarabel(qp)
        return self._solve_cvxpy(qp)

    def _solve_clarabel(self, qp: CompiledQP) -> QpStatus:
        self._fill_clarabel(qp)
        solver = self._clarabel
        solver.update(q=self._q, b=self._b, A=self._A.data)
        sol = solver.solve()
        self.iterations = int(sol.iterations)
        status = str(sol.status)
        if status.endswith("Solved"):
            z = np.asarray(sol.x)
            if not status.endswith("AlmostSolved") or self._psd_ok(z):
                self.z[:] = z
                return QpStatus.SOLVED
        if "Infeasible" in status:
            return QpStatus.INFEASIBLE
        if "MaxIterations" in status:
            return QpStatus.MAX_ITER
        if "MaxTime" in status:
            return QpStatus.TIME_LIMIT
        raise RuntimeError(f"clarabel status {status}")

    def _psd_ok(self, z: FloatArray) -> bool:
        """Whether every LMI holds to ALMOST_TOL at ``z`` (the base's verify checks the rows)."""
        kdot = z[self._m:]
        for i in range(len(self._states)):
            M0, dR = self._lmi_data(i)
            M = M0 + np.tensordot(kdot, dR, axes=1)
            if np.linalg.eigvalsh(0.5 * (M + M.T))[0] < -ALMOST_TOL * (1 + np.abs(M0).max()):
                return False
        return True

    def _solve_cvxpy(self, qp: CompiledQP) -> QpStatus:
        import cvxpy as cp

        rows = self._rows
        lo_rows, hi_rows = rows[self._lo_rows], rows[self._hi_rows]
        self._cp_q.value = qp.q
        self._cp_Alo.value = qp.A[lo_rows]
        self._cp_Ahi.value = qp.A[hi_rows]
        self._cp_lo.value = qp.lo[lo_rows]
        self._cp_hi.value = qp.hi[hi_rows]
        for i in range(len(self._states)):
            M0, dR = self._lmi_data(i)
            self._cp_M0[i].value = 0.5 * (M0 + M0.T)
            for l, par in enumerate(self._cp_dR[i]):
                par.value = 0.5 * (dR[l] + dR[l].T)
        eps = self._eps
        kwargs: dict[str, Any]
        if self.solver == "cvxpy-clarabel":
            kwargs = {"solver": cp.CLARABEL, "tol_gap_abs": eps, "tol_gap_rel": eps,
                      "tol_feas": eps}
        else:
            kwargs = {"solver": cp.SCS, "eps_abs": max(eps, 1e-9), "eps_rel": max(eps, 1e-9),
                      "max_iters": 100000}
        self._cp_problem.solve(**kwargs)
        status = self._cp_problem.status
        self.iterations = int(self._cp_problem.solver_stats.num_iters or 0)
        z = self._cp_z.value
        # "optimal_inaccurate" (Clarabel's AlmostSolved, SCS's reduced accuracy) is accepted
        # as on the native route: when every LMI holds to ALMOST_TOL (rows: base verify)
        if z is not None and (status == cp.OPTIMAL or (status == cp.OPTIMAL_INACCURATE
                                                        and self._psd_ok(np.asarray(z)))):
            self.z[:] = z
            return QpStatus.SOLVED
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return QpStatus.INFEASIBLE
        raise RuntimeError(f"cvxpy status {status}")

    @staticmethod
    def version() -> str:
        """Installed Clarabel / cvxpy / SCS versions."""
        from importlib.metadata import PackageNotFoundError, version

        out = []
        for pkg in ("clarabel", "cvxpy", "scs"):
            try:
                out.append(f"{pkg} {version(pkg)}")
            except PackageNotFoundError:
                out.append(f"{pkg} missing")
        return ", ".join(out)


def exact_filter(problem: Any, dt: float = 0.01, *, solver: str = "clarabel",
                 solver_options: SolverOptions | None = None, **kwargs: Any) -> SafetyFilter:
    """A :class:`SafetyFilter` that solves each step as the exact SDP (paper formulation).

    Same rows, guard, records and stepper as the cut filter; the backend is an
    :class:`SdpBackend` and refinement is off (the LMIs are exact). The slack fallback
    still relaxes the cut QP. Reference use only: a step costs several times (Clarabel) to
    dozens of times (cvxpy) the cut QP's (docs/lmi.md §5).

    Args:
        problem: A symbolic model or callable problem with at least one LMI.
        dt: Control period in [s].
        solver: One of :data:`SOLVERS`.
        solver_options: Shared tolerances.
        **kwargs: Passed to :class:`SafetyFilter` (``k0``, ``infeasible``, ``guard``, …).

    Returns:
        The exact-mode filter (its ``report_names`` match the cut filter's).

    Raises:
        ProblemError: If the problem has no LMI.
        BackendError: For an unknown solver name.
    """
    layout = as_program(problem).layout
    if not layout.lmi_names:
        raise ProblemError(f"problem {layout.name!r} has no LMI: nothing is exact")
    return SafetyFilter(problem, SdpBackend(solver, solver_options), dt,
                        solver_options=solver_options, max_refine_rounds=0, **kwargs)
