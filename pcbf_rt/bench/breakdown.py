"""Where one filter call's time goes: an instrumented replica of ``SafetyFilter.__call__``.

:func:`instrumented_call` performs the same operations in the same order as
:meth:`pcbf_rt.filter.SafetyFilter.__call__` on the filter's own objects, with a
``time.perf_counter_ns`` stamp between the parts:

==================  =====================================================  ============
segment             what                                                    group
==================  =====================================================  ============
``checks``          t, x and u_ref validation and copies                    bookkeeping
``ctx_load``        ``StepContext.load`` (x, k as arrays and float lists)   model
``f_g``             f(x) and g(x) with their shape/finiteness checks        model
``fill:<block>``    each row block's ``fill`` (piece/ρ/LMI values + rows)   rows
``fill:check``      the finiteness check of A, lo, hi after the blocks      rows
``set_reference``   q = −2W·u_ref                                           rows
``solver``          the backend's update + solve (``Backend._solve``)       solver
``verify``          finiteness and row check of the answer                  bookkeeping
``refine``          refinement cuts (LMI blocks); their re-solves count     bookkeeping
                    under ``solver`` and ``verify``
``fallback``        relaxation / hold on a failed step                      solver
``report``          per-block diagnostics (LMI eigenvalues)                 bookkeeping
``advance_k``       retraction and sample-exact guard                       bookkeeping
``record``          the ``StepRecord`` and the state update                 bookkeeping
==================  =====================================================  ============

The replica is checked against the real call: a replay driven by it must return the same u
at every step as a replay of plain calls (``matches_call`` in the result). It reads private
attributes of the filter; if ``SafetyFilter.__call__`` changes, this module must follow.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from pcbf_rt.backends.base import QpStatus
from pcbf_rt.constraints._checks import all_finite
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.record import StepRecord, StepStatus

GROUPS = {"ctx_load": "model", "f_g": "model", "set_reference": "rows", "solver": "solver",
          "fallback": "solver"}
"""Segment → group (``fill:*`` are rows; everything else is bookkeeping)."""


def group_of(segment: str) -> str:
    """The group (model, rows, solver, bookkeeping) of a segment."""
    if segment.startswith("fill:"):
        return "rows"
    return GROUPS.get(segment, "bookkeeping")


def instrumented_call(flt: SafetyFilter, x: FloatArray, u_ref: FloatArray, t: float,
                      seg: dict[str, int]) -> FloatArray:
    """One filter step exactly as ``SafetyFilter.__call__``, adding ns per segment to ``seg``.

    Args:
        flt: The filter (its state advances as with a plain call).
        x: State, shape (n,).
        u_ref: Reference input, shape (m,).
        t: Time [s].
        seg: Accumulator, segment name → nanoseconds (added to).

    Returns:
        The safe input u, shape (m,).
    """
    pc = time.perf_counter_ns
    t0 = pc()
    ctx, problem = flt._ctx, flt.problem
    tf = float(t)
    if not math.isfinite(tf) or tf < flt._t_last:
        raise ValueError(f"bad time {t}")
    flt._vector(x, flt.layout.n_x, "x", flt._x)
    flt._vector(u_ref, flt.layout.n_u, "u_ref", flt._uref)
    t1 = pc()
    ctx.load(flt._x, flt._k, tf)
    t2 = pc()
    ctx.fx[:] = problem.drift(ctx.x)
    ctx.gx[:] = problem.input_matrix(ctx.x)
    t3 = pc()
    seg["checks"] = seg.get("checks", 0) + (t1 - t0)
    seg["ctx_load"] = seg.get("ctx_load", 0) + (t2 - t1)
    seg["f_g"] = seg.get("f_g", 0) + (t3 - t2)
    qp = flt.qp
    for block in qp.blocks:
        tb = pc()
        block.fill(ctx)
        key = "fill:" + block.name
        seg[key] = seg.get(key, 0) + (pc() - tb)
    t4 = pc()
    if (not math.isfinite(float(np.vdot(qp.A, qp.A)))
            or math.isnan(float(qp.lo.sum())) or math.isnan(float(qp.hi.sum()))):
        qp._name_bad_rows()
    t5 = pc()
    qp.set_reference(flt._uref)
    t6 = pc()
    seg["fill:check"] = seg.get("fill:check", 0) + (t5 - t4)
    seg["set_reference"] = seg.get("set_reference", 0) + (t6 - t5)

    backend = flt.backend
    s0 = time.perf_counter()
    qp_status = _timed_solve(backend, seg)
    iterations = backend.iterations
    solves = 1
    if qp_status is QpStatus.SOLVED and flt._refining:
        np.copyto(ctx.z, backend.z)
        for _ in range(flt.max_refine_rounds):
            tr = pc()
            changed = False
            for block in flt._refining:
                changed = block.refine(ctx) or changed
            seg["refine"] = seg.get("refine", 0) + (pc() - tr)
            if not changed:
                break
            qp_status = _timed_solve(backend, seg)
            iterations += backend.iterations
            solves += 1
            if qp_status is not QpStatus.SOLVED:
                break
            np.copyto(ctx.z, backend.z)
    error = backend.error
    slack = 0.0
    missed = qp_status is QpStatus.MAX_ITER or qp_status is QpStatus.TIME_LIMIT
    if qp_status is QpStatus.SOLVED:
        z = backend.z
        status = StepStatus.OPTIMAL
    else:
        tf0 = pc()
        z, slack, extra, status = flt.fallback.solve(tf, qp_status, error)
        seg["fallback"] = seg.get("fallback", 0) + (pc() - tf0)
        iterations += extra
        solves += 1
    solve_time = time.perf_counter() - s0
    missed = missed or solve_time > flt.deadline

    t7 = pc()
    m = flt.layout.n_u
    if flt._reporting:
        np.copyto(ctx.z, z)
        for block, view in zip(flt._reporting, flt._report_views, strict=True):
            block.report(view)
    t8 = pc()
    kdot = z[m:]
    scale = flt._advance_k(kdot, tf)
    t9 = pc()
    record = StepRecord(
        t=tf, u=z[:m].copy(), kdot=kdot * scale, k=ctx.k.copy(), k_next=flt._k_next.copy(),
        status=status, qp_status=qp_status, h=float(flt.barrier.values.min()),
        pieces=flt.barrier.values.copy(), imposed=flt.barrier.imposed.copy(),
        rho=flt.rho_rows.values.copy(), slack=slack, iterations=iterations, solves=solves,
        solve_time=solve_time, guard_scale=scale, error=error, deadline_missed=missed,
        reports=flt._reports.copy())
    flt._k[:] = flt._k_next
    flt._t_last = tf
    flt.last = record
    t10 = pc()
    seg["report"] = seg.get("report", 0) + (t8 - t7)
    seg["advance_k"] = seg.get("advance_k", 0) + (t9 - t8)
    seg["record"] = seg.get("record", 0) + (t10 - t9)
    return record.u


def _timed_solve(backend: object, seg: dict[str, int]) -> QpStatus:
    """``Backend.solve`` split into the solver's update + solve and the verification."""
    from pcbf_rt.backends.base import Backend

    assert isinstance(backend, Backend)
    pc = time.perf_counter_ns
    t0 = pc()
    try:
        status = backend._solve()
    except Exception as exc:  # as Backend.solve: a solver exception becomes ERROR
        backend.error = f"{type(exc).__name__}: {exc}"
        status = QpStatus.ERROR
    else:
        backend.error = ""
    t1 = pc()
    if status is QpStatus.SOLVED:
        if not all_finite(backend.z):
            backend.error = "solver returned a non-finite solution"
            status = QpStatus.ERROR
        elif backend.options.verify_tol > 0:
            status = backend._verify()
    if status is not QpStatus.SOLVED:
        if not backend.error:
            backend.error = f"{backend.name} returned status {status.value}"
        backend.reset_warm_start()
    t2 = pc()
    seg["solver"] = seg.get("solver", 0) + (t1 - t0)
    seg["verify"] = seg.get("verify", 0) + (t2 - t1)
    return status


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
    """A step function driving ``flt`` through the replica, recording per-call segments.

    Args:
        flt: The filter.

    Returns:
        (step, samples): ``step(x, u_ref, t)`` behaves like ``flt(x, u_ref, t)``; after each
        call, ``samples[segment]`` gains that call's nanoseconds in the segment (0 when the
        segment did not run), and ``samples["total"]`` the whole instrumented call.
    """
    samples: dict[str, list[int]] = {"total": []}
    count = [0]

    def step(x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        seg: dict[str, int] = {}
        t0 = time.perf_counter_ns()
        u = instrumented_call(flt, x, u_ref, t, seg)
        samples["total"].append(time.perf_counter_ns() - t0)
        for key, ns in seg.items():
            col = samples.setdefault(key, [0] * count[0])
            col.append(ns)
        count[0] += 1
        for col in samples.values():
            if len(col) < count[0]:
                col.append(0)
        return u

    return step, samples
