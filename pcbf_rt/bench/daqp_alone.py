"""DAQP alone: DAQP's update + solve on the QPs of a replay, timed inside C.

The physical limit of a filter step that solves its QPs with DAQP is DAQP's own work on
them. To measure it, the QPs of one whole replay are recorded on the Python engine, which
solves exactly the native engine's QPs (both engines give bit-identical trajectories; the
replay's u is compared with ``pcbf_rt:native``'s): every solve of the scenario's
``pcbf_rt:daqp`` filter is captured just before it runs (H, q, A, lo, hi, and whether the
backend had set DAQP up afresh for it: after a reset, a dropped warm start or a cold retry).
The recorded QPs are then solved again in the same order on a workspace of their own
(:class:`~pcbf_rt.backends.daqp_c.DaqpWorkspace` on private buffers, set up again where the
filter's was, untimed), and each ``daqp_update_ldp`` + ``daqp_solve`` pair is timed with
``clock_gettime`` inside one small C function (``daqp_timer.c``, built and cached like the
native engine's steps), so no Python call overhead enters the figure. A step's figure is the
sum over its solves (refinement and cut rounds solve more than once). The replayed solutions
are compared with the recorded ones (``max_abs_dz``: 0 when the warm sequence repeats).
"""

from __future__ import annotations

import ctypes as C
import hashlib
import time
from importlib import resources
from typing import Any

import numpy as np

from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.bench.scenarios import BenchScenario
from pcbf_rt.constraints.base import FloatArray

