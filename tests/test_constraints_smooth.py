"""The evaluator's row block (pcbf_rt/constraints/smooth.py) as compiled into the QP.

A callable problem with two pieces and two parameter constraints: the block owns four
contiguous rows named after their pieces and constraints, piece rows may touch u and k̇,
ρ rows only k̇, all four are soft (the slack relaxation may relax them) while the input rows
are not, and rows start unbounded until the first evaluation writes them.
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt import InputPolytope, Problem, SafetyFilter, SmoothPiece
from pcbf_rt.constraints.param import ScalarParamConstraint
from pcbf_rt.constraints.smooth import SmoothRows
from pcbf_rt.evaluation import RowSpec


def _problem() -> Problem:
    def piece(name: str, i: int) -> SmoothPiece:
        grad = np.zeros(2)
        grad[i] = -1.0
        return SmoothPiece(name, lambda x, k, t: 1.0 - x[i], lambda x, k, t: grad,
                           lambda x, k, t: np.array([1.0, 0.0]))

    def rho(name: str, j: int) -> ScalarParamConstraint:
        grad = np.zeros(2)
        grad[j] = 1.0
        return ScalarParamConstraint(name, lambda k, t: k[j] + 1.0, lambda k, t: grad)

    return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box([-1.0, -1.0], [1.0, 1.0]), params=2,
                   barrier=[piece("px", 0), piece("py", 1)], rho=[rho("ka", 0), rho("kb", 1)])


def test_rows_are_laid_out_named_and_flagged() -> None:
    flt = SafetyFilter(_problem(), dt=0.01)
    qp = flt.qp
    span = qp.row_of("model")
    assert span.stop - span.start == 4
    rows = range(span.start, span.stop)
    assert [qp.owner_of_row(r) for r in rows] == ["'px'", "'py'", "'ka'", "'kb'"]
    assert qp.pattern[span.start:span.start + 2].all()  # u and k̇ columns
    assert qp.pattern[span.start + 2:span.stop].tolist() == [[False, False, True, True]] * 2
    assert qp.soft_rows[span.start:span.stop].all()
    inputs = qp.row_of("inputs")
    assert not qp.soft_rows[inputs.start:inputs.stop].any()


def test_the_evaluation_writes_the_rows() -> None:
    flt = SafetyFilter(_problem(), dt=0.01, sample_exact=False)
    flt([0.25, 0.5], [0.0, 0.0], 0.0)
    qp, s = flt.qp, flt.qp.row_of("model").start
    assert qp.A[s].tolist() == [-1.0, 0.0, 1.0, 0.0] and qp.lo[s] == -0.75
    assert qp.A[s + 1].tolist() == [0.0, -1.0, 1.0, 0.0] and qp.lo[s + 1] == -0.5
    assert qp.A[s + 2].tolist() == [0.0, 0.0, 1.0, 0.0] and qp.lo[s + 2] == -1.0
    assert qp.hi[s:s + 4].tolist() == [math.inf] * 4


def test_a_block_starts_unbounded_and_reports_its_rows_by_kind() -> None:
    specs = [RowSpec("h", "piece", True, True, (True, True)),
             RowSpec("r", "rho", True, False, (False, True)),
             RowSpec("extra", "row", False, False, (True, False))]
    block = SmoothRows(specs)
    A, lo, hi = np.zeros((3, 2)), np.zeros(3), np.zeros(3)
    block.bind(A, lo, hi)
    assert lo.tolist() == [-math.inf] * 3 and hi.tolist() == [math.inf] * 3
    assert block.soft_rows().tolist() == [True, True, False]
    assert [block.owner(i) for i in range(3)] == ["h", "r", "extra"]
    assert block.rows_of("piece") == [0] and block.rows_of("rho") == [1]
    assert block.rows_of("row") == [2] and block.rows_of("lmi") == []
