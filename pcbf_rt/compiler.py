"""The fixed-sparsity QP compiler (design §2).

Lays the decision vector z = (u, k̇) and every row block out once:

    minimise ½ zᵀPz + qᵀz   subject to   lo ≤ A z ≤ hi,

with P = 2·blockdiag(W, μV) constant, q = (−2W·u_ref, 0), and A stored densely (C order) with a
structural pattern fixed at compile time. Each block owns a contiguous range of rows and writes
into views of the shared buffers. Sparse backends read A's values through a precomputed gather
index into the CSC data array, so explicit zeros are kept and the pattern never changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock
from pcbf_rt.errors import ProblemError

if TYPE_CHECKING:  # importing scipy.sparse is slow and only the sparse backends need it
    import scipy.sparse as sp

IntArray = np.ndarray


@dataclass(frozen=True, slots=True)
class BlockSpan:
    """Where a block's rows sit in A.

    Attributes:
        name: Block name.
        start: First row index.
        stop: One past the last row index.
    """

    name: str
    start: int
    stop: int


class QpData:
    """Preallocated QP buffers with a fixed structural pattern (what a backend reads).

    Attributes:
        P: Constant Hessian, shape (n_z, n_z).
        q: Linear cost, shape (n_z,).
        A: Constraint values, shape (n_rows, n_z), C order.
        lo: Row lower bounds, shape (n_rows,).
        hi: Row upper bounds, shape (n_rows,).
        pattern: Structural pattern of A, shape (n_rows, n_z).
    """

    def __init__(self, P: FloatArray, pattern: BoolArray) -> None:
        """Allocate buffers for Hessian ``P`` and constraint pattern ``pattern``.

        Args:
            P: Hessian, shape (n_z, n_z); copied.
            pattern: Structural pattern, shape (n_rows, n_z); copied.
        """
        self.P = np.array(P, dtype=np.float64)
        self.pattern: BoolArray = np.array(pattern, dtype=bool)
        n_rows, nz = self.pattern.shape
        self.q = np.zeros(nz)
        self.A = np.zeros((n_rows, nz))
        self.lo = np.full(n_rows, -INF)
        self.hi = np.full(n_rows, INF)
        col_of, row_of = np.nonzero(self.pattern.T)  # column-major walk of the pattern
        self.csc_indices = row_of.astype(np.int64)
        counts = self.pattern.sum(axis=0)
        self.csc_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.csc_gather = (row_of * nz + col_of).astype(np.int64)
        self._off_pattern = ~self.pattern

    @property
    def n_z(self) -> int:
        """Number of decision variables."""
        return int(self.A.shape[1])

    @property
    def n_rows(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])

    def csc_data(self, out: FloatArray) -> None:
        """Gather A's structural values into CSC data order.

        Args:
            out: Output, shape (nnz,).
        """
        np.take(self.A.reshape(-1), self.csc_gather, out=out)

    def csc_matrix(self) -> sp.csc_matrix:
        """Return A as a CSC matrix with the fixed pattern (explicit zeros kept)."""
        import scipy.sparse as sp

        data = np.empty(self.csc_gather.size)
        self.csc_data(data)
        return sp.csc_matrix((data, self.csc_indices.copy(), self.csc_indptr.copy()),
                             shape=self.A.shape)

    def owner_of_row(self, row: int) -> str:
        """Name of what owns ``row`` (for error messages)."""
        return f"row {row}"

    def check_pattern(self) -> None:
        """Raise if a nonzero was written outside the declared pattern.

        Raises:
            ProblemError: Naming the owner and the offending row and column.
        """
        bad = np.logical_and(self._off_pattern, self.A != 0)
        if bad.any():
            r, c = (int(v) for v in np.argwhere(bad)[0])
            raise ProblemError(f"{self.owner_of_row(r)} wrote outside its declared pattern at "
                               f"row {r}, column {c}: the sparsity pattern is fixed at compile "
                               f"time")


class CompiledQP(QpData):
    """The PCBF-QP laid out once; blocks own contiguous ranges of rows in its buffers.

    Attributes:
        layout: Column layout of z.
        blocks: Row blocks in row order.
        spans: Row range of each block.
        soft_rows: Rows the infeasibility slack may relax, shape (n_rows,).
    """

    def __init__(self, layout: Layout, blocks: Sequence[RowBlock], W: FloatArray,
                 mu: float, V: FloatArray) -> None:
        """Compile the layout.

        Args:
            layout: Column layout of z.
            blocks: Row blocks in row order.
            W: Input weight, shape (m, m).
            mu: Weight on ‖k̇‖²_V.
            V: Parameter-velocity weight, shape (n_kd, n_kd).
        """
        self.layout = layout
        self.blocks = tuple(blocks)
        m, nz = layout.n_u, layout.n_z
        P = np.zeros((nz, nz))
        P[:m, :m] = 2.0 * W
        P[m:, m:] = 2.0 * mu * V
        masks = []
        for block in self.blocks:
            mask = np.asarray(block.pattern(layout), dtype=bool)
            if mask.shape != (block.n_rows, nz):
                raise ProblemError(f"block {block.name!r}: pattern must have shape "
                                   f"({block.n_rows}, {nz}), got {mask.shape}")
            masks.append(mask)
        pattern = np.vstack(masks) if masks else np.zeros((0, nz), dtype=bool)
        super().__init__(P, pattern)
        self.soft_rows: BoolArray = np.zeros(self.n_rows, dtype=bool)
        spans = []
        row = 0
        for block in self.blocks:
            stop = row + block.n_rows
            self.soft_rows[row:stop] = block.soft_rows()
            block.bind(self.A[row:stop], self.lo[row:stop], self.hi[row:stop])
            spans.append(BlockSpan(block.name, row, stop))
            row = stop
        self.spans = tuple(spans)

    def owner_of_row(self, row: int) -> str:
        """Name what owns ``row`` (the piece, constraint, LMI or block)."""
        for span, block in zip(self.spans, self.blocks, strict=True):
            if span.start <= row < span.stop:
                return repr(block.owner(row - span.start))
        return "?"

    def row_of(self, name: str) -> BlockSpan:
        """Return the span of the block called ``name``."""
        for s in self.spans:
            if s.name == name:
                return s
        raise KeyError(name)
