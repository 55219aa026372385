"""The row-block protocol (pcbf_rt/constraints/base.py) as the compiler uses it.

A user block declares its rows once; the compiler checks the declared pattern's shape
(naming the block), lays the blocks out in order and binds each to views of its rows, so
what a block writes into ``self.A``/``lo``/``hi`` is what the solver sees.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import ProblemError
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout, RowBlock, flat_view

LAYOUT = Layout(n_x=2, n_u=2, n_k=1, n_kd=1)


class Sum(RowBlock):
    """One row: lo ≤ u₀ + u₁ (+ k̇ if ``with_k``)."""

    def __init__(self, name: str, with_k: bool = False, rows: int = 1) -> None:
        self.name, self.n_rows, self.with_k = name, rows, with_k

    def pattern(self, layout: Layout):
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        mask[:, :2] = True
        mask[:, 2] = self.with_k
        return mask


class Wrong(Sum):
    def pattern(self, layout: Layout):
        return np.ones((self.n_rows, layout.n_z + 1), dtype=bool)


def test_layout_counts_u_and_kdot_columns() -> None:
    assert LAYOUT.n_z == 3 and Layout(1, 3, 4, 2).n_z == 5


def test_blocks_are_laid_out_in_order_and_bound_to_their_rows() -> None:
    a, b = Sum("a"), Sum("b", with_k=True, rows=2)
    qp = CompiledQP(LAYOUT, [a, b], np.eye(2), 0.5, np.eye(1))
    assert [(s.name, s.start, s.stop) for s in qp.spans] == [("a", 0, 1), ("b", 1, 3)]
    assert qp.pattern.tolist() == [[True, True, False], [True, True, True], [True, True, True]]
    b.A[1, 2] = 4.0  # a block writes its own view ...
    b.lo[0] = -2.0
    assert qp.A[2, 2] == 4.0 and qp.lo[1] == -2.0  # ... which is the QP's row
    assert not qp.soft_rows.any() and qp.owner_of_row(2) == "'b'"
    assert qp.P.tolist() == [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]  # 2W, 2μV


def test_a_pattern_of_the_wrong_shape_names_the_block() -> None:
    with pytest.raises(ProblemError, match=r"^block 'w': pattern must have shape \(1, 3\), got "
                                           r"\(1, 4\)$"):
        CompiledQP(LAYOUT, [Wrong("w")], np.eye(2), 1.0, np.eye(1))


def test_default_block_behaviour() -> None:
    s = Sum("s", rows=3)
    assert s.soft_rows().tolist() == [False] * 3 and s.owner(2) == "s"
    s.soft = True
    assert s.soft_rows().tolist() == [True] * 3
    assert s.refine_rounds == 0 and s.report_names == ()


def test_flat_view_shares_memory() -> None:
    arr = np.zeros(3)
    view = flat_view(arr)
    view[1] = 2.5
    arr[2] = math.pi
    assert arr.tolist() == [0.0, 2.5, math.pi] and view[2] == math.pi
    assert len(view) == 3
    with pytest.raises((ValueError, TypeError, BufferError)):
        flat_view(np.zeros((3, 2))[:, 0])  # not contiguous: no flat view
