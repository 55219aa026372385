"""The record of one filter step and the filter's status values."""

from __future__ import annotations

import enum
from typing import NamedTuple

from pcbf_rt.backends.base import QpStatus
from pcbf_rt.constraints.base import BoolArray, FloatArray


class StepStatus(enum.Enum):
    """What the filter did on a step (never a silent u_ref)."""

    OPTIMAL = "optimal"
    """The PCBF-QP (Problem 2, eq. 9) was solved and the sample is inside the safe set."""
    RELAXED = "relaxed"
    """The PCBF-QP failed (infeasible or solver failure); the exact-penalty slack QP was used."""
    HOLD = "hold"
    """The PCBF-QP failed; k̇ = 0 and the input maximising the barrier rate over U was used."""
    UNSAFE = "unsafe"
    """The PCBF-QP was solved, but the sample (x(t), k(t)) is outside the safe set (h, some
    ρ_i or λ_min R_l below −safe_tol), or no parameter step keeps k⁺ inside it: the guarantee
    is lost here. (A relaxed or hold step keeps its status; its ``safe`` flag says whether
    its sample was inside.)"""


class InfeasiblePolicy(enum.Enum):
    """What to do when the PCBF-QP cannot be solved (chosen at compile time)."""

    SLACK = "slack"
    """Solve the exact-penalty ℓ1 relaxation (zero slack whenever the QP is feasible)."""
    HOLD = "hold"
    """Hold the parameter (k̇ = 0) and apply the input maximising the barrier rate over U."""
    RAISE = "raise"
    """Raise :class:`~pcbf_rt.errors.InfeasibleError` (also on a sample outside the safe set,
    :class:`~pcbf_rt.errors.UnsafeError`); the filter state is unchanged."""


class RecordSpec(NamedTuple):
    """Where each array of a :class:`StepRecord` sits in its one snapshot buffer.

    The snapshot starts with the evaluator's input vector (x, k, t, w, dt, u_ref, margins,
    z = (u, k̇)), then the piece values, imposed flags and ρ values, k⁺ and the reports.

    Attributes:
        x: State, length n.
        k: Parameter used, length n_k.
        w: Measured inputs, length n_w.
        u_ref: Reference input, length m.
        margins: Sample-exact margins of the smooth rows (docs/sampled.md), length n_s.
        u: Safe input, length m.
        kdot: k̇ after the guard's scaling, length n_kd.
        pieces: Piece values h_j, length n_pieces.
        imposed: Imposed flags (1.0 / 0.0), length n_pieces.
        rho: ρ_i values, length n_rho.
        k_next: Parameter after the step, length n_k.
        reports: Row blocks' reports, length n_reports.
        results: The native step's results (:mod:`pcbf_rt.native.results`), zeros on the
            Python engine.
        size: Length of the whole buffer.
    """

    x: slice
    k: slice
    w: slice
    u_ref: slice
    margins: slice
    u: slice
    kdot: slice
    pieces: slice
    imposed: slice
    rho: slice
    k_next: slice
    reports: slice
    results: slice
    size: int


class StepRecord(NamedTuple):
    """Everything about one filter call (immutable; its arrays are views of ``data``).

    Attributes:
        t: Time of the step in [s].
        data: The step's snapshot, laid out by ``spec``; read the named properties instead.
        spec: Layout of ``data`` (shared by every record of one filter).
        status: What the filter did.
        qp_status: Outcome of the main QP solve.
        h: Composite barrier value h = min_j h_j at (x, k, t).
        slack: Total slack of the relaxation, or for HOLD how far the best input falls short
            of the barrier condition (0 when OPTIMAL).
        iterations: Solver iterations summed over the step's solves.
        solves: Number of QP solves (1 + refinement and sample-exact rounds + relaxation).
        solve_time: Wall time inside the solver backend(s) in [s].
        guard_scale: Fraction of the k-step kept by the guard (1 = untouched).
        error: Why a solve failed or the guard could not keep k⁺ safe ('' otherwise).
        deadline_missed: The main solve hit its iteration or time budget, or the solver time
            exceeded the filter's ``deadline``.
        safe: Whether the sample (x(t), k(t)) is inside the safe set to ``safe_tol``.
        rounds: Sample-exact tightening re-solves of this step.
    """

    t: float
    data: FloatArray
    spec: RecordSpec
    status: StepStatus
    qp_status: QpStatus
    h: float
    slack: float
    iterations: int
    solves: int
    solve_time: float
    guard_scale: float
    error: str
    deadline_missed: bool
    safe: bool
    rounds: int

    @property
    def x(self) -> FloatArray:
        """State of the step, shape (n,)."""
        return self.data[self.spec.x]

    @property
    def w(self) -> FloatArray:
        """Measured inputs of the step, shape (n_w,)."""
        return self.data[self.spec.w]

    @property
    def u_ref(self) -> FloatArray:
        """Reference input, shape (m,)."""
        return self.data[self.spec.u_ref]

    @property
    def u(self) -> FloatArray:
        """Safe input returned, shape (m,)."""
        return self.data[self.spec.u]

    @property
    def kdot(self) -> FloatArray:
        """Parameter velocity k̇ chosen (after the guard's scaling), shape (n_kd,)."""
        return self.data[self.spec.kdot]

    @property
    def k(self) -> FloatArray:
        """Parameter used for this step, shape (n_k,)."""
        return self.data[self.spec.k]

    @property
    def k_next(self) -> FloatArray:
        """Parameter after the step, retract(k, guard_scale·dt·k̇), shape (n_k,)."""
        return self.data[self.spec.k_next]

    @property
    def pieces(self) -> FloatArray:
        """Each piece value h_j, shape (n_pieces,)."""
        return self.data[self.spec.pieces]

    @property
    def imposed(self) -> BoolArray:
        """Whether each piece's row was imposed, shape (n_pieces,)."""
        return self.data[self.spec.imposed] != 0.0

    @property
    def rho(self) -> FloatArray:
        """Each scalar parameter constraint ρ_i(k, t), shape (n_rho,)."""
        return self.data[self.spec.rho]

    @property
    def margins(self) -> FloatArray:
        """Sample-exact margins of the smooth rows used this step, shape (n_rows,)."""
        return self.data[self.spec.margins]

    @property
    def reports(self) -> FloatArray:
        """Numbers reported by row blocks (e.g. LMI eigenvalues), shape (n_reports,).

        Named by ``SafetyFilter.report_names``.
        """
        return self.data[self.spec.reports]
