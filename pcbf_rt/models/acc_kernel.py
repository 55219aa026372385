"""The adaptive-cruise rows in one pass: a fused fast path for :mod:`pcbf_rt.models.acc`.

:class:`AccKernel` owns no rows of its own. It *fuses* the barrier block (pieces h0, h1, h2),
the ρ block (ρ1, ρ2, ρ3) and the stopping cut (design §2, ``RowBlock.fuses``): each step it
computes exactly what their per-piece ``value`` / ``fill_rows`` methods compute — the same
formulas in the same floating-point order, on Python floats — and writes it into their rows,
values and imposed flags. The per-piece path stays the reference: ``make_problem(...,
fused=False)`` builds the problem without the kernel, and the test suite checks both give
the same rows and trajectories bit for bit. What the kernel saves is interpretive overhead:
about 30 method calls, NumPy scalar arithmetic and a dozen small-array operations per step.
Measured (full benchmark runs, ``benchmarks/results/``): the barrier, ρ and cut rows of the
eq. (14) QP took ≈ 22 µs of a call through the per-piece path (10.5 + 10.2 + 1.1, mean, at
commit cf49879, before the rework); the whole row phase, finiteness check and q included,
is 4.7 µs (p50) with the kernel.

The sample-exact guard of ρ (design §5) is fused too: :meth:`AccKernel.guard_margin`
evaluates ρ1, ρ2, ρ3 (eq. 13) at the candidate parameter on floats.
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear
from pcbf_rt.constraints._checks import first_bad_row
from pcbf_rt.constraints.barrier import MinBarrier
from pcbf_rt.constraints.base import (
    INF,
    BoolArray,
    FloatArray,
    Layout,
    RowBlock,
    StepContext,
    flat_view,
)
from pcbf_rt.constraints.param import ParamRows
from pcbf_rt.errors import ModelError, ProblemError

_NINF = -INF


def _gain(alpha: ClassKFunction) -> float | None:
    """γ of a linear class-K function, None for any other (then it is called)."""
    return alpha.gamma if type(alpha) is Linear else None


class AccKernel(RowBlock):
    """All adaptive-cruise rows of eq. (14) in their sampled-data form, filled in one pass.

    Built by :func:`pcbf_rt.models.acc.make_problem`; the rows are documented there (module
    doc): h̃0 with the chord of −½dt·u², the h1 CBF row (only while h1 is smallest) and floor,
    the exact h2 row, ρ1 with the step-average leader speed and its rounding reserve, ρ2, ρ3,
    and the implied stopping cut.
    """

    fuses = ("barrier", "rho", "stopping_cut")
    uses_dynamics = False

    def __init__(self) -> None:
        self.name = "acc_kernel"
        self.n_rows = 0
        self._barrier: MinBarrier | None = None
        self._rho: ParamRows | None = None

    def pattern(self, layout: Layout) -> BoolArray:
        """No rows of its own."""
        return np.zeros((0, layout.n_z), dtype=bool)

    def attach(self, fused: dict[str, RowBlock]) -> None:
        """Take the fused blocks' row views and write their constant coefficients once.

        Raises:
            ProblemError: If the blocks are not the adaptive-cruise ones (names, order, sizes).
        """
        from pcbf_rt.models.acc import (
            BehindPiece,
            LeaderConstraint,
            LinearParam,
            SpeedPiece,
            StoppingCut,
            StoppingPiece,
        )

        barrier, rho, cut = fused["barrier"], fused["rho"], fused["stopping_cut"]
        kinds = (tuple(type(p) for p in getattr(barrier, "pieces", ())),
                 tuple(type(c) for c in getattr(rho, "constraints", ())), type(cut))
        expected = ((StoppingPiece, SpeedPiece, BehindPiece),
                    (LeaderConstraint, LinearParam, LinearParam), StoppingCut)
        always = all(p.activity_margin == INF for p in getattr(barrier, "pieces", ())[::2])
        if kinds != expected or barrier.A.shape[1] != 3 or not always:
            raise ProblemError("acc_kernel fuses only the adaptive-cruise blocks of "
                               "pcbf_rt.models.acc.make_problem (pieces h0, h1, h2 with h0, h2 "
                               "always imposed; ρ1, ρ2, ρ3; stopping_cut)")
        assert isinstance(barrier, MinBarrier) and isinstance(rho, ParamRows)
        assert isinstance(cut, StoppingCut)
        stopping, speed, _ = barrier.pieces
        assert isinstance(stopping, StoppingPiece) and isinstance(speed, SpeedPiece)
        leader, rho2, rho3 = rho.constraints
        assert isinstance(leader, LeaderConstraint)
        assert isinstance(rho2, LinearParam) and isinstance(rho3, LinearParam)
        self._barrier, self._rho = barrier, rho
        self._stopping = stopping
        self._leader_c = leader
        self._leader = leader.leader.value
        self._u_min, self._u_max = stopping.box.u_min, stopping.box.u_max
        self._h1_margin = speed.activity_margin
        self._alpha, self._g = barrier.alpha, _gain(barrier.alpha)
        self._alpha_r, self._gr = rho.alpha, _gain(rho.alpha)
        # with linear gains every number written is a finite expression of the checked x and
        # of p0, v0, d(t), d(t + dt), whose finiteness fill tests (else the fused blocks fill
        # themselves and raise); a user class-K function might return anything
        self.writes_finite = self._g is not None and self._gr is not None
        self._lin = tuple((c.const, float(c.w[0]), float(c.w[1]))
                          for c in (rho2, rho3))
        self._margins = tuple(c.sampled_margin for c in (rho2, rho3))
        # constant coefficients (the fused blocks' fill_rows write the same numbers)
        A, rA = barrier.A, rho.A
        A[0, 1] = 1.0
        A[1, 0] = A[2, 0] = 1.0
        rA[0, 1] = -1.0
        for i, (_, w0, w1) in enumerate(self._lin, start=1):
            rA[i, 1], rA[i, 2] = w0, w1
        # flat memoryviews of the fused blocks' buffers (cheap item stores)
        self._A, self._lo = flat_view(A), flat_view(barrier.lo)
        self._rA, self._rlo = flat_view(rA), flat_view(rho.lo)
        self._cut, self._cut_lo = cut, flat_view(cut.lo)
        self._values, self._imposed = flat_view(barrier.values), flat_view(barrier.imposed)
        self._imposed[0] = self._imposed[2] = 1.0
        self._rho_values = flat_view(rho.values)
        self._d_next = (math.nan, math.nan)

    def fill(self, ctx: StepContext) -> None:
        """Write every fused row, piece value, imposed flag and ρ value for the step."""
        p, v = ctx.xs
        p0, v0 = ctx.ks
        dt, t = ctx.dt, ctx.t
        A, lo, rA = self._A, self._lo, self._rA  # flat: A[3r + c] is row r, column c
        A[9], A[10] = 0.5 * dt, -1.0  # row 3 (h2): (½dt, −1, 0)
        g, gr = self._g, self._gr
        # pieces (eq. 12) and which are imposed (h1 only within its margin of the minimum)
        h0 = (p0 - p) + 0.5 * (v0 * v0 - v * v)
        h2 = p - p0
        hmin = min(h0, v, h2)
        if not math.isfinite(h0 + v + h2):
            self._fill_generic(ctx)
            return
        h1_on = v <= hmin + self._h1_margin
        # h̃0 row with the chord of −½dt·u² over [u_lo, u_hi]
        u_lo = max(self._u_min, -v / dt)
        a_v = g * v if g is not None else self._alpha(v)
        if h1_on:
            u_lo = max(u_lo, -a_v)
        u_hi = self._u_max
        c = -(v + dt + 0.5 * dt * (u_lo + u_hi))
        y = h0 - 0.5 * v * dt
        lo_h0 = v - 0.5 * dt * u_lo * u_hi - (g * y if g is not None else self._alpha(y))
        A[0] = c
        A[2] = v0
        a_h2 = g * h2 if g is not None else self._alpha(h2)
        # ρ1 with the step-average leader speed and the rounding reserve; ρ2, ρ3 linear
        t_next = t + dt
        d_now, d_next = self._leader(t), self._leader(t_next)
        self._d_next = (t_next, d_next)  # the guard's ρ1(k⁺) is evaluated at t + dt
        rho1 = d_now - (p0 + 0.5 * v0 * v0)
        (c2, w20, w21), (c3, w30, w31) = self._lin
        rho2 = c2 + w20 * p0 + w21 * v0
        rho3 = c3 + w30 * p0 + w31 * v0
        scale = max(abs(d_now), abs(d_next), abs(p0) + 0.5 * v0 * v0)
        step_speed = (d_next - d_now) / dt
        ar = self._alpha_r
        a1 = gr * rho1 if gr is not None else ar(rho1)
        a2 = gr * rho2 if gr is not None else ar(rho2)
        a3 = gr * rho3 if gr is not None else ar(rho3)
        m2, m3 = self._margins
        lo_r1 = -step_speed - a1 + 8.0 * math.ulp(scale) / dt
        rA[2] = -v0
        lo[0] = lo_h0
        lo[1] = -a_v if h1_on else _NINF
        lo[2] = -v / dt
        lo[3] = -v - a_h2
        rlo = self._rlo
        rlo[0] = lo_r1
        rlo[1] = -0.0 - a2 + m2 * dt
        rlo[2] = -0.0 - a3 + m3 * dt
        self._cut_lo[0] = (lo_h0 + lo_r1) / -c if -c > 0.0 else _NINF
        # the fused blocks' state, as their own fill would leave it
        values, rv = self._values, self._rho_values
        values[0], values[1], values[2] = h0, v, h2
        self._imposed[1] = 1.0 if h1_on else 0.0
        rv[0], rv[1], rv[2] = rho1, rho2, rho3
        barrier = self._barrier
        assert barrier is not None
        barrier.h = hmin
        stopping = self._stopping
        stopping.row_u, stopping.row_lo = c, lo_h0
        self._leader_c.row_lo = lo_r1
        if not math.isfinite(rho1 + step_speed + scale):
            self._fill_generic(ctx)

    def _fill_generic(self, ctx: StepContext) -> None:
        """Let the fused blocks fill themselves (non-finite numbers: their checks name them)."""
        barrier, rho = self._barrier, self._rho
        assert barrier is not None and rho is not None
        blocks = (barrier, rho, self._cut)
        for block in blocks:
            block.fill(ctx)
        for block in blocks:  # the compiler relies on writes_finite: check what they wrote
            row = first_bad_row(block.A, block.lo, block.hi)
            if row is not None:
                raise ModelError(block.name, f"row {row} is not finite (coefficients "
                                             f"{block.A[row].tolist()}, bounds "
                                             f"[{block.lo[row]}, {block.hi[row]}])")

    def guard_margin(self, k: FloatArray, t: float) -> float:
        """min(ρ1, ρ2, ρ3) at (k, t) (eq. 13); −inf if any is NaN (the guard then halves)."""
        p0, v0 = k.tolist()
        (c2, w20, w21), (c3, w30, w31) = self._lin
        t_next, d_next = self._d_next
        d = d_next if t == t_next else self._leader(t)
        best = min(d - (p0 + 0.5 * v0 * v0), c2 + w20 * p0 + w21 * v0,
                   c3 + w30 * p0 + w31 * v0)
        return best if best == best else _NINF
