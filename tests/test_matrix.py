"""Matrix packing of k and derivative helpers (pcbf_rt.matrix; paper §4.2, eq. 17–24)."""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt.errors import ProblemError
from pcbf_rt.matrix import DualMatrix, MatrixPacking, sym_product

A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])


def paper_packing() -> MatrixPacking:
    return MatrixPacking().scalar("b").symmetric("P", 2).general("K", 1, 2)


def fd(fun, k: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of a matrix function, shape (n_k, *value.shape)."""
    out = []
    for l in range(k.size):
        e = np.zeros_like(k)
        e[l] = h
        out.append((fun(k + e) - fun(k - e)) / (2 * h))
    return np.array(out)


def test_paper_packing_names_and_layout() -> None:
    pk = paper_packing()
    assert pk.names == ("b", "P11", "P12", "P22", "K1", "K2")
    assert pk.dim == 6
    assert [f.slice for f in pk.fields] == [slice(0, 1), slice(1, 4), slice(4, 6)]


def test_pack_unpack_roundtrip_and_symmetric_basis() -> None:
    pk = paper_packing()
    P = np.array([[2.0, 0.5], [0.5, 3.0]])
    K = np.array([[1.0, -2.0]])
    k = pk.pack(b=0.25, P=P, K=K)
    assert np.array_equal(k, [0.25, 2.0, 0.5, 3.0, 1.0, -2.0])
    parts = pk.unpack(k)
    assert np.array_equal(parts["P"], P) and np.array_equal(parts["K"], K)
    assert parts["b"].shape == (1, 1) and parts["b"][0, 0] == 0.25
    out = np.zeros((2, 2))
    pk.field("P").get_into(k, out)
    assert np.array_equal(out, P)
    # P12 is both off-diagonal entries: ∂P/∂P12 = e1e2ᵀ + e2e1ᵀ
    assert np.array_equal(pk.field("P").basis[1], [[0.0, 1.0], [1.0, 0.0]])
    # the basis reproduces the matrix: P = Σ_l P_l E_l
    assert np.array_equal(np.tensordot(k[1:4], pk.field("P").basis, axes=1), P)


def test_symmetric_3x3_and_general_names() -> None:
    pk = MatrixPacking().symmetric("S", 3).general("G", 2, 2).general("c", 3, 1)
    assert pk.names == ("S11", "S12", "S13", "S22", "S23", "S33",
                        "G11", "G12", "G21", "G22", "c1", "c2", "c3")
    rng = np.random.default_rng(0)
    S = rng.normal(size=(3, 3))
    S = S + S.T
    G = rng.normal(size=(2, 2))
    c = rng.normal(size=(3, 1))
    k = pk.pack(S=S, G=G, c=c)
    parts = pk.unpack(k)
    assert np.allclose(parts["S"], S) and np.allclose(parts["G"], G)
    assert np.allclose(parts["c"], c)


@pytest.mark.parametrize("bad", [
    lambda pk: pk.pack(b=1.0, P=np.eye(2)),                             # K missing
    lambda pk: pk.pack(b=1.0, P=np.eye(2), K=np.ones((1, 2)), Q=1.0),   # unknown field
    lambda pk: pk.pack(b=1.0, P=np.eye(3), K=np.ones((1, 2))),          # wrong shape
    lambda pk: pk.pack(b=1.0, P=[[1.0, 2.0], [0.0, 1.0]], K=np.ones((1, 2))),  # not symmetric
    lambda pk: pk.field("Q"),
    lambda pk: pk.scalar("b"),                                          # duplicate field
])
def test_packing_errors_are_library_errors(bad) -> None:
    with pytest.raises(ProblemError):
        bad(paper_packing())


def _random_k(rng: np.random.Generator) -> np.ndarray:
    return paper_packing().pack(b=rng.uniform(0.01, 1.0), P=_spd(rng), K=rng.normal(size=(1, 2)))


def _spd(rng: np.random.Generator) -> np.ndarray:
    M = rng.normal(size=(2, 2))
    return M @ M.T + np.eye(2)


def paper_lmis_dual(k: np.ndarray) -> list[DualMatrix]:
    """R1, R2, R3 of eq. 20, 22, 24 written once with DualMatrix arithmetic."""
    d = paper_packing().dual(k)
    b, P, K = d["b"], d["P"], d["K"]
    acl = A - B @ K
    R1 = -(P @ acl) - acl.T @ P
    R2 = P - 2.0 * b * (K.T @ K)
    R3 = P - b * np.diag([2.0, 0.0])
    return [R1, R2, R3]


def paper_lmis_value(k: np.ndarray) -> list[np.ndarray]:
    pk = paper_packing()
    parts = pk.unpack(k)
    b, P, K = float(parts["b"][0, 0]), parts["P"], parts["K"]
    acl = A - B @ K
    return [-(P @ acl) - acl.T @ P, P - 2 * b * K.T @ K, P - np.diag([2 * b, 0.0])]


@pytest.mark.parametrize("seed", range(5))
def test_dual_matrix_derivatives_match_finite_differences(seed: int) -> None:
    """Forward-mode ∂R/∂k_l of P(A−BK), 2b·KᵀK, P − diag(2b, 0) vs central differences.

    Tolerance 1e-7: central differences with h = 1e-6 have truncation error O(h²·|R'''|) = 0
    for these polynomials of degree ≤ 3 in k (exact up to the cubic term b·K·K, ~1e-12) and
    rounding error O(ε/h) ≈ 1e-10 on entries of size ~1.
    """
    rng = np.random.default_rng(seed)
    k = _random_k(rng)
    duals = paper_lmis_dual(k)
    values = paper_lmis_value(k)
    for i, (dual, value) in enumerate(zip(duals, values, strict=True)):
        assert np.allclose(dual.value, value, atol=1e-14)
        numeric = fd(lambda kk, i=i: paper_lmis_value(kk)[i], k)
        assert np.abs(dual.d - numeric).max() < 1e-7, f"R{i + 1}"


def test_dual_matrix_products_transpose_and_errors() -> None:
    rng = np.random.default_rng(3)
    n = 4
    X = DualMatrix(rng.normal(size=(2, 3)), rng.normal(size=(n, 2, 3)))
    Y = DualMatrix(rng.normal(size=(3, 2)), rng.normal(size=(n, 3, 2)))
    s = DualMatrix(np.array([[2.0]]), rng.normal(size=(n, 1, 1)))
    Z = (X @ Y).sym()
    expected = X.d @ Y.value + X.value @ Y.d
    assert np.allclose(Z.d, expected + np.swapaxes(expected, 1, 2))
    W = s * X
    assert np.allclose(W.d, 2.0 * X.d + s.d[:, :, :1] * X.value)
    assert np.allclose((X.T).value, X.value.T)
    assert np.allclose((3.0 * X - X).d, 2.0 * X.d)
    assert np.allclose((np.eye(2) @ X).d, X.d)
    with pytest.raises(ProblemError):
        X * Y
    with pytest.raises(ProblemError):
        DualMatrix(np.zeros((2, 2)), np.zeros((3, 2, 3)))


def test_sym_product_matches_explicit_formula() -> None:
    rng = np.random.default_rng(4)
    L, S, M = rng.normal(size=(3, 2)), rng.normal(size=(5, 2, 4)), rng.normal(size=(4, 3))
    out, tmp = np.zeros((5, 3, 3)), np.zeros((5, 3, 4))
    sym_product(L, S, M, out, tmp)
    for l in range(5):
        T = L @ S[l] @ M
        assert np.allclose(out[l], T + T.T, atol=1e-14)
