"""The record of one filter step and the filter's status values."""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np

from pcbf_rt.backends.base import QpStatus
from pcbf_rt.constraints.base import FloatArray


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


class StepRecord(NamedTuple):
    """Everything about one filter call.

    Immutable; a NamedTuple because one is built on every call and it constructs 4× faster
    than a frozen dataclass (0.6 µs against 2.7 µs measured).

    Attributes:
        t: Time of the step in [s].
        u: Safe input returned, shape (m,).
        kdot: Parameter velocity k̇ chosen (after the guard's scaling), shape (n_kd,).
        k: Parameter used for this step, shape (n_k,).
        k_next: Parameter after the step (retract(k, guard_scale·dt·k̇)), shape (n_k,).
        status: What the filter did.
        qp_status: Outcome of the main QP solve.
        h: Composite barrier value h = min_j h_j at (x, k, t).
        pieces: Each piece value h_j, shape (n_pieces,).
        imposed: Whether each piece's row was imposed, shape (n_pieces,).
        rho: Each scalar parameter constraint ρ_i(k, t), shape (n_rho,).
        slack: Total slack of the relaxation, or for HOLD how far the best input falls short
            of the barrier condition (0 when OPTIMAL).
        iterations: Solver iterations summed over the step's solves.
        solves: Number of QP solves (1 + refinement rounds + relaxation).
        solve_time: Wall time inside the solver backend(s) in [s].
        guard_scale: Fraction of the k-step kept by the sample-exact guard (1 = untouched).
        error: Solver error text of a failed main solve ('' otherwise).
        deadline_missed: The main solve hit its iteration or time budget, or the solver time
            exceeded the filter's ``deadline``.
        reports: Numbers reported by row blocks (e.g. LMI eigenvalues), named by
            ``SafetyFilter.report_names``, shape (n_reports,).
    """

    t: float
    u: FloatArray
    kdot: FloatArray
    k: FloatArray
    k_next: FloatArray
    status: StepStatus
    qp_status: QpStatus
    h: float
    pieces: FloatArray
    imposed: np.ndarray
    rho: FloatArray
    slack: float
    iterations: int
    solves: int
    solve_time: float
    guard_scale: float
    error: str
    deadline_missed: bool
    reports: FloatArray
