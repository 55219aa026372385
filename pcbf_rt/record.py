"""The record of one filter step and the filter's status values."""

from __future__ import annotations

import enum
from typing import NamedTuple

from pcbf_rt.backends.base import QpStatus
from pcbf_rt.constraints.base import BoolArray, FloatArray


class StepStatus(enum.Enum):
    """What the filter did on a step (never a silent u_ref)."""

    OPTIMAL = "optimal"
    """The PCBF-QP (Problem 2, eq. 9) was solved."""
    RELAXED = "relaxed"
    """The PCBF-QP failed (infeasible or solver failure); the exact-penalty slack QP was used."""
    HOLD = "hold"
    """The PCBF-QP failed; k̇ = 0 and the input maximising the barrier rate over U was used."""


class InfeasiblePolicy(enum.Enum):
    """What to do when the PCBF-QP cannot be solved (chosen at compile time)."""

    SLACK = "slack"
    """Solve the exact-penalty ℓ1 relaxation (zero slack whenever the QP is feasible)."""
    HOLD = "hold"
    """Hold the parameter (k̇ = 0) and apply the input maximising the barrier rate over U."""
    RAISE = "raise"
    """Raise :class:`~pcbf_rt.errors.InfeasibleError`; the filter state is unchanged."""


class RecordSpec(NamedTuple):
    """Where each array of a :class:`StepRecord` sits in its one snapshot buffer.

    One filter keeps one spec; the record's arrays are views of a single copy made per step
    (one allocation instead of eight).

    Attributes:
        u: Slice of the safe input, length m.
        kdot: Slice of k̇ (after the guard's scaling), length n_kd.
        k: Slice of the parameter used, length n_k.
        k_next: Slice of the parameter after the step, length n_k.
        pieces: Slice of the piece values, length n_pieces.
        imposed: Slice of the imposed flags (1.0 / 0.0), length n_pieces.
        rho: Slice of the scalar parameter constraints, length n_rho.
        reports: Slice of the blocks' reports, length n_reports.
        size: Length of the whole buffer.
    """

    u: slice
    kdot: slice
    k: slice
    k_next: slice
    pieces: slice
    imposed: slice
    rho: slice
    reports: slice
    size: int

    @classmethod
    def make(cls, n_u: int, n_kd: int, n_k: int, n_pieces: int, n_rho: int,
             n_reports: int) -> RecordSpec:
        """Lay the arrays out in this order: u, k̇, k, k_next, pieces, imposed, ρ, reports."""
        sizes = (n_u, n_kd, n_k, n_k, n_pieces, n_pieces, n_rho, n_reports)
        ends = [sum(sizes[:i + 1]) for i in range(len(sizes))]
        u, kdot, k, k_next, pieces, imposed, rho, reports = (
            slice(end - n, end) for n, end in zip(sizes, ends, strict=True))
        return cls(u, kdot, k, k_next, pieces, imposed, rho, reports, ends[-1])


class StepRecord(NamedTuple):
    """Everything about one filter call.

    Immutable; a NamedTuple because one is built on every call and it constructs 4× faster
    than a frozen dataclass (0.6 µs against 2.7 µs measured). Its arrays are views
    of one snapshot (``data``, copied once per call), laid out by ``spec``.

    Attributes:
        t: Time of the step in [s].
        data: The step's snapshot, shape (spec.size,); read the named properties instead.
        spec: Layout of ``data`` (shared by every record of one filter).
        status: What the filter did.
        qp_status: Outcome of the main QP solve.
        h: Composite barrier value h = min_j h_j at (x, k, t).
        slack: Total slack of the relaxation, or for HOLD how far the best input falls short
            of the barrier condition (0 when OPTIMAL).
        iterations: Solver iterations summed over the step's solves.
        solves: Number of QP solves (1 + refinement rounds + relaxation).
        solve_time: Wall time inside the solver backend(s) in [s].
        guard_scale: Fraction of the k-step kept by the sample-exact guard (1 = untouched).
        error: Solver error text of a failed main solve ('' otherwise).
        deadline_missed: The main solve hit its iteration or time budget, or the solver time
            exceeded the filter's ``deadline``.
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
    def reports(self) -> FloatArray:
        """Numbers reported by row blocks (e.g. LMI eigenvalues), shape (n_reports,).

        Named by ``SafetyFilter.report_names``.
        """
        return self.data[self.spec.reports]
