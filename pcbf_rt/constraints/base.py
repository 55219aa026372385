"""The row-block protocol every constraint kind implements (design §2).

A :class:`RowBlock` declares, once, how many rows it owns and which columns of the decision
vector z = (u, k̇) each row may touch. The compiler lays all blocks out in one matrix, binds each
block to views of its rows, and from then on the block only writes numbers into those views.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

INF = math.inf


def flat_view(arr: FloatArray) -> memoryview[float]:
    """A flat float memoryview sharing a C-contiguous float64 array's memory.

    Item stores through it cost about a third of NumPy scalar stores (19 ns against 50 ns
    measured), for hot paths that write a few numbers per step.
    """
    return arr.data.cast("B").cast("d")


@dataclass(frozen=True, slots=True)
class Layout:
    """Column layout of the decision vector z = (u, k̇).

    Attributes:
        n_x: State dimension n.
        n_u: Input dimension m; u occupies columns [0, n_u).
        n_k: Stored parameter dimension.
        n_kd: Tangent dimension of k̇; k̇ occupies columns [n_u, n_u + n_kd).
    """

    n_x: int
    n_u: int
    n_k: int
    n_kd: int

    @property
    def n_z(self) -> int:
        """Number of decision variables m + n_kd."""
        return self.n_u + self.n_kd


class StepContext:
    """Per-step data shared by all blocks; buffers are preallocated and refreshed in place.

    Attributes:
        x: State, shape (n,).
        k: Parameter, shape (n_k,).
        t: Time in [s].
        dt: Control period in [s] (zero-order hold of u and k̇ over one step).
        fx: Drift f(x), shape (n,).
        gx: Input matrix g(x), shape (n, m).
        z: Last QP solution (u, k̇), shape (n_z,); valid after a solve.
        xs: ``x`` as a list of Python floats (cheaper than NumPy scalars in scalar code).
        ks: ``k`` as a list of Python floats.
    """

    def __init__(self, layout: Layout, dt: float) -> None:
        self.layout = layout
        self.dt = dt
        self.x = np.zeros(layout.n_x)
        self.k = np.zeros(layout.n_k)
        self.t = 0.0
        self.fx = np.zeros(layout.n_x)
        self.gx = np.zeros((layout.n_x, layout.n_u))
        self.z = np.zeros(layout.n_z)
        self.xs: list[float] = [0.0] * layout.n_x
        self.ks: list[float] = [0.0] * layout.n_k

    def load(self, x: FloatArray, k: FloatArray, t: float) -> None:
        """Set the step's point (x, k, t), keeping the list copies in sync.

        Args:
            x: State, shape (n,).
            k: Parameter, shape (n_k,).
            t: Time [s].
        """
        self.x[:] = x
        self.k[:] = k
        self.t = t
        self.xs = self.x.tolist()
        self.ks = self.k.tolist()


class RowBlock(ABC):
    """A block of constraint rows ``lo ≤ A_rows·z ≤ hi`` with a pattern fixed at compile time.

    Subclasses set ``name`` and ``n_rows`` in their constructor and implement :meth:`pattern`
    and :meth:`fill`. After :meth:`bind`, ``self.A`` (n_rows, n_z), ``self.lo`` and ``self.hi``
    (n_rows,) are views into the compiled QP's buffers; :meth:`fill` writes into them in place.
    Entries outside the declared pattern must stay zero; the compiler checks this for sparse
    backends and raises if a block breaks it.
    """

    name: str
    n_rows: int
    soft: bool = False
    """Whether the infeasibility slack (design §6) may relax these rows."""
    refine_rounds: int = 0
    """Most re-solves this block's :meth:`refine` may request per step."""
    report_names: tuple[str, ...] = ()
    """Names of the numbers :meth:`report` writes (e.g. ``"R1.lambda_min"``); CSV columns."""
    fuses: tuple[str, ...] = ()
    """Names of other blocks whose :meth:`fill` and :meth:`guard_margin` this block performs
    in one pass (a fused fast path, design §2): the compiler hands it those blocks through
    :meth:`attach` and no longer fills them itself. The fused blocks keep their rows, values
    and names; only who computes them changes."""
    uses_dynamics: bool = True
    """Whether :meth:`fill` reads ``ctx.fx`` / ``ctx.gx``; f(x) and g(x) are evaluated on a
    step only if some block does."""
    constant: bool = False
    """Rows written once at :meth:`bind` time; the compiler never calls :meth:`fill`."""
    writes_finite: bool = False
    """:meth:`fill` writes only finite coefficients and bounds that are not NaN (or raises
    :class:`~pcbf_rt.errors.ModelError` itself). When every filled block promises this, the
    compiler skips its own finiteness check of A and the bounds (≈ 1.5 µs per call)."""

    A: FloatArray
    lo: FloatArray
    hi: FloatArray

    @abstractmethod
    def pattern(self, layout: Layout) -> BoolArray:
        """Return the structural pattern of this block's rows.

        Args:
            layout: Column layout of z.

        Returns:
            Boolean mask, shape (n_rows, n_z): True where a row may hold a nonzero.
        """

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Attach the block to its row views (called once by the compiler).

        Args:
            A: View of the block's rows of the constraint matrix, shape (n_rows, n_z).
            lo: View of the rows' lower bounds, shape (n_rows,).
            hi: View of the rows' upper bounds, shape (n_rows,).
        """
        self.A = A
        self.lo = lo
        self.hi = hi

    def attach(self, fused: dict[str, RowBlock]) -> None:
        """Receive the blocks named in :attr:`fuses` (bound already; called once).

        Args:
            fused: The fused blocks by name.
        """

    @abstractmethod
    def fill(self, ctx: StepContext) -> None:
        """Write this step's row values and bounds into the bound views.

        Args:
            ctx: The step's shared data (x, k, t, dt, f(x), g(x)).

        Raises:
            ModelError: If a user function fails, naming this constraint.
        """

    def reset(self) -> None:
        """Forget state carried across steps (``SafetyFilter.reset``).

        The filter restores the rows themselves.
        """

    def refine(self, ctx: StepContext) -> bool:
        """Optionally tighten rows after a solve (e.g. LMI refinement cuts).

        Args:
            ctx: Step data; ``ctx.z`` holds the solution just computed.

        Returns:
            True if rows changed and the QP must be solved again.
        """
        return False

    def report(self, out: FloatArray) -> None:
        """Write this step's diagnostic numbers (one per ``report_names``) into ``out``.

        Called once per filter step after the final solve; ``ctx.z`` is the chosen solution.

        Args:
            out: Output, shape (len(report_names),).
        """

    def guard_margin(self, k: FloatArray, t: float) -> float:
        """Smallest constraint value at a candidate parameter, for the sample-exact guard.

        Args:
            k: Candidate next parameter, shape (n_k,).
            t: Time of the next sample in [s].

        Returns:
            A value ≥ 0 iff the block's parameter constraints hold at (k, t); +inf if the
            block constrains nothing about k.
        """
        return INF
