"""Cost weights as the evaluator reads them (pcbf_rt/evaluation.py: ``spd``).

None is the identity, a scalar or a row of ``size`` numbers is the diagonal, anything else
must be a (size, size) symmetric positive definite matrix; errors name the weight.
"""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import ProblemError
from pcbf_rt.evaluation import spd


def test_short_forms() -> None:
    assert spd("W", None, 3).tolist() == np.eye(3).tolist()
    assert spd("W", 2.0, 2).tolist() == [[2.0, 0.0], [0.0, 2.0]]
    assert spd("W", [1.0, 4.0], 2).tolist() == [[1.0, 0.0], [0.0, 4.0]]
    assert spd("W", [[3.0]], 1).tolist() == [[3.0]]
    full = [[2.0, 0.5], [0.5, 1.0]]
    assert spd("V", full, 2).tolist() == full


@pytest.mark.parametrize(("mat", "size", "message"), [
    ([1.0, 2.0, 3.0], 2, r"W must have shape \(2, 2\), got \(1, 3\)"),
    (np.eye(3), 2, r"W must have shape \(2, 2\), got \(3, 3\)"),
    ([[1.0, 0.5], [0.0, 1.0]], 2, "W must be symmetric positive definite"),
    ([[1.0, 2.0], [2.0, 1.0]], 2, "W must be symmetric positive definite"),  # eigenvalue −1
    ([0.0, 1.0], 2, "W must be symmetric positive definite"),  # semidefinite
    (-1.0, 1, "W must be symmetric positive definite"),
])
def test_bad_weights_are_named(mat, size: int, message: str) -> None:
    with pytest.raises(ProblemError, match=message):
        spd("W", mat, size)
