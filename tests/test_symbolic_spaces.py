"""Parameter blocks and spaces of symbolic models (pcbf_rt/symbolic/spaces.py).

A user's own Space — S¹ stored as a unit vector, one tangent coordinate, the rotation as its
retraction — declared with ``Model.param_block`` must run like the same manifold written as
callables (tests/test_params.py): the closed loops agree to 1e-12 (the same numbers, the
derivatives only come from CasADi instead of by hand, so they round differently) and ‖k‖ = 1
holds at every sample to 1e-12 on either engine.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_params import RADIUS, Circle, leash_problem

from pcbf_rt import Model, ProblemError, SafetyFilter, simulate
from pcbf_rt.symbolic.spaces import EUCLIDEAN, ParamBlock, Space, matrix_block


def _rotate(k: ca.SX, xi: ca.SX) -> ca.SX:
    c, s = ca.cos(xi[0]), ca.sin(xi[0])
    return ca.vertcat(c * k[0] - s * k[1], s * k[0] + c * k[1])


S1 = Space("S1", 2, 1, _rotate, project=lambda v: v / np.linalg.norm(v))


def _ring() -> Model:
    m = Model("ring", mu=0.1, alpha=2.0)
    x = m.state("x", "y")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param_block(ParamBlock(("kc", "ks"), ca.SX.sym("q", 2), np.array([1.0, 0.0]), S1))
    m.dynamics(u)
    m.barrier("leash", 0.5**2 - ca.sumsqr(x - RADIUS * k))
    return m


def test_a_user_space_matches_the_same_manifold_as_callables() -> None:
    flt = SafetyFilter(_ring(), dt=0.01)
    assert (flt.layout.n_k, flt.layout.n_kd) == (2, 1)
    sym = simulate(flt, [RADIUS, 0.0], 4.0, lambda t: np.array([0.0, 1.0]))
    ref = simulate(SafetyFilter(leash_problem(Circle()), dt=0.01), [RADIUS, 0.0], 4.0,
                   lambda t: np.array([0.0, 1.0]))
    assert np.abs(np.hypot(sym.k[:, 0], sym.k[:, 1]) - 1.0).max() <= 1e-12
    assert np.abs(sym.k - ref.k).max() <= 1e-12 and np.abs(sym.x - ref.x).max() <= 1e-12
    assert sym.h.min() >= -1e-9 and set(sym.status[:-1]) == {"optimal"}
    assert sym.k[-1, 1] > 0.5  # the anchor turned


def test_euclidean_blocks_and_their_init() -> None:
    b = ParamBlock.euclidean(("a", "b", "c"))
    assert b.space is EUCLIDEAN and (b.dim, b.tangent_dim) == (3, 3)
    assert b.init.tolist() == [0.0, 0.0, 0.0] and b.sym.shape == (3, 1)
    assert ParamBlock.euclidean(("a", "b"), 2.5).init.tolist() == [2.5, 2.5]
    assert ParamBlock(("c", "s"), ca.SX.sym("q", 2), np.array([1.0, 0.0]), S1).tangent_dim == 1
    for bad in ([1.0, 2.0], [1.0, np.nan, 0.0]):
        with pytest.raises(ProblemError, match=r"parameters \['a', 'b', 'c'\]: init must be 3 "
                                               r"finite numbers, got \["):
            ParamBlock.euclidean(("a", "b", "c"), bad)


def _numeric(mat: ca.SX, sym: ca.SX, values: list[float]) -> np.ndarray:
    return np.array(ca.Function("m", [sym], [mat])(values))


def test_symmetric_blocks_pack_the_upper_triangle() -> None:
    init = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 5.0], [3.0, 5.0, 6.0]])
    block, mat = matrix_block("P", 3, 3, symmetric=True, init=init)
    assert block.names == ("P11", "P12", "P13", "P22", "P23", "P33")
    assert block.init.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert _numeric(mat, block.sym, block.init.tolist()).tolist() == init.tolist()
    packed, _ = matrix_block("P", 2, 2, symmetric=True, init=[7.0, 8.0, 9.0])
    assert packed.init.tolist() == [7.0, 8.0, 9.0]


def test_general_and_vector_blocks_are_row_by_row() -> None:
    block, mat = matrix_block("G", 2, 3, symmetric=False, init=np.arange(6.0).reshape(2, 3))
    assert block.names == ("G11", "G12", "G13", "G21", "G22", "G23")
    assert _numeric(mat, block.sym, list(range(6))).tolist() == [[0, 1, 2], [3, 4, 5]]
    col, _ = matrix_block("v", 3, 1, symmetric=False)
    row, _ = matrix_block("w", 1, 2, symmetric=False)
    assert col.names == ("v1", "v2", "v3") and row.names == ("w1", "w2")
    assert col.init.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(("args", "kw", "message"), [
    (("P", 2, 3), {"symmetric": True}, "symmetric parameter 'P' must be square"),
    (("P", 0, 2), {"symmetric": False}, "matrix parameter 'P': size must be positive"),
    (("P", 2, 2.0), {"symmetric": False}, "matrix parameter 'P': size must be positive"),
    (("P", 2, 2), {"symmetric": True, "init": [[1.0, 2.0], [0.0, 1.0]]},
     "symmetric parameter 'P': init is not symmetric"),
    (("P", 2, 2), {"symmetric": True, "init": [1.0, 2.0]},
     r"parameters \['P11', 'P12', 'P22'\]: init must be 3 finite numbers"),
])
def test_bad_matrix_blocks_name_the_parameter(args, kw, message: str) -> None:
    with pytest.raises(ProblemError, match=message):
        matrix_block(*args, **kw)