PLACEHOLDER = "pcbfbenchprefix_"
Snapshot = tuple[int, bool, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
"""One recorded solve: step index, set up afresh, H, q, A, lo, hi."""


class Timer:
    """The compiled timing functions (``daqp_timer.c``), loaded once per process."""

    _lib: Any = None

    def __init__(self) -> None:
        """Build (or load from the native engine's cache) and bind the timing functions.

        Raises:
            pcbf_rt.native.build.BuildError: No C compiler, or the build failed.
        """
        if Timer._lib is None:
            from pcbf_rt.native.build import build
            from pcbf_rt.native.codegen import Source

            text = (resources.files("pcbf_rt.bench") / "daqp_timer.c").read_text()
            digest = hashlib.sha256(text.encode()).hexdigest()
            prefix = f"pcbf_bench_{digest[:16]}_"
            built = build(Source(text.replace(PLACEHOLDER, prefix), prefix, digest))
            Timer._lib = (built.lib, prefix)
        lib, prefix = Timer._lib
        vp, ip = C.c_void_p, C.POINTER(C.c_int)
        self.timed_solve = getattr(lib, f"{prefix}timed_solve")
        self.timed_solve.restype = C.c_double
        self.timed_solve.argtypes = [vp, vp, C.c_int, vp, vp, vp, ip]
        self.clock_pair = getattr(lib, f"{prefix}clock_pair")
        self.clock_pair.restype = C.c_double
        hot = daqp_c._LIBS[1] if daqp_c._LIBS is not None else None
        if hot is None:
            raise RuntimeError("DAQP's C interface is not available")
        self.update = C.cast(hot.daqp_update_ldp, vp).value
        self.solve = C.cast(hot.daqp_solve, vp).value

    def clock_overhead_ns(self, samples: int = 2000) -> float:
        """Median cost of the two clock readings around a timed solve [ns]."""
        return float(np.median([self.clock_pair() for _ in range(samples)]))


def record(sc: BenchScenario, refs: list[FloatArray] | None, ws: list[FloatArray] | None,
           steps: int) -> tuple[list[Snapshot], list[FloatArray], np.ndarray]:
    """Every DAQP solve of one replay of ``sc``'s ``pcbf_rt:daqp`` filter (module doc).

    Returns:
        The snapshots in solve order, the solution of each, and the replay's u, shape
        (steps, m).
    """
    from pcbf_rt.bench.measure import replay
    from pcbf_rt.bench.methods import make

    method = make("pcbf_rt:daqp", sc)
    flt = method.filter
    assert flt is not None
    be: Any = flt.backend  # a DaqpBackend: its solve and setup are wrapped below
    qp = flt.qp
    snaps: list[Snapshot] = []
    sols: list[FloatArray] = []
    state = {"step": -1, "cold": True}
    new_model, solve_current, step = be._new_model, be._solve_current, method.step

    def new_model_hook(data: Any) -> None:
        state["cold"] = True
        new_model(data)

    def solve_hook() -> int | None:
        snaps.append((int(state["step"]), bool(state["cold"]), qp.P.copy(), qp.q.copy(),
                      qp.A.copy(), qp.lo.copy(), qp.hi.copy()))
        state["cold"] = False
        flag: int | None = solve_current()
        sols.append(be.z.copy())
        return flag

    def step_hook(*args: Any) -> Any:
        state["step"] += 1
        return step(*args)

    be._new_model, be._solve_current = new_model_hook, solve_hook
    method.step = step_hook
    method.reset()
    state.update(step=-1, cold=True)
    lat, us = np.zeros(steps, dtype=np.int64), np.zeros((steps, sc.n_u))
    replay(method, sc, refs, steps, lat, us, ws)
    return snaps, sols, us


def time_solves(snaps: list[Snapshot], sols: list[FloatArray], timer: Timer
                ) -> tuple[np.ndarray, float]:
    """Solve the snapshots again in order, timing each update + solve inside C.

    Returns:
        The time of each solve [ns], and max |z − recorded z| over them.
    """
    H, q, A, lo, hi = (s.copy() for s in snaps[0][2:])
    z = np.zeros(q.size)
    work: daqp_c.DaqpWorkspace | None = None
    out = np.zeros(len(snaps))
    flag = C.c_int(0)
    worst = 0.0
    for i, (_, cold, *data) in enumerate(snaps):
        for buf, val in zip((H, q, A, lo, hi), data, strict=True):
            np.copyto(buf, val)
        if cold or work is None:
            if work is not None:
                work.close()
            work = daqp_c.DaqpWorkspace(H, q, A, hi, lo, z, iter_limit=4000,
                                        primal_tol=PRIMAL_TOL, time_limit=0.0)
        mask = work.update_args[0]
        assert work._work is not None
        out[i] = timer.timed_solve(timer.update, timer.solve, mask, C.addressof(work._work),
                                   C.addressof(work._qp), C.addressof(work.res),
                                   C.byref(flag))
        if work.res.fval != work.res.fval:  # the backend's cold retry, as it does it
            work.close()
            work = daqp_c.DaqpWorkspace(H, q, A, hi, lo, z, iter_limit=4000,
                                        primal_tol=PRIMAL_TOL, time_limit=0.0)
            assert work._work is not None
            out[i] += timer.timed_solve(timer.update, timer.solve, work.update_args[0],
                                        C.addressof(work._work), C.addressof(work._qp),
                                        C.addressof(work.res), C.byref(flag))
        worst = max(worst, float(np.max(np.abs(z - sols[i]))))
    if work is not None:
        work.close()
    return out, worst


def measure_scenario(sc: BenchScenario, refs: list[FloatArray] | None,
                     ws: list[FloatArray] | None, steps: int, native_u: np.ndarray,
                     min_calls: int, budget: float) -> dict[str, Any]:
    """Record one replay's QPs and time DAQP on them (one untimed pass, then timed passes).

    Passes repeat until ``min_calls`` steps are timed or ``budget`` seconds are used (at
    least one).

    Args:
        sc: The scenario.
        refs: u_ref per step (None: feedback).
        ws: Measured inputs per step, if any.
        steps: Steps of the replay.
        native_u: ``pcbf_rt:native``'s u on the same replay, shape (steps, m).
        min_calls: Timed steps wanted.
        budget: Time cap of the passes [s].

    Returns:
        ``per_step_ns`` (every pass, concatenated), ``per_solve_ns`` (the first timed pass),
        solve counts, ``max_abs_dz`` and ``max_abs_du_native``.
    """
    snaps, sols, us = record(sc, refs, ws, steps)
    timer = Timer()
    step_of = np.array([s[0] for s in snaps])
    time_solves(snaps, sols, timer)  # warm-up pass
    per_step: list[np.ndarray] = []
    first: np.ndarray | None = None
    worst = 0.0
    t0 = time.perf_counter()
    while not per_step or (len(per_step) * steps < min_calls
                           and time.perf_counter() - t0 < budget):
        ns, dz = time_solves(snaps, sols, timer)
        worst = max(worst, dz)
        first = ns if first is None else first
        sums = np.zeros(steps)
        np.add.at(sums, step_of, ns)
        per_step.append(sums)
    assert first is not None
    return {"scenario": sc.name, "method": "daqp-alone", "steps": steps,
            "solves": len(snaps), "passes": len(per_step),
            "cold_setups": int(sum(s[1] for s in snaps)),
            "per_step_ns": np.concatenate(per_step).astype(np.int64).tolist(),
            "per_solve_ns": first.astype(np.int64).tolist(),
            "max_abs_dz": worst,
            "max_abs_du_native": float(np.max(np.abs(us - native_u[:len(us)]))),
            "clock_overhead_ns": timer.clock_overhead_ns()}
