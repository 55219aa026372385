"""The fixed-sparsity compiler: layout, explicit zeros, CSC gather, pattern enforcement."""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import ProblemError, SafetyFilter
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout, RowBlock
from pcbf_rt.constraints.inputs import InputPolytope, InputRows
from pcbf_rt.models import acc


def _acc_filter(backend: str = "daqp") -> SafetyFilter:
    return SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader), backend=backend,
                        dt=0.01)


def test_layout_of_the_acc_qp() -> None:
    qp = _acc_filter().qp
    assert qp.n_z == 3  # z = (u, ṗ0, v̇0)
    # the input box, the model's pieces (h0, h1 twice, h2) and ρ1..ρ3, the extra stopping cut
    assert [(s.name, s.stop - s.start) for s in qp.spans] == [
        ("inputs", 1), ("model", 7), ("rows", 1)]
    assert [qp.owner_of_row(r) for r in range(9)] == [
        "'inputs'", "'h0'", "'h1'", "'h1'", "'h2'", "'rho1'", "'rho2'", "'rho3'",
        "'stopping_cut'"]
    # P = 2·blockdiag(W, μV) with W = 1, μ = 0.1, V = I (the paper's cost, eq. 14)
    assert np.array_equal(qp.P, np.diag([2.0, 0.2, 0.2]))
    assert qp.soft_rows.tolist() == [False] + [True] * 8
    # each row's pattern is the structure of its expressions: h0 touches (u, ṗ0, v̇0), the h1
    # rows only u, h2 (u, ṗ0), ρ1 (ṗ0, v̇0), ρ2 and ρ3 only v̇0, the cut only u
    assert qp.pattern.astype(int).tolist() == [
        [1, 0, 0], [1, 1, 1], [1, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1], [0, 0, 1], [0, 0, 1],
        [1, 0, 0]]


def test_csc_keeps_explicit_zeros_and_matches_dense_values() -> None:
    flt = _acc_filter()
    x = np.array([0.0, 0.0])
    nnz = int(flt.qp.pattern.sum())
    for i in range(400):
        flt(x, [1.0], i * 0.01)
        x = flt.predicted_state()
        csc = flt.qp.csc_matrix()
        assert csc.nnz == nnz  # structural zeros are stored, never dropped
        assert np.array_equal(csc.toarray(), flt.qp.A)
        flt.qp.check_pattern()  # every block stayed inside its declared pattern


class _Rogue(RowBlock):
    """A block that writes outside the pattern it declared (to test the loud failure)."""

    def __init__(self) -> None:
        self.name = "rogue"
        self.n_rows = 1

    def pattern(self, layout: Layout) -> np.ndarray:
        mask = np.zeros((1, layout.n_z), dtype=bool)
        mask[0, 0] = True
        return mask

    def write(self) -> None:
        self.A[0, 1] = 1.0
        self.lo[0] = -1.0


def test_writing_outside_the_pattern_is_an_error_naming_the_block() -> None:
    layout = Layout(n_x=1, n_u=1, n_k=1, n_kd=1)
    rogue = _Rogue()
    qp = CompiledQP(layout, [InputRows(InputPolytope.box(-1.0, 1.0)), rogue], np.eye(1),
                    1.0, np.eye(1))
    qp.check_pattern()
    rogue.write()
    with pytest.raises(ProblemError, match=r"'rogue' wrote outside its declared pattern"):
        qp.check_pattern()


def test_pattern_shape_is_checked_at_compile_time() -> None:
    class BadShape(_Rogue):
        def pattern(self, layout: Layout) -> np.ndarray:
            return np.ones((2, layout.n_z), dtype=bool)

    with pytest.raises(ProblemError, match="'rogue': pattern must have shape"):
        CompiledQP(Layout(1, 1, 1, 1), [BadShape()], np.eye(1), 1.0, np.eye(1))


def test_reference_sets_linear_cost() -> None:
    flt = _acc_filter()
    flt(np.zeros(2), 0.7, 0.0)
    assert flt.qp.q.tolist() == [-1.4, 0.0, 0.0]  # q = (−2W·u_ref, 0)
