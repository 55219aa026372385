"""The small QPs the backend tests share (tests/test_backends_*.py).

* :func:`strictly_convex`: min ½zᵀPz + qᵀz, P = [[4, 1], [1, 2]], q = (−1, −6), rows
  z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5 and −z0 + z1 ≥ −2; minimiser (−0.875, 2.375). :func:`update`
  writes a new cost, a changed general row and a changed bound in place, after which two
  other rows are active (minimiser (0.5, −0.5)).
* :func:`infeasible`: min (u − 0.3)² with u ≥ 1 and u ≤ −1 (rows 0 and 1); setting
  ``lo[0], hi[1] = −1, 1`` makes it feasible again, with minimiser 0.3.
* :func:`unbounded`: P singular and z1 free, so the cost −z1 decreases without bound (dual
  infeasible).
"""

from __future__ import annotations

import numpy as np

from pcbf_rt.compiler import QpData


def strictly_convex() -> QpData:
    """The two-variable, three-row QP (module doc)."""
    qp = QpData(np.array([[4.0, 1.0], [1.0, 2.0]]), np.array([[1, 0], [1, 1], [1, 1]], bool))
    qp.q[:] = [-1.0, -6.0]
    qp.A[:] = [[1.0, 0.0], [1.0, 1.0], [-1.0, 1.0]]
    qp.lo[:] = [-np.inf, -1.0, -2.0]
    qp.hi[:] = [0.5, 1.5, np.inf]
    return qp


def update(qp: QpData) -> None:
    """New cost, a changed general row and a changed bound of :func:`strictly_convex`."""
    qp.q[:] = [-8.0, 1.0]
    qp.A[2, :] = [-2.0, 1.0]
    qp.lo[2] = -1.5


def infeasible() -> QpData:
    """min (u − 0.3)² subject to u ≥ 1 and u ≤ −1 (module doc)."""
    qp = QpData(2.0 * np.eye(1), np.ones((2, 1), bool))
    qp.q[:] = [-0.6]
    qp.A[:] = [[1.0], [1.0]]
    qp.lo[:] = [1.0, -np.inf]
    qp.hi[:] = [np.inf, -1.0]
    return qp


def unbounded() -> QpData:
    """min z0² − z1 subject to −1 ≤ z0 ≤ 1: unbounded below in z1."""
    qp = QpData(np.diag([2.0, 0.0]), np.array([[1, 0]], bool))
    qp.q[:] = [0.0, -1.0]
    qp.A[:] = [[1.0, 0.0]]
    qp.lo[:], qp.hi[:] = -1.0, 1.0
    return qp
