"""The backend protocol, the one status enum, shared solver options, and the registry.

Every backend sets its solver up once from a :class:`~pcbf_rt.compiler.CompiledQP`, then each
:meth:`Backend.solve` reads the QP's refreshed buffers, warm-starts from the previous solution
and writes the result into ``Backend.z``. Solver quirks, status mapping and version shims live
only in the backend's own module. :meth:`Backend.solve` never raises: solver
exceptions and NaN solutions become :attr:`QpStatus.ERROR` with ``Backend.error`` set, and
the warm start is dropped so the next solve starts cold.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from pcbf_rt.compiler import QpData
from pcbf_rt.constraints._checks import all_finite
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import BackendError, SolverError

_SCALAR_ROWS = 20
"""Up to this many rows the verification runs on Python floats: a Python-float loop is faster
than NumPy's four calls up to about 20 rows, and NumPy's cost is nearly flat in the row count,
so beyond that NumPy wins."""


class QpStatus(enum.Enum):
    """Outcome of one QP solve, common to all backends."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    ERROR = "error"


@dataclass(frozen=True, slots=True)
class SolverOptions:
    """Solver settings shared by every backend, mapped onto each solver's own names.

    Attributes:
        eps: Absolute (and relative) convergence tolerance for iterative solvers.
        max_iter: Iteration budget per solve (the deadline in iterations).
        time_limit: Wall-clock budget per solve in [s]; 0 means none (used where supported).
        quiet: Silence text that solvers print from C/C++ (OSQP to stdout, PIQP to stderr).
        verify_tol: A "solved" answer is accepted only if it satisfies every row to
            verify_tol·(1 + |bound|); otherwise the solve counts as failed (status ERROR).
            DAQP warm-started on the degenerate slack QP was seen returning a point 0.014
            outside a row while reporting success. ``0`` disables the check and saves its
            cost (a matrix-vector product and a comparison per solve).
    """

    eps: float = 1e-9
    max_iter: int = 4000
    time_limit: float = 0.0
    quiet: bool = True
    verify_tol: float = 1e-6

    def __post_init__(self) -> None:
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise BackendError(f"solver option eps must be finite and > 0, got {self.eps!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter > 0):
            raise BackendError(f"solver option max_iter must be a positive integer, got "
                               f"{self.max_iter!r}")
        if not (math.isfinite(self.time_limit) and self.time_limit >= 0):
            raise BackendError(f"solver option time_limit must be ≥ 0 [s], got "
                               f"{self.time_limit!r}")


class Backend(ABC):
    """A warm-started QP solver bound to one compiled QP.

    Attributes:
        name: Registry name of the backend.
        z: Solution of the last solve, shape (n_z,); unspecified after a solve that did not
            return :attr:`QpStatus.SOLVED` (a solver may leave its last iterate there).
        iterations: Iterations reported by the solver for the last solve.
        error: Description of the last failure ('' after a successful solve).
    """

    name: str = "abstract"

    def __init__(self, options: SolverOptions | None = None) -> None:
        self.options = options or SolverOptions()
        self.iterations = 0
        self.error = ""
        self.z: FloatArray = np.zeros(0)
        self.qp: QpData | None = None
        self._out: FloatArray | None = None

    def setup(self, qp: QpData, out: FloatArray | None = None) -> None:
        """Set the solver up once for ``qp``'s dimensions and pattern.

        Args:
            qp: The compiled QP whose buffers later solves read.
            out: Where solves write the solution, shape (n_z,) (C-contiguous float64; the
                filter passes its record buffer's z); a new array by default.

        Raises:
            SolverError: If the solver rejects the problem at setup.
        """
        if out is not None:
            if out.shape != (qp.n_z,) or out.dtype != np.float64 or not out.flags.c_contiguous:
                raise SolverError(f"{self.name}: the solution buffer must be {qp.n_z} "
                                  f"contiguous float64")
            self._out = out
        elif self.qp is not qp:  # a new QP: a new buffer (reset() keeps the given one)
            self._out = None
        self.qp = qp
        self.z = self._out if self._out is not None else np.zeros(qp.n_z)
        self._Az = np.zeros(qp.n_rows)
        self._gap = np.zeros(qp.n_rows)
        self._over = np.zeros(qp.n_rows)
        try:
            self._setup(qp)
        except Exception as exc:  # solver packages raise assorted types
            raise SolverError(f"{self.name}: setup failed: {type(exc).__name__}: {exc}") from exc

    def solve(self, verify: bool = True) -> QpStatus:
        """Solve the QP with its current buffers; never raises.

        Args:
            verify: Check the answer against every row (``SolverOptions.verify_tol``). A
                caller that will change rows and solve again (refinement) may defer the check
                to :meth:`verify` on the answer it keeps; finiteness is always checked.

        Returns:
            The mapped status. On anything but SOLVED the warm start is reset.
        """
        try:
            status = self._solve()
        except Exception as exc:  # a solver exception must not escape the control loop
            self.error = f"{type(exc).__name__}: {exc}"
            status = QpStatus.ERROR
        else:
            out = self._out
            if out is not None and self.z is not out:  # a backend replaced its buffer
                np.copyto(out, self.z)
                self.z = out
            self.error = ""
            if status is QpStatus.SOLVED:
                if not math.isfinite(sum(self.z.tolist())) and not all_finite(self.z):
                    self.error = "solver returned a non-finite solution"
                    status = QpStatus.ERROR
                elif verify and (tol := self.options.verify_tol) > 0 and not self._rows_hold(tol):
                    status = self._verify_relative()
        if status is not QpStatus.SOLVED:
            self._failed(status)
        return status

    @property
    def row_tol(self) -> float:
        """How far a solved answer may miss a row (row units): the solver's feasibility tolerance.

        The sample-exact guard accepts parameter-constraint margins down to −(1e-12 + row_tol)
        without backtracking (:mod:`pcbf_rt.kstep`): a margin within the solver's accuracy of
        0 is not the curvature the guard is for. Iterative solvers: ``SolverOptions.eps``.
        """
        return self.options.eps

    def verify(self) -> QpStatus:
        """Check the last answer against the current rows (after ``solve(verify=False)``).

        Returns:
            SOLVED, or ERROR with ``error`` set and the warm start reset.
        """
        tol = self.options.verify_tol
        if tol <= 0 or self._rows_hold(tol):
            return QpStatus.SOLVED
        status = self._verify_relative()
        if status is not QpStatus.SOLVED:
            self._failed(status)
        return status

    def _failed(self, status: QpStatus) -> None:
        """Describe a failed solve and drop the warm start (never raises)."""
        if not self.error:
            self.error = f"{self.name} returned status {status.value}"
        try:
            self.reset_warm_start()
        except Exception as exc:  # pragma: no cover - reported, never raised
            self.error += f"; reset failed: {exc}"

    def _rows_hold(self, tol: float) -> bool:
        """Fast absolute test lo − tol ≤ A z ≤ hi + tol (False for NaN); z is finite here."""
        qp = self.qp
        assert qp is not None
        Az = self._Az
        np.dot(qp.A, self.z, out=Az)
        if Az.size <= _SCALAR_ROWS:
            # a few rows: Python floats beat four NumPy calls (NaN fails the chained test)
            for a, lo, hi in zip(Az.tolist(), qp.lo.tolist(), qp.hi.tolist(), strict=True):
                if not lo - tol <= a <= hi + tol:
                    return False
            return True
        gap, over = self._gap, self._over
        np.subtract(qp.lo, Az, out=gap)
        np.subtract(Az, qp.hi, out=over)
        np.maximum(gap, over, out=gap)
        return bool(gap.max() <= tol)

    def _verify_relative(self) -> QpStatus:
        """Check lo ≤ A z ≤ hi to ``verify_tol``·(1 + |bound|), naming the first bad row.

        Called only after the absolute test (:meth:`_rows_hold`) failed.
        """
        qp = self.qp
        assert qp is not None
        tol = self.options.verify_tol
        Az, gap, over = self._Az, self._gap, self._over
        np.dot(qp.A, self.z, out=Az)
        np.subtract(qp.lo, Az, out=gap)
        np.subtract(Az, qp.hi, out=over)
        np.maximum(gap, over, out=gap)
        if gap.max() <= tol:
            return QpStatus.SOLVED
        for row in np.flatnonzero(gap > tol):
            bound = qp.lo[row] if Az[row] < qp.lo[row] else qp.hi[row]
            if gap[row] > tol * (1.0 + abs(bound)):
                self.error = (f"solution violates row {row} ({qp.owner_of_row(int(row))}) by "
                              f"{gap[row]:.3g}")
                return QpStatus.ERROR
        return QpStatus.SOLVED

    @abstractmethod
    def _setup(self, qp: QpData) -> None:
        """Solver-specific setup."""

    @abstractmethod
    def _solve(self) -> QpStatus:
        """Solver-specific update + solve; write the solution into ``self.z``."""

    def reset(self) -> None:
        """Return to the state right after :meth:`setup` (``SafetyFilter.reset``).

        Sets the solver up again: besides the warm start, OSQP adapts its step size ρ and PIQP
        its internal state across solves, so only a new setup replays a fresh filter bit for
        bit. Not used on failed solves (:meth:`reset_warm_start` is, and is cheaper).
        """
        if self.qp is not None:
            self.setup(self.qp)

    def reset_warm_start(self) -> None:
        """Forget the previous solution so the next solve starts cold."""

    @staticmethod
    def version() -> str:
        """Version string of the underlying solver package."""
        return "unknown"


def make_backend(name: str, options: SolverOptions | None = None) -> Backend:
    """Create a backend by registry name.

    Args:
        name: ``daqp``, ``osqp``, ``proxsuite``, ``piqp`` or ``qpsolvers:<solver>``.
        options: Shared solver options.

    Returns:
        An un-setup backend.

    Raises:
        BackendError: For an unknown name, listing the allowed ones.
    """
    from pcbf_rt.backends import registry

    return registry.create(name, options)
