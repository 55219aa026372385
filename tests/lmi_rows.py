"""Test helper: an LMI row block compiled alone, its rows after fills and refinement passes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pcbf_rt.constraints.base import Layout, StepContext
from pcbf_rt.constraints.lmi import LmiRows


def rows_after(block: LmiRows, n_kd: int, kdots: list[np.ndarray],
               configure: Callable[[LmiRows], None] | None = None, fills: int = 1) -> list:
    """Bind ``block`` alone (one input), then ``fills`` times: fill, and per k̇ one refine.

    Args:
        block: A fresh block.
        n_kd: Tangent dimension of k.
        kdots: The k̇ of each refinement pass (z = (0, k̇)).
        configure: Called on the bound block before the first fill (e.g. to force a path).
        fills: Steps (the second re-evaluates the kept cuts of the first).

    Returns:
        Per fill (A, lo), then per pass (A, lo, reports, guard margin at k = 0), copies.
    """
    layout = Layout(n_x=1, n_u=1, n_k=n_kd, n_kd=n_kd)
    mask = block.pattern(layout)
    A, lo, hi = np.zeros(mask.shape), np.zeros(block.n_rows), np.zeros(block.n_rows)
    block.bind(A, lo, hi)
    if configure is not None:
        configure(block)
    ctx = StepContext(layout, 0.01)
    ctx.ks = ctx.k.tolist()
    reports = np.zeros(len(block.report_names))
    out: list = []
    for _ in range(fills):
        block.fill(ctx)
        out.append((A.copy(), lo.copy()))
        for kd in kdots:
            ctx.z[:] = np.concatenate([[0.0], kd])
            block.refine(ctx)
            block.report(reports)
            out.append((A.copy(), lo.copy(), reports.copy(), block.guard_margin(ctx.k, 0.0)))
    return out
