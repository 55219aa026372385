"""The evaluator's rows: barrier pieces, parameter constraints and extra rows (eq. 9, 12, 13).

Their numbers are written each step by the problem's evaluator (:mod:`pcbf_rt.evaluation`)
straight into this block's views; the block declares their count, pattern, soft flags and
owners.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock
from pcbf_rt.evaluation import RowSpec


class SmoothRows(RowBlock):
    """One row per :class:`~pcbf_rt.evaluation.RowSpec`, filled by the evaluator."""

    def __init__(self, specs: Sequence[RowSpec], name: str = "model") -> None:
        self.name = name
        self.specs = tuple(specs)
        self.n_rows = len(self.specs)

    def pattern(self, layout: Layout) -> BoolArray:
        """Each row's declared columns."""
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        for i, spec in enumerate(self.specs):
            mask[i] = spec.pattern
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind; rows start unbounded until the first evaluation."""
        super().bind(A, lo, hi)
        lo[:] = -INF
        hi[:] = INF

    def soft_rows(self) -> BoolArray:
        """Per row, as declared."""
        return np.array([s.soft for s in self.specs], dtype=bool)

    def owner(self, row: int) -> str:
        """The piece, constraint or extra row that row ``row`` belongs to."""
        return self.specs[row].owner

    def rows_of(self, kind: str) -> list[int]:
        """Indices (in this block) of the rows of one kind (``piece``, ``rho``, ``row``)."""
        return [i for i, s in enumerate(self.specs) if s.kind == kind]
