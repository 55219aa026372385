"""The finite-difference Jacobian checker, run over every shipped config's problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import SmoothPiece, config
from pcbf_rt.jacobian import check_jacobians
from pcbf_rt.problem import Problem

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_shipped_problem_has_consistent_derivatives(path: Path) -> None:
    scenario = config.load(path)
    problem = scenario.problem
    rng = np.random.default_rng(0)
    k0 = np.array(scenario.k0)
    x0 = np.array(scenario.x0)
    for _ in range(10):
        x = x0 + rng.normal(scale=0.3, size=x0.size)
        k = k0 * (1.0 + 0.05 * rng.normal(size=k0.size)) + 0.01 * rng.normal(size=k0.size)
        t = float(rng.uniform(0.0, scenario.horizon))
        checks = check_jacobians(problem, x, k, t)
        assert checks and all(c.ok for c in checks), [c for c in checks if not c.ok]


def test_a_wrong_derivative_is_caught() -> None:
    wrong = SmoothPiece("wall", value=lambda x, k, t: k[0] - x[0] ** 2,
                        grad_x=lambda x, k, t: np.array([-x[0]]),  # should be −2x
                        grad_k=lambda x, k, t: np.array([1.0]))
    from pcbf_rt import InputPolytope

    problem = Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                      inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[wrong])
    bad = [c for c in check_jacobians(problem, np.array([1.0]), np.array([2.0]), 0.0)
           if not c.ok]
    assert [(c.constraint, c.wrt) for c in bad] == [("wall", "x")]
    assert bad[0].max_error == pytest.approx(1.0, rel=1e-6)
