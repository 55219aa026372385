"""The LMI row block's compile-time layout (pcbf_rt/constraints/lmi_layout.py).

Settings are validated with ProblemErrors that name the bad setting; the rows, the pattern and
the stacked buffers are laid out as the module says: LMI i owns r eigen-cut rows then its
refinement slots, and columns ``off : off + r²`` of vec R, ∂vec R/∂k, the right-hand side and the
direction matrix Z. Two LMIs (2×2 on k̇₀, 3×3 on k̇₁ and k̇₂) exercise every offset. All
checks are exact: layouts are integers, and the buffers hold copies of exact test values.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.lmi_layout import (
    DEFAULT_N_REFINE,
    DEFAULT_TOL,
    LmiLayout,
    LmiSpec,
    default_n_refine,
)
from pcbf_rt.errors import ProblemError

LAYOUT = Layout(n_x=2, n_u=1, n_k=3, n_kd=3)
SPECS = (LmiSpec("P", 2, (0,)), LmiSpec("Q", 3, (1, 2)))


def _block(n_refine: int | None = None, predict: bool = True) -> LmiLayout:
    block = LmiLayout(SPECS, n_refine=n_refine, predict=predict, name="lmis")
    mask = block.pattern(LAYOUT)
    assert mask.shape == (block.n_rows, LAYOUT.n_z)
    return block


@pytest.mark.parametrize(("r", "rows"), [(1, 10), (2, 10), (3, 10), (4, 14), (5, 20), (8, 44)])
def test_default_refinement_rows_span_the_symmetric_matrices(r: int, rows: int) -> None:
    """max(10, r(r+1)/2 + r): 10 until the r(r+1)/2-dimensional space of Ṙ needs more."""
    assert default_n_refine(r) == rows
    assert default_n_refine(r) >= r * (r + 1) // 2 + r
    assert DEFAULT_N_REFINE == 10 and DEFAULT_TOL == 1e-6


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"specs": []}, "an LMI block needs at least one LMI"),
    ({"specs": [LmiSpec("R", 2, (0,)), LmiSpec("R", 3, (0,))]},
     "LMI names must be unique, got ['R', 'R']"),
    ({"n_refine": -1}, "n_refine must be an integer ≥ 0 or None, got -1"),
    ({"n_refine": 2.0}, "n_refine must be an integer ≥ 0 or None, got 2.0"),
    ({"tol": 0.0}, "refinement tol must be finite and > 0, got 0.0"),
    ({"tol": math.nan}, "refinement tol must be finite and > 0, got nan"),
    ({"tol": math.inf}, "refinement tol must be finite and > 0, got inf"),
    ({"predict": 1}, "predict must be True or False, got 1"),
])
def test_invalid_settings_are_refused_naming_the_setting(kwargs: dict, message: str) -> None:
    specs = kwargs.pop("specs", SPECS)
    with pytest.raises(ProblemError) as err:
        LmiLayout(specs, **kwargs)
    assert str(err.value) == message


def test_rows_rounds_and_report_names_follow_the_lmis() -> None:
    default = LmiLayout(SPECS)
    assert default.n_rows == (2 + 10) + (3 + 10) and default.refine_rounds == 10
    assert default.n_refine is None and default.tol == DEFAULT_TOL and default.soft
    big = LmiLayout([LmiSpec("P", 2, (0,)), LmiSpec("Big", 4, (0,))])
    assert big.refine_rounds == 14 and big.n_rows == (2 + 10) + (4 + 14)
    given = LmiLayout(SPECS, n_refine=3, tol=1e-4)
    assert given.n_rows == (2 + 3) + (3 + 3) and given.refine_rounds == 3
    assert given.tol == 1e-4
    assert given.report_names == ("P.eig0", "P.eig1", "P.lambda_min_exact", "P.rounds",
                                  "Q.eig0", "Q.eig1", "Q.eig2", "Q.lambda_min_exact",
                                  "Q.rounds")
    none = LmiLayout(SPECS, n_refine=0)
    assert none.n_rows == 5 and none.refine_rounds == 0
    assert none.soft_rows().tolist() == [True] * 5  # the slack may relax every LMI row


def test_rows_touch_only_the_kdot_columns_each_lmi_depends_on() -> None:
    block = LmiLayout(SPECS, n_refine=3)
    mask = block.pattern(LAYOUT)
    p_rows, q_rows = slice(0, 5), slice(5, 11)
    expect = np.zeros((11, 4), dtype=bool)
    expect[p_rows, 1] = True  # u is column 0; k̇_l is column 1 + l
    expect[q_rows, 2:4] = True
    np.testing.assert_array_equal(mask, expect)
    with pytest.raises(ProblemError, match=r"^LMI 'Q': depends_on index 3 outside \[0, 3\)$"):
        LmiLayout([LmiSpec("Q", 3, (3,))]).pattern(LAYOUT)
    with pytest.raises(ProblemError, match=r"LMI 'Q': depends_on index -1"):
        LmiLayout([LmiSpec("Q", 3, (-1,))]).pattern(LAYOUT)


def test_each_lmi_owns_its_rows_and_columns() -> None:
    block = _block(n_refine=3)
    p, q = block._states
    assert (p.name, p.r, p.rr, p.row0, p.off, p.first_slot, p.n_rows) == ("P", 2, 4, 0, 0, 2, 5)
    assert (q.name, q.r, q.rr, q.row0, q.off, q.first_slot, q.n_rows) == ("Q", 3, 9, 5, 4, 8, 6)
    assert p.small and not q.small
    assert [block.owner(i) for i in range(block.n_rows)] == ["P"] * 5 + ["Q"] * 6
    assert block.owner(block.n_rows) == "lmis"  # outside every LMI: the block itself
    assert p.Z_slots.shape == (3, 4) and q.Z_slots.shape == (3, 9)
    assert p.eig.shape == (2,) and q.V.shape == (3, 3) and q.W.shape == (9, 3)


@pytest.mark.parametrize(("n_refine", "predict", "expect"), [
    (3, True, (True, False)),  # only 2×2 LMIs predict their cut
    (3, False, (False, False)),
    (0, True, (False, False)),  # no slot to write the predicted cut into
])
def test_only_two_by_two_lmis_with_a_slot_predict(n_refine: int, predict: bool,
                                                  expect: tuple[bool, bool]) -> None:
    block = _block(n_refine=n_refine, predict=predict)
    assert tuple(s.predicts for s in block._states) == expect


def test_the_stacked_data_is_viewed_by_each_lmi() -> None:
    """data = (vec R (C), ∂vec R/∂k (C × n_kd, row-major), rhs (C)) with C = 4 + 9: what the
    evaluator writes into ``data`` is each LMI's R, column-major (vec)."""
    block = _block(n_refine=3)
    C = 4 + 9
    assert block.data.shape == (C * (LAYOUT.n_kd + 2),)
    block.data[:C] = np.arange(C, dtype=float)
    p, q = block._states
    np.testing.assert_array_equal(p.R, np.arange(4.0).reshape(2, 2))
    np.testing.assert_array_equal(q.R, np.arange(4.0, 13.0).reshape(3, 3))
    assert np.shares_memory(p.R, block.data) and np.shares_memory(q.R, block.data)
    assert not np.shares_memory(p.M, q.M)  # each LMI its own columns


