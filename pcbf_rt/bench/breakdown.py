"""Where one filter call's time goes: the filter's own phase stamps, collected per call.

:func:`segment_samples` drives the real :meth:`pcbf_rt.filter.SafetyFilter.__call__` with
:meth:`~pcbf_rt.filter.SafetyFilter.record_phases` on, so the breakdown times the code users
run (no replica to keep in step). The phases (:data:`pcbf_rt.filter.PHASES`) and their groups:

============  ===========================================================  ============
segment       what                                                          group
============  ===========================================================  ============
``checks``    t, x and u_ref validation and copies                          bookkeeping
``dynamics``  f(x) and g(x) (only when a row block reads them)              model
``rows``      every block's fill: pieces, ρ, R(k) and their rows (fused     rows
              for the adaptive cruise), the finiteness check, q
``solver``    update + solve, verification of the answer, refinement        solver
              rounds and their re-solves, fallback on a failed step
``guard``     blocks' reports, the retraction and the sample-exact guard    model
              (ρ or λ_min(R) at the candidate k⁺)
``record``    the ``StepRecord`` and the state update                       bookkeeping
============  ===========================================================  ============

Each stamp costs one ``perf_counter_ns`` call and a list append (``timer_overhead_ns``); a
replay with stamps is checked to return the same u as a plain replay (``matches_call``).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter import PHASES, SafetyFilter

GROUPS = {"checks": "bookkeeping", "dynamics": "model", "rows": "rows", "solver": "solver",
          "guard": "model", "record": "bookkeeping"}
"""Segment → group (model, rows, solver, bookkeeping)."""


def group_of(segment: str) -> str:
    """The group (model, rows, solver, bookkeeping) of a segment."""
    return GROUPS.get(segment, "bookkeeping")


def timer_overhead_ns(samples: int = 20_000) -> float:
    """Median cost of one ``perf_counter_ns`` stamp on this machine [ns]."""
    pc = time.perf_counter_ns
    diffs = np.empty(samples)
    for i in range(samples):
        a = pc()
        diffs[i] = pc() - a
    return float(np.median(diffs))


StepFn = Callable[[FloatArray, FloatArray, float], FloatArray]


def segment_samples(flt: SafetyFilter) -> tuple[StepFn, dict[str, list[int]]]:
    """A step function calling ``flt`` with phase stamps on, recording per-call segments.

    Args:
        flt: The filter.

    Returns:
        (step, samples): ``step(x, u_ref, t)`` is ``flt(x, u_ref, t)``; after each call,
        ``samples[phase]`` gains that call's nanoseconds in each phase of
        :data:`~pcbf_rt.filter.PHASES`, and ``samples["total"]`` first stamp to last.
    """
    samples: dict[str, list[int]] = {"total": [], **{p: [] for p in PHASES}}
    marks: list[int] = []
    flt.record_phases(marks)
    cols = [samples[p] for p in PHASES]
    total = samples["total"]

    def step(x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        marks.clear()
        u = flt(x, u_ref, t)
        for i, col in enumerate(cols):
            col.append(marks[i + 1] - marks[i])
        total.append(marks[-1] - marks[0])
        return u

    return step, samples
