"""The row-block protocol of the compiled QP (design §2).

A :class:`RowBlock` declares, once, how many rows it owns and which columns of the decision
vector z = (u, k̇) each row may touch. The compiler lays all blocks out in one matrix and binds
each block to views of its rows. Row blocks never call model code: the evaluator writes the
model's numbers (:mod:`pcbf_rt.evaluation`) and a block only arranges them (the LMI block's
eigen-cuts) or holds constants (the input polytope).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

INF = math.inf


def flat_view(arr: FloatArray) -> memoryview[float]:
    """A flat float memoryview sharing a C-contiguous float64 array's memory.

    Item stores through it cost about a third of NumPy scalar stores, for hot paths that
    write a few numbers per step.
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


class RowBlock(ABC):
    """A block of constraint rows ``lo ≤ A_rows·z ≤ hi`` with a pattern fixed at compile time.

    Subclasses set ``name`` and ``n_rows`` and implement :meth:`pattern`. After :meth:`bind`,
    ``self.A`` (n_rows, n_z), ``self.lo`` and ``self.hi`` (n_rows,) are views into the compiled
    QP's buffers. Entries outside the declared pattern must stay zero.
    """

    name: str
    n_rows: int
    soft: bool = False
    """Whether the infeasibility slack (design §6) may relax these rows."""
    refine_rounds: int = 0
    """Most re-solves this block may request per step."""
    report_names: tuple[str, ...] = ()
    """Names of the per-step numbers the block reports (e.g. ``"R1.eig0"``); CSV columns."""

    A: FloatArray
    lo: FloatArray
    hi: FloatArray

    @abstractmethod
    def pattern(self, layout: Layout) -> BoolArray:
        """Return the structural pattern, shape (n_rows, n_z): True where a row may be nonzero."""

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Attach the block to its row views (called once by the compiler)."""
        self.A = A
        self.lo = lo
        self.hi = hi

    def soft_rows(self) -> BoolArray:
        """Which of the block's rows the slack may relax (all or none by default)."""
        return np.full(self.n_rows, self.soft)

    def owner(self, row: int) -> str:
        """Name of what owns block row ``row`` (error messages)."""
        return self.name

    def reset(self) -> None:
        """Forget state carried across steps (``SafetyFilter.reset``)."""
