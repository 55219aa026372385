"""Declarations of a symbolic model (pcbf_rt/symbolic/parts.py): custom and extra rows, names.

ẋ = u ∈ [−5, 5]², k = (a, b), α = 2. Piece h₁ = 1 − x₀ with a custom row −u₀ ≥ −½·h₁
(replacing the default −u₀ ≥ −2·h₁); piece h₂ = 3 − x₁ + b, imposed only within 1 of the
minimum, with a custom row −u₁ + ḃ ≥ −h₂ whose k̇ coefficient is given by name; an extra hard
row u₀ + u₁ ≤ ½. At x = 0 (h₁ = 1, h₂ = 3), by hand:
u_ref = (5, −5): u₀ = ½ (the custom row, not 2); u_ref = (−5, 5): h₂ is not imposed, so with
``when="imposed"`` u₁ = 5, and with ``when="always"`` the row binds: min (u₁ − 5)² + ḃ² s.t.
u₁ − ḃ ≤ 3 gives u₁ = 4, ḃ = 1; u_ref = (5, 5): the extra row gives (¼, ¼). Tolerance 1e-8
(DAQP's row accuracy; custom rows are not checked, so no ε margin).
"""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import Model, ProblemError, SafetyFilter
from pcbf_rt.symbolic.parts import Row


def _model(when: str = "imposed") -> Model:
    m = Model("parts", mu=1.0, alpha=2.0)
    x = m.state("x0", "x1")
    u = m.input("u0", "u1", lo=-5.0, hi=5.0)
    k = m.param("a", "b")
    m.dynamics(u)
    m.barrier("h1", 1 - x[0], rows=[Row(u=[-1.0, 0.0], lo=-0.5 * (1 - x[0]))])
    m.barrier("h2", 3 - x[1] + k[1], activity_margin=1.0,
              rows=[Row(u=[0.0, -1.0], kdot={"b": 1.0}, lo=-(3 - x[1] + k[1]), when=when)])
    m.row("cap", u=[1.0, 1.0], hi=0.5, soft=False)
    return m


def _step(when: str, u_ref) -> tuple[np.ndarray, np.ndarray, SafetyFilter]:
    flt = SafetyFilter(_model(when), dt=0.01)
    u = flt([0.0, 0.0], u_ref, 0.0)
    return u, flt.last.kdot, flt


def test_a_custom_row_replaces_the_default() -> None:
    u, _, flt = _step("imposed", [5.0, -5.0])
    assert abs(u[0] - 0.5) <= 1e-8
    rows = {flt.qp.owner_of_row(r): r for r in range(flt.qp.n_rows)}
    assert flt.qp.A[rows["'h1'"]].tolist() == [-1.0, 0.0, 0.0, 0.0]
    assert flt.qp.A[rows["'h2'"]].tolist() == [0.0, -1.0, 0.0, 1.0]  # ḃ by name


@pytest.mark.parametrize(("when", "u1", "bdot"), [("imposed", 5.0, 0.0), ("always", 4.0, 1.0)])
def test_when_decides_whether_an_inactive_piece_keeps_its_row(when: str, u1: float,
                                                              bdot: float) -> None:
    u, kdot, flt = _step(when, [-5.0, 5.0])
    assert flt.last.imposed.tolist() == [True, False]
    assert abs(u[1] - u1) <= 1e-8 and np.abs(kdot - [0.0, bdot]).max() <= 1e-8


def test_an_extra_row_is_imposed_and_hard() -> None:
    u, _, flt = _step("imposed", [5.0, 5.0])
    assert np.abs(u - [0.25, 0.25]).max() <= 1e-8
    row = next(r for r in range(flt.qp.n_rows) if flt.qp.owner_of_row(r) == "'cap'")
    assert not flt.qp.soft_rows[row] and flt.qp.hi[row] == 0.5


def test_k_coefficients_by_an_unknown_name_are_refused() -> None:
    m = Model("bad", mu=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    m.param("a")
    m.dynamics(u)
    m.barrier("h", 1 - x[0], rows=[Row(u=-1.0, kdot={"z": 1.0}, lo=-1.0)])
    with pytest.raises(ProblemError, match="no parameter 'z'; parameters: a"):
        SafetyFilter(m, dt=0.01)


@pytest.mark.parametrize(("names", "message"), [
    ((), "give at least one name"),
    (("",), "names must be non-empty strings, got ''"),
    (("x", 3), "names must be non-empty strings, got 3"),
])
def test_names_must_be_given(names, message: str) -> None:
    with pytest.raises(ProblemError, match=message):
        Model("n").state(*names)


@pytest.mark.parametrize(("alpha", "message"), [
    (0.0, "gain must be finite and > 0, got 0.0"),
    ("fast", "expected a positive gain or a function of y, got 'fast'"),
])
def test_chain_gains_are_checked(alpha, message: str) -> None:
    m = Model("hocbf", mu=1.0)
    x = m.state("p", "v")
    u = m.input("a", lo=-1.0, hi=1.0)
    m.param("k")
    m.dynamics([x[1], u[0]])
    with pytest.raises(ProblemError, match=message):
        m.barrier("h", 1 - x[0], relative_degree=2, alphas=[alpha])
        SafetyFilter(m, dt=0.01)
