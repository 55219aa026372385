"""The filter's compiled parts (pcbf_rt/filter_parts.py): the cut pool's size, the γ·dt bound,
and the compiled QP's row blocks."""

from __future__ import annotations

import pytest

from pcbf_rt import Model, ProblemError, SafetyFilter
from pcbf_rt.filter_parts import CUTS_PER_ROUND, pool_rows
from pcbf_rt.sampled import ROUNDS


@pytest.mark.parametrize(("checked", "rows"), [
    (1, ROUNDS), (2, ROUNDS * 2), (3, ROUNDS * CUTS_PER_ROUND), (12, 12), (13, 13), (33, 33),
])
def test_the_pool_keeps_a_few_cuts_per_round_and_a_row_per_checked_row(checked: int,
                                                                        rows: int) -> None:
    assert pool_rows(checked) == rows
    assert pool_rows(checked) >= checked  # one round that cuts every row fits


def _leash(n: int, alpha: float = 2.0) -> Model:
    """n anchors, each its own leash piece: n checked rows."""
    m = Model(f"leashes{n}", mu=0.5, alpha=alpha)
    x = m.state("x", "y")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param(*[f"a{i}" for i in range(n)], init=[0.1 * i for i in range(n)])
    m.dynamics(u)
    for i in range(n):
        m.barrier(f"leash{i}", 1.0 + 0.1 * i - (x[0] - k[i]) ** 2 - x[1] ** 2)
    return m


@pytest.mark.parametrize("n", [1, 20])
def test_the_compiled_qp_holds_the_pool(n: int) -> None:
    flt = SafetyFilter(_leash(n), dt=0.01, engine="python")
    checked = sum(1 for r in flt.layout.rows if r.checked)
    assert checked >= n
    span = flt.qp.row_of("cuts")
    assert span.stop - span.start == pool_rows(checked)


def test_a_gain_too_large_for_the_step_is_refused_naming_it_and_the_largest_dt() -> None:
    with pytest.raises(ProblemError, match=r"γ·dt = 2 > 1; .* needs dt ≤ 0\.005 s"):
        SafetyFilter(_leash(1, alpha=200.0), dt=0.01)
