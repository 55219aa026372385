"""The float path of 2×2 LMIs: ``evaluate2``, the eigen-projectors ``proj2``, and its errors.

``LmiRows`` fills a block whose LMIs are all 2×2, time-invariant and offer
``MatrixConstraint.evaluate2`` on Python floats (the §4.2 example does); everything else takes
the array path (``evaluate``). Both must write the same rows: the float path only moves the
same IEEE operations out of NumPy, so the comparisons below are exact.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from lmi_rows import rows_after

from pcbf_rt import InputPolytope, Problem, SafetyFilter, SmoothPiece
from pcbf_rt.constraints.lmi import LmiRows, MatrixConstraint
from pcbf_rt.constraints.lmi_small import eig2, lam_min2, proj2
from pcbf_rt.constraints.matrix_constraint import write2
from pcbf_rt.errors import ModelError


class Data2(MatrixConstraint):
    """A 2×2 time-invariant LMI with fixed data, offering both evaluate and evaluate2."""

    size = 2

    def __init__(self, name: str, R: np.ndarray, dR: np.ndarray) -> None:
        self.name = name
        self.R, self.dR = R, dR
        self.mode = "ok"

    def evaluate2(self, k: list[float], t: float) -> tuple[float, ...]:
        if self.mode == "raise":
            raise ValueError("model blew up")
        v: list[float] = [self.R[0, 0], self.R[0, 1], self.R[1, 1]]
        for D in self.dR:
            v += (D[0, 0], D[0, 1], D[1, 1])
        if self.mode == "short":
            v = v[:-1]
        elif self.mode == "nan":
            v[0] = math.nan
        return tuple(float(a) for a in v)

    def evaluate(self, k, t, R, dR, dRt) -> None:
        write2(self.evaluate2(k.tolist(), t), R, dR)


def _sym(rng: np.random.Generator) -> np.ndarray:
    X = rng.normal(size=(2, 2))
    return X + X.T


def _array_path(block: LmiRows) -> None:
    assert block._floats  # every constraint offers evaluate2
    block._floats = False


@pytest.mark.parametrize("seed", range(30))
def test_evaluate2_path_writes_exactly_the_array_path_rows(seed: int) -> None:
    """Random 2×2 data (1–3 LMIs, some singular, n_kd = 1–5, refinement with slot
    replacement): the float path (evaluate2, one struct write) and the array path (evaluate)
    give bit-identical rows, bounds, reports and guard margins."""
    rng = np.random.default_rng(seed)
    n_kd = int(rng.integers(1, 6))
    lmis = []
    for j in range(int(rng.integers(1, 4))):
        G = rng.normal(size=(2, int(rng.integers(0, 3))))
        lmis.append(Data2(f"R{j}", G @ G.T, np.array([_sym(rng) for _ in range(n_kd)])))
    kdots = [rng.normal(scale=3.0, size=n_kd) for _ in range(5)]
    fast = rows_after(LmiRows(lmis, 5.0, n_refine=3), n_kd, kdots, fills=2)
    slow = rows_after(LmiRows(lmis, 5.0, n_refine=3), n_kd, kdots, _array_path, fills=2)
    for a, b in zip(fast, slow, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y))


def test_lmi_replay_is_identical_on_the_float_and_the_array_path() -> None:
    """The §4.2 replay (500 steps): the model's LMIs through evaluate2 and, forced, through
    evaluate give the same u, k and reports at every step, bit for bit."""
    from pcbf_rt.bench.scenarios import all_scenarios

    sc = all_scenarios()["lmi_double_integrator"]
    filters = [SafetyFilter(sc.problem(), dt=sc.dt) for _ in range(2)]
    assert filters[0].block("lmi")._floats
    filters[1].block("lmi")._floats = False
    xs = [np.zeros(2), np.zeros(2)]
    for i, r in enumerate(sc.references()):
        recs = []
        for j, flt in enumerate(filters):
            u = flt(xs[j], r, i * sc.dt)
            xs[j] = sc.plant(xs[j], float(u[0]))
            recs.append(flt.last)
        a, b = recs
        assert np.array_equal(a.data, b.data) and a.solves == b.solves


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3),
       st.sampled_from([1.0, 1e-9, 0.0]))
@example(-0.0, 0.0, 0.0, 1.0)  # found by this test: eig2's basis for −0·I is (e2, e1)
@example(-0.0, -0.0, 0.0, 1.0)
def test_proj2_gives_eig2s_eigenvalues_and_eigenvector_outer_products(
        a: float, b: float, d: float, off_scale: float) -> None:
    """λ_min, λ_max are eig2's exactly (same formula); vec(ξξᵀ) of both eigenvectors agree
    to 1e-14 (entries lie in [−½, 1]; eig2 rounds through atan2, cos and sin, proj2 through
    one division); a multiple of I gets eig2's basis. lam_min2 is proj2's λ_min."""
    b *= off_scale
    l0, l1, c, s = eig2((a, b, d))
    p0, p1, p, q = proj2(a, b, d)
    assert (p0, p1) == (l0, l1) and lam_min2((a, b, d)) == l0
    # ξ_min = (−s, c), ξ_max = (c, s)
    assert np.allclose((0.5 - p, -q, 0.5 + p), (s * s, -s * c, c * c), rtol=0, atol=1e-14)
    assert np.allclose((0.5 + p, q, 0.5 - p), (c * c, c * s, s * s), rtol=0, atol=1e-14)


def _user_problem(lmi: Data2) -> Problem:
    """A 1-D integrator, h = k0 − x², with one user LMI on k = (k0, k1)."""
    piece = SmoothPiece("h", lambda x, k, t: k[0] - x[0] ** 2,
                        lambda x, k, t: np.array([-2.0 * x[0]]),
                        lambda x, k, t: np.array([1.0, 0.0]))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=2, barrier=[piece],
                   blocks=[LmiRows([lmi], 2.0)], k0=np.array([1.0, 0.5]), name="user")


@pytest.mark.parametrize(("mode", "words"), [("short", "3 + 3·n_kd"), ("nan", "finite"),
                                             ("raise", "ValueError: model blew up")])
def test_evaluate2_errors_name_the_lmi_and_leave_the_filter_unchanged(mode: str,
                                                                      words: str) -> None:
    """A wrong-length, non-finite or raising evaluate2 is a ModelError naming the LMI; k, the
    last record and the warm start are untouched: the next good call returns what a filter
    that never saw the error returns."""
    R, dR = np.diag([2.0, 1.0]), np.array([np.eye(2), [[0.0, 1.0], [1.0, 0.0]]])
    bad, good = Data2("Rb", R, dR), Data2("Rb", R, dR)
    flt, ref = SafetyFilter(_user_problem(bad)), SafetyFilter(_user_problem(good))
    for f in (flt, ref):
        f(np.array([0.2]), 0.5, 0.0)
    k, last = flt.k, flt.last
    flt.block("lmi").constraints[0].mode = mode
    with pytest.raises(ModelError) as err:
        flt(np.array([0.3]), 0.5, 0.01)
    assert err.value.constraint == "Rb" and words in str(err.value)
    assert np.array_equal(flt.k, k) and flt.last is last
    flt.block("lmi").constraints[0].mode = "ok"
    for f in (flt, ref):
        f(np.array([0.3]), 0.5, 0.01)
    assert np.array_equal(flt.last.data, ref.last.data)


def test_sampled_barrier_row_with_a_non_finite_alpha_names_the_piece() -> None:
    """The §4.2 barrier row promises finite numbers (the compiler skips its check), so it
    checks them itself: a user α returning NaN is a ModelError naming the piece ``h``, with
    the filter unchanged."""
    from pcbf_rt.models import lmi

    flaky = {"nan": False}

    def alpha(h: float) -> float:
        return math.nan if flaky["nan"] else 5.0 * h

    problem = dataclasses.replace(lmi.make_problem(), alpha=alpha)
    flt = SafetyFilter(problem, dt=0.005)
    assert flt.block("barrier").writes_finite
    flt(np.zeros(2), 0.5, 0.0)
    k, last = flt.k, flt.last
    flaky["nan"] = True
    with pytest.raises(ModelError) as err:
        flt(np.array([0.001, 0.1]), 0.5, 0.005)
    assert err.value.constraint == "h" and "sampled-data row not finite" in str(err.value)
    assert np.array_equal(flt.k, k) and flt.last is last


def test_report_writes_strided_and_float32_outputs_too() -> None:
    """report() writes through one struct call into the filter's contiguous float64 view; any
    other output array (strided, float32) gets the same numbers by plain assignment."""
    rng = np.random.default_rng(5)
    G = rng.normal(size=(2, 2))
    block = LmiRows([Data2("R", G @ G.T, np.array([_sym(rng) for _ in range(2)]))], 5.0)
    rows_after(block, 2, [rng.normal(size=2)])
    n = len(block.report_names)
    dense, strided, single = np.zeros(n), np.zeros(2 * n)[::2], np.zeros(n, dtype=np.float32)
    for out in (dense, strided, single, dense):
        block.report(out)
    assert np.array_equal(dense, strided) and np.allclose(dense, single, rtol=1e-6, atol=0)
    R = G @ G.T  # the reported eigenvalues are R's (rounding of O(1) sums: 1e-12)
    assert np.allclose(dense[:2], np.linalg.eigvalsh(R), rtol=0, atol=1e-12)
