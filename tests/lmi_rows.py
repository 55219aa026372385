"""Test helper: an LMI row block compiled alone on given data, its rows after fills and
refinement passes (what the evaluator writes is set here from the data directly)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.lmi import LmiRows, LmiSpec


@dataclass
class DataLmi:
    """An LMI with fixed data (R, ∂R/∂k, ∂R/∂t) — what one step of any LMI looks like."""

    name: str
    R: np.ndarray
    dR: np.ndarray
    dRt: np.ndarray | None = None
    depends_on: tuple[int, ...] | None = None

    @property
    def spec(self) -> LmiSpec:
        deps = tuple(range(self.dR.shape[0])) if self.depends_on is None else self.depends_on
        return LmiSpec(self.name, self.R.shape[0], deps)


def block_of(lmis: Sequence[DataLmi], **kwargs: object) -> LmiRows:
    return LmiRows([c.spec for c in lmis], **kwargs)  # type: ignore[arg-type]


def write_data(block: LmiRows, lmis: Sequence[DataLmi], gamma: float) -> None:
    """vec R, ∂vec R/∂k (C × n_kd) and rhs = −γ vec R − vec ∂R/∂t into the block's data."""
    n_kd = lmis[0].dR.shape[0]
    C = sum(c.R.size for c in lmis)
    Rv, DR = block.data[:C], block.data[C:C * (n_kd + 1)].reshape(C, n_kd)
    rhs = block.data[C * (n_kd + 1):]
    off = 0
    for c in lmis:
        rr = c.R.size
        Rv[off:off + rr] = c.R.reshape(-1)
        DR[off:off + rr] = c.dR.reshape(n_kd, rr).T
        dRt = np.zeros_like(c.R) if c.dRt is None else c.dRt
        rhs[off:off + rr] = -gamma * c.R.reshape(-1) - dRt.reshape(-1)
        off += rr


def bound_block(block: LmiRows, lmis: Sequence[DataLmi], gamma: float, n_kd: int,
                m: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Compile one block alone, write its data and fill it: (pattern, A, lo, hi)."""
    layout = Layout(n_x=1, n_u=m, n_k=n_kd, n_kd=n_kd)
    mask = block.pattern(layout)
    A, lo, hi = np.zeros(mask.shape), np.zeros(block.n_rows), np.zeros(block.n_rows)
    block.bind(A, lo, hi)
    write_data(block, lmis, gamma)
    block.fill()
    return mask, A, lo, hi


def rows_after(block: LmiRows, lmis: Sequence[DataLmi], gamma: float, kdots: list[np.ndarray],
               configure: Callable[[LmiRows], None] | None = None, fills: int = 1) -> list:
    """Bind ``block`` alone (one input), then ``fills`` times: fill, and per k̇ one refine.

    Returns:
        Per fill (A, lo), then per pass (A, lo, reports), copies.
    """
    n_kd = lmis[0].dR.shape[0]
    layout = Layout(n_x=1, n_u=1, n_k=n_kd, n_kd=n_kd)
    mask = block.pattern(layout)
    A, lo, hi = np.zeros(mask.shape), np.zeros(block.n_rows), np.zeros(block.n_rows)
    block.bind(A, lo, hi)
    if configure is not None:
        configure(block)
    reports = np.zeros(len(block.report_names))
    out: list = []
    for _ in range(fills):
        write_data(block, lmis, gamma)
        block.fill()
        out.append((A.copy(), lo.copy()))
        for kd in kdots:
            block.refine(kd)
            block.report(reports, kd)
            out.append((A.copy(), lo.copy(), reports.copy()))
    return out
