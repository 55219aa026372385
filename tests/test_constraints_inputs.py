"""The input polytope U (pcbf_rt/constraints/inputs.py): its forms, box bounds, and QP rows.

The filter's u must lie in U and, with no active barrier row, be the W-projection of u_ref
onto U (W = I here): for U = {u₀ + u₁ ≤ 1, u₀ ≥ −0.5} and u_ref = (2, 2) that is (½, ½)
exactly. Tolerance 1e-9: DAQP's row accuracy is not reached on this two-row problem.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import InputPolytope, Problem, ProblemError, SafetyFilter, SmoothPiece
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.inputs import InputRows


def test_box_broadcasts_scalars_to_m_inputs() -> None:
    box = InputPolytope.box(-1.0, 2.0, m=3)
    assert box.n_u == 3 and box.A.tolist() == np.eye(3).tolist()
    assert box.lo.tolist() == [-1.0] * 3 and box.hi.tolist() == [2.0] * 3
    mixed = InputPolytope.box([-1.0, -3.0], 4.0)
    assert mixed.lo.tolist() == [-1.0, -3.0] and mixed.hi.tolist() == [4.0, 4.0]
    fixed = InputPolytope.box(0.5, 0.5)  # lo = hi: an equality is a valid box
    assert fixed.bounds_of(0) == (0.5, 0.5)


def test_an_empty_box_names_both_bounds() -> None:
    with pytest.raises(ProblemError, match=r"lower \[0.0, 2.0\] exceeds upper \[1.0, 1.0\]"):
        InputPolytope.box([0.0, 2.0], 1.0)


def test_a_polytope_is_one_sided() -> None:
    poly = InputPolytope.polytope([[1.0, 1.0], [-1.0, 0.0]], [1.0, 0.5])
    assert poly.lo.tolist() == [-math.inf, -math.inf] and poly.hi.tolist() == [1.0, 0.5]
    with pytest.raises(ProblemError, match="A_u has 2 rows but b_u 3"):
        InputPolytope.polytope([[1.0, 1.0], [-1.0, 0.0]], [1.0, 0.5, 2.0])


def test_bounds_of_reads_only_rows_along_one_input() -> None:
    poly = InputPolytope.polytope([[2.0, 0.0], [-4.0, 0.0], [1.0, 1.0], [0.0, -1.0]],
                                  [3.0, 2.0, 0.1, 5.0])
    assert poly.bounds_of(0) == (-0.5, 1.5)  # 2u₀ ≤ 3 and −4u₀ ≤ 2; u₀ + u₁ is ignored
    assert poly.bounds_of(1) == (-5.0, math.inf)
    one_row = InputPolytope.polytope([[1.0, 1.0]], [1.0])
    assert one_row.bounds_of(0) == (-math.inf, math.inf)


def test_input_rows_are_written_once_with_their_pattern() -> None:
    poly = InputPolytope.polytope([[1.0, 0.0], [1.0, -2.0]], [1.0, 0.5])
    layout = Layout(n_x=1, n_u=2, n_k=1, n_kd=1)
    rows = InputRows(poly)
    qp = CompiledQP(layout, [rows], np.eye(2), 1.0, np.eye(1))
    assert rows.pattern(layout).tolist() == [[True, False, False], [True, True, False]]
    assert qp.A.tolist() == [[1.0, 0.0, 0.0], [1.0, -2.0, 0.0]]
    assert qp.lo.tolist() == [-math.inf, -math.inf] and qp.hi.tolist() == [1.0, 0.5]


def test_the_filter_projects_u_ref_onto_a_coupled_polytope() -> None:
    poly = InputPolytope.polytope([[1.0, 1.0], [-1.0, 0.0]], [1.0, 0.5])
    piece = SmoothPiece("far", lambda x, k, t: 100.0 - x @ x, lambda x, k, t: -2.0 * x,
                        lambda x, k, t: np.zeros(1))
    flt = SafetyFilter(Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                               inputs=poly, params=1, barrier=[piece]), dt=0.01)
    u = flt([0.0, 0.0], [2.0, 2.0], 0.0)
    assert np.abs(u - [0.5, 0.5]).max() <= 1e-9
    u = flt([0.0, 0.0], [-3.0, 0.0], 0.01)  # only u₀ ≥ −0.5 binds
    assert np.abs(u - [-0.5, 0.0]).max() <= 1e-9
    u = flt([0.0, 0.0], [0.2, -0.7], 0.02)  # inside U: passed through
    assert np.abs(u - [0.2, -0.7]).max() <= 1e-9
