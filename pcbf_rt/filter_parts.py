"""How a :class:`~pcbf_rt.filter.SafetyFilter` is put together, and its rare paths.

:func:`compile_parts` turns a problem into a program (:mod:`pcbf_rt.evaluation`), lays the QP
out (input polytope, the evaluator's smooth rows, the LMI block), allocates the one snapshot
buffer whose head is the evaluator's input vector (x, k, t, w, dt, u_ref, margins, z) and
whose copy becomes each step's record, binds every evaluator output to its buffer, and sets
the backend, the solve loop, the guard and the fallback up. :class:`FilterParts` holds them
and the paths a normal step never takes (naming a non-finite number, an unsafe sample's text,
a reset).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt.backends.base import Backend, SolverOptions
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import INF, FloatArray, Layout, RowBlock, flat_view
from pcbf_rt.constraints.inputs import InputRows
from pcbf_rt.constraints.lmi import LmiRows, LmiSpec
from pcbf_rt.constraints.smooth import SmoothRows
from pcbf_rt.errors import ModelError, ProblemError
from pcbf_rt.evaluation import Evaluator, ModelLayout, Outputs, Program
from pcbf_rt.fallback import Fallback
from pcbf_rt.guard import GUARD_TOL, Guard
from pcbf_rt.native.results import SIZE as RESULTS_SIZE
from pcbf_rt.record import InfeasiblePolicy, RecordSpec
from pcbf_rt.sampled import ROUNDS, CutRows, SampleExact
from pcbf_rt.stepsolve import StepSolver, default_rounds

if TYPE_CHECKING:
    from pcbf_rt.native.engine import NativeStep
    from pcbf_rt.record import StepRecord

CUTS_PER_ROUND = 2
"""Cuts per round the pool keeps for every round (module doc of :func:`pool_rows`)."""


def pool_rows(checked: int) -> int:
    """Rows of the sample-exact cut pool for ``checked`` checked rows.

    ROUNDS × min(checked, CUTS_PER_ROUND) keeps a few cuts from every round; at least one row
    per checked row, so a round that cuts every checked row at once (many hyperplane rows
    tight together) does not overwrite its own cuts. When the pool is full the oldest cut is
    replaced.
    """
    return max(ROUNDS * min(checked, CUTS_PER_ROUND), checked)
SAMPLE_TOL_ROWS = 10.0
"""The sample-exact tolerance ε on D is this many times the backend's row accuracy: a row the
solver may miss by row_tol cannot be made exact by re-solving (docs/sampled.md)."""


def as_program(problem: Any) -> Program:
    """The program of a symbolic model, a callable problem, or an already compiled program."""
    from pcbf_rt.problem import Problem
    from pcbf_rt.symbolic.model import Model
    from pcbf_rt.symbolic.program import compile_model

    if isinstance(problem, Program):
        return problem
    if isinstance(problem, Model):
        return compile_model(problem)
    if isinstance(problem, Problem):
        return problem.compile()
    raise ProblemError(f"expected a pcbf_rt.Model or a pcbf_rt.Problem, got "
                       f"{type(problem).__name__}")


def _snapshot(layout: ModelLayout, n_reports: int) -> RecordSpec:
    o = layout.offsets
    n_p, n_r = len(layout.piece_names), len(layout.rho_names)
    at = layout.n_in
    z = o["z"]
    pieces = slice(at, at + n_p)
    imposed = slice(pieces.stop, pieces.stop + n_p)
    rho = slice(imposed.stop, imposed.stop + n_r)
    k_next = slice(rho.stop, rho.stop + layout.n_k)
    reports = slice(k_next.stop, k_next.stop + n_reports)
    results = slice(reports.stop, reports.stop + RESULTS_SIZE)
    return RecordSpec(o["x"], o["k"], o["w"], o["u_ref"], o["s"],
                      slice(z.start, z.start + layout.n_u), slice(z.start + layout.n_u, z.stop),
                      pieces, imposed, rho, k_next, reports, results, results.stop)


class FilterParts:
    """The parts of a compiled filter (attributes set by :func:`compile_parts`)."""

    layout: ModelLayout
    program: Program
    qp: CompiledQP
    backend: Backend
    fallback: Fallback
    policy: InfeasiblePolicy
    dt: float
    report_names: tuple[str, ...]
    _evaluator: Evaluator
    _lmi: LmiRows | None
    _se: SampleExact | None
    _guard: Guard
    _solver: StepSolver
    _spec: RecordSpec
    _snap: FloatArray
    _big_lmis: list[tuple[int, int]]
    _outputs: Outputs
    _lmi_data: FloatArray
    _qp_initial: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    _eval_rows: Callable[[], None]
    _eval_next: Callable[[], None]
    _stats: FloatArray
    _kdot: FloatArray
    _u_slice: slice
    _pieces: FloatArray
    _reports: FloatArray
    _k: FloatArray
    _k_bytes: memoryview
    _k_next_bytes: memoryview
    _x: FloatArray
    _uref: FloatArray
    _w: FloatArray
    _w_scratch: FloatArray
    _t: FloatArray
    _x_flat: memoryview[float]
    _uref_flat: memoryview[float]
    _n_x: int
    _n_u: int
    _n_w: int
    _scratch_pair: tuple[Evaluator, Outputs]
    _native: NativeStep | None
    _fast: Callable[[Any, Any, float, Any], Any] | None
    safe_tol: float
    deadline: float
    _last: StepRecord | None
    _last_raw: tuple[float, FloatArray, Any, float, str] | None

    @property
    def blocks(self) -> tuple[RowBlock, ...]:
        """The compiled row blocks of this filter, in row order."""
        return self.qp.blocks

    def block(self, name: str) -> RowBlock:
        """The compiled row block called ``name`` (``inputs``, ``model``, ``lmi``, ``rows``).

        Raises:
            KeyError: Naming the allowed block names.
        """
        for b in self.qp.blocks:
            if b.name == name:
                return b
        raise KeyError(f"no block {name!r}; blocks: {', '.join(b.name for b in self.qp.blocks)}")

    @property
    def problem(self) -> object:
        """The problem this filter was compiled from."""
        return self.program.source

    def predicted_state(self) -> FloatArray:
        """x̂⁺: the model's RK4 step from the last call's state under its safe input (a copy).

        The sample-exact check's prediction (:mod:`pcbf_rt.sampled`); the stepper uses it as
        the plant step when no plant is given.
        """
        return self._outputs.x_next.copy()

    def values(self, x: Any, k: Any, t: float, w: Any = None) -> tuple[FloatArray, FloatArray,
                                                                        float]:
        """Piece values, ρ values and the safe-set margin at a point, without stepping.

        Uses a scratch evaluator (the filter's buffers and state are untouched).

        Returns:
            (pieces (n_pieces,), rho (n_rho,), margin): the margin is min(h, ρ_i, λ_min R_l).
        """
        ev, out = self._scratch()
        L = self.layout
        ev.view("x")[:] = np.asarray(x, dtype=np.float64).reshape(L.n_x)
        ev.view("k")[:] = np.asarray(k, dtype=np.float64).reshape(L.n_k)
        ev.view("t")[0] = float(t)
        if L.n_w:
            ev.view("w")[:] = np.asarray(w, dtype=np.float64).reshape(L.n_w)
        ev.view("dt")[0] = self.dt
        ev.rows()
        n_p, n_r = len(L.piece_names), len(L.rho_names)
        margin = float(out.stats[0])
        for _, (_r, data) in self._big_specs(out.lmi):
            margin = min(margin, float(np.linalg.eigvalsh(data)[0]))
        return out.rec[:n_p].copy(), out.rec[2 * n_p:2 * n_p + n_r].copy(), margin

    def rows_at(self, x: Any, k: Any, t: float, w: Any = None, u_ref: Any = None
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The model's rows (pieces, ρ, extra rows) at a point, without stepping.

        Margins are zero (the rows as declared). Uses a scratch evaluator; the filter is
        untouched.

        Returns:
            (A, lo, hi) with shapes (n_rows, n_z), (n_rows,), (n_rows,), extra rows last.
        """
        ev, out = self._scratch()
        L = self.layout
        ev.view("s")[:] = 0.0
        if u_ref is not None:
            ev.view("u_ref")[:] = np.asarray(u_ref, dtype=np.float64).reshape(L.n_u)
        self.values(x, k, t, w)
        return (np.vstack([out.A, out.A2]), np.concatenate([out.lo, out.lo2]),
                np.concatenate([out.hi, out.hi2]))

    def _scratch(self) -> tuple[Evaluator, Outputs]:
        cached = getattr(self, "_scratch_pair", None)
        if cached is None:
            ev = self.program.make_evaluator(np.zeros(self.layout.n_in))
            out = _outputs(self.layout, None)
            ev.bind(out)
            cached = self._scratch_pair = (ev, out)
        return cached

    def _big_specs(self, data: FloatArray) -> list[tuple[int, tuple[int, FloatArray]]]:
        """(index, (r, R)) of each LMI larger than 2×2 in an LMI data buffer."""
        out, off = [], 0
        for i, r in enumerate(self.layout.lmi_sizes):
            if r > 2:
                out.append((i, (r, data[off:off + r * r].reshape(r, r))))
            off += r * r
        return out

    def _big_lam_min(self) -> float:
        """λ_min over the LMIs larger than 2×2 at this step (their R from the evaluator)."""
        best = INF
        for _, (_r, R) in self._big_specs(self._lmi_data):
            best = min(best, float(np.linalg.eigvalsh(R)[0]))
        return best

    def _name_bad(self) -> None:
        """Raise ModelError naming the declaration with a non-finite number, if any."""
        L, out = self.layout, self._outputs
        A, los, his = (np.vstack([out.A, out.A2]), np.concatenate([out.lo, out.lo2]),
                       np.concatenate([out.hi, out.hi2]))
        for i, spec in enumerate(L.rows):
            a, lo, hi = A[i], los[i], his[i]
            if not np.isfinite(a).all() or lo != lo or lo == INF or hi != hi or hi == -INF:
                raise ModelError(spec.owner, f"row not finite (coefficients {a.tolist()}, "
                                             f"bounds [{lo}, {hi}])")
        names = (*L.piece_names, *L.piece_names, *L.rho_names)
        for name, v in zip(names, out.rec.tolist(), strict=True):
            if not math.isfinite(v):
                raise ModelError(name, f"value is not finite ({v})")
        off = 0
        C = sum(r * r for r in L.lmi_sizes)
        for name, r in zip(L.lmi_names, L.lmi_sizes, strict=True):
            parts = (out.lmi[off:off + r * r],
                     out.lmi.reshape(-1)[C:C * (L.n_kd + 1)].reshape(C, -1)[off:off + r * r],
                     out.lmi[C * (L.n_kd + 1) + off:C * (L.n_kd + 1) + off + r * r])
            if not all(np.isfinite(p).all() for p in parts):
                raise ModelError(name, "R, ∂R/∂k or ∂R/∂t is not finite")
            off += r * r
        if not np.isfinite(out.q).all():
            raise ModelError("cost", f"q = −2W·u_ref is not finite ({out.q.tolist()})")

    def _unsafe_text(self, t: float, margin: float) -> str:
        L = self.layout
        n_p, n_r = len(L.piece_names), len(L.rho_names)
        rec = self._outputs.rec.tolist()
        worst = min(zip(rec[:n_p] + rec[2 * n_p:2 * n_p + n_r],
                        L.piece_names + L.rho_names, strict=True))
        return (f"sample at t={t} is outside the safe set: {worst[1]} = {worst[0]:.4g}, "
                f"smallest margin {margin:.4g} < −{self.safe_tol:g} (safe_tol)")

    def _guard_text(self, error: str) -> str:
        text = (f"guard: no k-step keeps the parameter constraints ≥ −{self.guard_tol:.3g} at "
                f"t + dt; kept the step with the largest margin")
        return f"{error}; {text}" if error else text

    @property
    def guard_tol(self) -> float:
        """The guard's tolerance τ = 1e-12 + the backend's row accuracy."""
        return self._guard.tau

    def _reset_parts(self) -> None:
        qp = self.qp
        for block in qp.blocks:
            block.reset()
        for buf, initial in zip((qp.A, qp.lo, qp.hi, qp.q), self._qp_initial, strict=True):
            np.copyto(buf, initial)
        self._snap[:] = 0.0
        self._evaluator.view("dt")[0] = self.dt
        if self._se is not None:
            self._se.reset()
        self.backend.reset()
        self.fallback.reset()


def _outputs(layout: ModelLayout, qp: CompiledQP | None, lmi: LmiRows | None = None,
             spans: tuple[tuple[int, int], tuple[int, int]] | None = None,
             rec: FloatArray | None = None, k_next: FloatArray | None = None) -> Outputs:
    """Evaluator output buffers: views of the QP and record where given, else new arrays."""
    n_p, n_r, n_s = len(layout.piece_names), len(layout.rho_names), layout.n_s
    n_m, n_z = layout.n_main, layout.n_z
    if qp is not None and spans is not None:
        (a, b), (c, d) = spans
        A, lo, hi, q = qp.A[a:b], qp.lo[a:b], qp.hi[a:b], qp.q
        A2, lo2, hi2 = qp.A[c:d], qp.lo[c:d], qp.hi[c:d]
    else:
        A, lo, hi, q = np.zeros((n_m, n_z)), np.zeros(n_m), np.zeros(n_m), np.zeros(n_z)
        A2, lo2, hi2 = np.zeros((n_s - n_m, n_z)), np.zeros(n_s - n_m), np.zeros(n_s - n_m)
    return Outputs(
        A=A, lo=lo, hi=hi, A2=A2, lo2=lo2, hi2=hi2,
        rec=np.zeros(2 * n_p + n_r) if rec is None else rec,
        lmi=lmi.data if lmi is not None else np.zeros(layout.n_lmi_data), q=q,
        stats=np.zeros(2), D=np.zeros(n_s), E=np.zeros(n_s),
        g=np.zeros(n_r + len(layout.lmi_names)),
        k_next=np.zeros(layout.n_k) if k_next is None else k_next,
        R_next=np.zeros(layout.n_big), x_next=np.zeros(layout.n_x), J=np.zeros((n_m, n_z)))


def compile_parts(flt: Any, problem: Any, options: SolverOptions | None, fallback_backend: str,
                  max_rounds: int | None, guard: bool, sample_exact: bool,
                  clock: Callable[[], float]) -> None:
    """Compile ``problem`` into ``flt``'s parts (module doc).

    Raises:
        ProblemError: For an invalid problem or γ·dt > 1.
    """
    program = as_program(problem)
    L = program.layout
    for what, gamma in L.gains:
        if gamma * flt.dt > 1.0:
            raise ProblemError(f"{what} = {gamma:g} with dt = {flt.dt:g}: γ·dt = "
                               f"{gamma * flt.dt:.4g} > 1; the one-step conditions keep "
                               f"φ⁺ ≥ (1 − γ·dt)·φ, which needs dt ≤ {1.0 / gamma:.6g} s")
    flt.program, flt.layout = program, L
    layout = Layout(L.n_x, L.n_u, L.n_k, L.n_kd)
    smooth = SmoothRows(L.rows[:L.n_main])
    extra = SmoothRows(L.rows[L.n_main:], "rows")
    lmi = None
    if L.lmi_names:
        n_refine, tol, predict = L.lmi_options
        lmi = LmiRows([LmiSpec(n, r, d) for n, r, d in
                       zip(L.lmi_names, L.lmi_sizes, L.lmi_depends, strict=True)],
                      n_refine=n_refine, tol=tol, predict=predict)
    checked = [i for i, r in enumerate(L.rows) if r.checked] if sample_exact else []
    cuts = None
    if checked:
        columns = np.any([L.rows[i].pattern for i in checked], axis=0)
        cuts = CutRows(pool_rows(len(checked)), columns,
                       tuple(r.owner for r in L.rows))
    blocks: list[RowBlock] = [InputRows(L.inputs), smooth, *([lmi] if lmi else []),
                              *([cuts] if cuts else []), extra]
    qp = flt.qp = CompiledQP(layout, blocks, L.W, L.mu, L.V)
    flt._lmi = lmi
    flt.report_names = lmi.report_names if lmi is not None else ()
    spec = flt._spec = _snapshot(L, len(flt.report_names))
    snap = flt._snap = np.zeros(spec.size)
    span, span2 = qp.row_of("model"), qp.row_of("rows")
    out = flt._outputs = _outputs(L, qp, lmi, ((span.start, span.stop), (span2.start, span2.stop)),
                                  snap[spec.pieces.start:spec.rho.stop], snap[spec.k_next])
    ev = flt._evaluator = program.make_evaluator(snap[:L.n_in])
    ev.bind(out)
    flt._lmi_data = out.lmi
    calls = getattr(ev, "calls", None)
    flt._eval_rows, flt._eval_next = calls() if calls is not None else (ev.rows, ev.next)
    flt._stats = out.stats
    z = snap[L.offsets["z"]]
    flt.backend.setup(qp, out=z)
    flt._kdot = z[L.n_u:]
    flt._u_slice = spec.u
    flt._pieces = snap[spec.pieces]
    flt._reports = snap[spec.reports]
    flt._k = snap[spec.k]
    flt._k_bytes, flt._k_next_bytes = flt._k.data.cast("B"), snap[spec.k_next].data.cast("B")
    flt._x, flt._uref, flt._w, flt._t = (snap[spec.x], snap[spec.u_ref], snap[spec.w],
                                         snap[L.offsets["t"]])
    flt._x_flat, flt._uref_flat = flat_view(flt._x), flat_view(flt._uref)
    flt._n_x, flt._n_u, flt._n_w = L.n_x, L.n_u, L.n_w
    flt._w_scratch = np.empty(L.n_w)
    flt._big_lmis = [(len(L.rho_names) + i, r) for i, r in enumerate(L.lmi_sizes) if r > 2]
    row_tol = flt.backend.row_tol
    flt._se = (SampleExact(checked, snap[spec.margins], out.lo,
                           out.D, out.E, out.J, z, ev.cut, cuts, SAMPLE_TOL_ROWS * row_tol,
                           [r.affine for r in L.rows])
               if cuts is not None else None)
    flt._guard = Guard(out.g, out.R_next, flt._big_lmis, flt._kdot, flt._eval_next,
                       GUARD_TOL + row_tol, flt.safe_tol)
    flt._guard.enabled = bool(guard)
    inputs = qp.row_of("inputs")
    barrier = [span.start + i for i in smooth.rows_of("piece")]
    rho = [span.start + i for i in smooth.rows_of("rho")]
    flt.fallback = Fallback(qp, flt.policy, fallback_backend, options, np.array(barrier),
                            np.arange(inputs.start, inputs.stop), np.array(rho, dtype=np.intp))
    rounds = default_rounds(lmi, flt._se) if max_rounds is None else int(max_rounds)
    flt._solver = StepSolver(flt.backend, flt.fallback, z, L.n_u, lmi, flt._se,
                             flt._eval_next, rounds, clock)
    flt._qp_initial = (qp.A.copy(), qp.lo.copy(), qp.hi.copy(), qp.q.copy())