def test_the_packed_eigen_cuts_land_on_both_eigen_rows_of_a_two_by_two_lmi() -> None:
    """``pack_eig`` writes the 2×2 LMI's two eigen-cut rows of Z (4 doubles each) at byte
    offset ``eig_rows_at``, skipping the rest of the first row."""
    block = _block(n_refine=3)
    C = 13
    p, q = block._states
    assert p.pack_eig.size == 8 * (C + 4) and q.pack_eig.size == 0  # 3×3: no packed cuts
    Z = np.zeros((block.n_rows, C))
    p.pack_eig.pack_into(Z.data.cast("B"), p.eig_rows_at, *range(1, 9))
    np.testing.assert_array_equal(Z[p.row0, p.off:p.off + 4], [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(Z[p.row0 + 1, p.off:p.off + 4], [5.0, 6.0, 7.0, 8.0])
    assert np.count_nonzero(Z) == 8
    assert q.eig_rows_at == 8 * (q.row0 * C + q.off)
    assert isinstance(p.pack_eig, struct.Struct)


def test_bind_makes_every_row_one_sided_and_reset_drops_the_kept_cuts() -> None:
    block = _block(n_refine=3)
    n = block.n_rows
    A = np.full((n, LAYOUT.n_z), 7.0)
    lo, hi = np.zeros(n), np.zeros(n)
    block.bind(A, lo, hi)
    assert (lo == -math.inf).all() and (hi == math.inf).all()
    assert block.A is A and block.lo is lo and block.hi is hi
    p, q = block._states
    for s in (p, q):
        s.Z_slots[:] = 1.0
        s.used, s.filled = 2, 3
        s.slot_pq.append((1.0, 0.0))
        s.pred_slot = 1
        s.final_pq = s.prev_pq = (0.0, 1.0)
        s.lam_at = ([0.5], 0.25)
    block.reset()
    for s in (p, q):
        assert not s.Z_slots.any()
        assert (s.used, s.filled, s.slot_pq, s.pred_slot) == (0, 0, [], -1)
        assert s.final_pq is None and s.prev_pq is None and s.lam_at == (None, 0.0)
