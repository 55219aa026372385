"""The shared part of the hand-written sample-exact floors: a warm DAQP model, cuts, guard.

Written out as a careful user would (no library calls, only its constants).

A floor subclass owns its QP buffers (``H``, ``q``, ``A``, ``lo``, ``hi``): its model rows,
then a pool of ``n_pool = ROUNDS × min(n_checked, CUTS_PER_ROUND)`` cut rows as the last rows
(where the library puts them when a model has no extra rows), each unbounded (coefficients 0,
bounds (−∞, ∞)) until a cut is written into it. The subclass writes its rows by hand in
:meth:`SampleExactFloor.fill` with each checked row's lower bound ``lo⁰ + s`` (s its margin),
and gives, at an answer z = (u, k̇), the one-step conditions

    D_j(z) = (φ_j(x̂⁺, k⁺, t + dt) − φ_j)/dt + α(φ_j),   x̂⁺ the RK4 step, k⁺ = k + dt·k̇,

and truncations E_j = (a_j·z − lo⁰_j) − D_j of its checked rows
(:meth:`SampleExactFloor.one_step`), their gradients ∂D_j/∂z derived by hand at the same
point (:meth:`SampleExactFloor.cut`) and its guard margin at k⁺ (:meth:`SampleExactFloor.guard`).
The *cut* of row j at z is the condition linearised there, aimed past it by a fraction of the
miss: the pool row ``a·z' ≥ a·z − D_j + ε + o_j·max(−D_j, 0)``, a = ∂D_j/∂z(z), with
o_j = OVERSHOOT where D_j is not affine in z and o_j = 0 where it is (the cut is then exact, as
the library's, which marks such rows ``RowSpec.affine``), written round-robin (slot = cuts
written this step mod n_pool); once row j has a cut, its own row is lifted (lower bound −∞)
for the rest of the step, its cuts standing for it. The step is the library's rule
(docs/sampled.md) with its constants:

1. fill the rows (which restores the lifted ones); empty the pool (the slots written at the
   last step back to 0, (−∞, ∞));
2. predicted cuts: every row cut in a round of the last step, with a finite D_j, gets its cut
   at the last step's answer (its u and the k̇ kept), evaluated at this step's x, k and t;
3. solve; if that fails under nonzero margins, remove them from the bounds (s = 0) and solve
   again;
4. up to ``ROUNDS`` times: evaluate D at the answer, and if some D_j < −ε, cut each such row
   (in row order) and solve again (with the same retry as in 3); the last answer is kept;
5. the guard: if the smallest ρ_i(k⁺, t + dt) is below −τ, take the largest fraction
   s ∈ {½, ¼, …, 2⁻²⁹, 0} of the k-step that passes (else the best one);
6. carry, from the truncation at the kept answer: every checked row's margin for the next step
   is s_j = max(E_j, 0)·(1 + CUSHION) + ε, and the rows cut in a round of this step get a
   predicted cut at the next;

with ε = 10 × DAQP's primal tolerance and τ = 1e-12 + that tolerance, as the library's DAQP
backend gives them. A step whose solve still fails raises (the harness counts it as failed),
so every step that carries ended optimal, as the library requires. A step without cuts, after
a step without cuts, is one solve, one evaluation of D and E, the guard and the carry; the
gradients are computed only on steps that write cuts (predicted or in a round).
"""

from __future__ import annotations

import math
from operator import mul

import numpy as np

from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter_parts import CUTS_PER_ROUND, SAMPLE_TOL_ROWS
from pcbf_rt.guard import GUARD_TOL, HALVINGS
from pcbf_rt.sampled import CUSHION, OVERSHOOT, ROUNDS

EPS_D = SAMPLE_TOL_ROWS * PRIMAL_TOL
"""ε: the tolerance on a one-step condition D [units of φ per s]."""
TAU = GUARD_TOL + PRIMAL_TOL
"""τ: a guard margin passes if it is ≥ −τ."""
GROW = 1.0 + CUSHION


def pool_size(n_checked: int) -> int:
    """Rows of the cut pool for ``n_checked`` checked rows: ROUNDS × min(n, CUTS_PER_ROUND)."""
    return ROUNDS * min(n_checked, CUTS_PER_ROUND)


class WarmDaqp:
    """One ``daqp.Model`` over the caller's buffers, updated and solved warm each call.

    ``q``, ``A`` and ``lo`` are passed to DAQP at every solve; ``hi`` only at a setup (the
    floors' upper bounds never change).
    """

    def __init__(self, H: FloatArray, q: FloatArray, A: FloatArray, lo: FloatArray,
                 hi: FloatArray) -> None:
        """Keep the buffers (read at every solve) and set the model up cold."""
        self.H, self.q, self.A, self.lo, self.hi = H, q, A, lo, hi
        self.stale = False
        self.new()

    def new(self) -> None:
        """A cold model (pcbf_rt's DAQP settings: 4000 iterations, primal tolerance)."""
        import daqp

        model = daqp.Model()
        model.setup(self.H, self.q, self.A, self.hi, self.lo,
                    np.zeros(self.A.shape[0], dtype=np.int32))
        settings = model.settings
        settings["iter_limit"] = 4000
        settings["primal_tol"] = PRIMAL_TOL
        model.settings = settings
        self.model = model
        self.stale = False

    def attempt(self) -> FloatArray | None:
        """Update from the buffers and solve; the answer z, shape (n_z,), or None on failure.

        A failure drops the warm start: the next call sets the model up again from the
        buffers as they are then. DAQP returns a NaN objective when a bound of a row in its
        working set has become infinite since the last solve (an emptied cut): then it is set
        up again from the current buffers and solved cold.
        """
        if self.stale:
            self.new()
        model = self.model
        model.update(f=self.q, A=self.A, blower=self.lo)  # hi is constant: read at setup
        z, fval, flag, _ = model.solve()
        if fval != fval:
            self.new()
            model = self.model
            z, fval, flag, _ = model.solve()
            if fval != fval:
                flag = 0
        if flag < 1:
            self.stale = True
            return None
        return z

    def solve(self) -> FloatArray:
        """:meth:`attempt`, raising on failure.

        Raises:
            RuntimeError: DAQP did not solve (the harness counts the step as failed).
        """
        z = self.attempt()
        if z is None:
            raise RuntimeError("daqp did not solve")
        return z


class SampleExactFloor:
    """The step loop of a hand-written sample-exact floor (module doc).

    Attributes:
        rows: QP row index of each checked row, in the order of :meth:`one_step`'s lists.
        s: Margin of each checked row [units of φ per s].
        k: The parameter, a list of floats.
        t: Time of the current step [s].
        rounds: Cut rounds (re-solves after cuts) of the last step.
        predicted: Predicted cuts written at the start of the last step.
        n_u: Number of inputs (k̇ is ``z[n_u:]``).
        dt: Control period [s].
    """

    n_u: int
    dt: float

    def __init__(self, k0: list[float], rows: list[int], H: FloatArray, q: FloatArray,
                 A: FloatArray, lo: FloatArray, hi: FloatArray,
                 affine: list[bool] | None = None) -> None:
        """Bind the buffers.

        Args:
            k0: The initial parameter, length n_k.
            rows: QP row index of each checked row.
            H: Cost Hessian, shape (n_z, n_z).
            q: Linear cost, shape (n_z,).
            A: Constraint rows, shape (n_rows, n_z); the last ``pool_size(len(rows))`` rows
                are the cut pool (zero, with bounds (−∞, ∞)).
            lo: Lower bounds, shape (n_rows,).
            hi: Upper bounds, shape (n_rows,).
            affine: Per checked row, whether its D_j is affine in z (its cuts then aim at ε,
                else OVERSHOOT past it); none by default.
        """
        self.k0, self.rows = list(k0), rows
        self.affine = list(affine) if affine is not None else [False] * len(rows)
        if len(self.affine) != len(rows):
            raise ValueError("affine: one flag per checked row")
        self._over = [0.0 if a else OVERSHOOT for a in self.affine]
        self.qp = WarmDaqp(H, q, A, lo, hi)
        self.lo = lo
        self._A = A
        self._n_pool = pool_size(len(rows))
        self._pool0 = A.shape[0] - self._n_pool
        self._restart()

    def _restart(self) -> None:
        self.k = list(self.k0)
        self.s = [0.0] * len(self.rows)
        self.t = 0.0
        self.xn: tuple[float, ...] = ()
        self.rounds = self.predicted = 0
        p0 = self._pool0
        self._A[p0:] = 0.0
        self.lo[p0:] = -math.inf
        self._used = self._written = 0
        self._sticky: list[int] = []  # rows cut in a round of the last step
        self._z_prev: FloatArray | None = None

    def reset(self) -> None:
        """Back to k0, no margins, no cuts, a cold solver."""
        self._restart()
        self.qp.new()

    # ----------------------------------------------------------- per problem
    def fill(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray | None) -> None:
        """Write this step's model rows (checked rows with ``lo⁰ + s``) and q."""
        raise NotImplementedError

    def one_step(self, z: FloatArray, kd: list[float]) -> tuple[list[float], list[float]]:
        """D and E of every checked row at u = z[:n_u] and k̇ = kd; sets ``xn`` to x̂⁺."""
        raise NotImplementedError

    def cut(self) -> list[list[float]]:
        """∂D_j/∂z of every checked row at the last :meth:`one_step`'s point.

        That is its u and k̇ at this step's x, k and t; each gradient has length n_z.
        """
        raise NotImplementedError

    def guard(self, k_next: list[float]) -> float:
        """The smallest ρ_i at (k_next, t + dt)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ step
    def _write(self, j: int, d: float, a: list[float], z: list[float]) -> None:
        """Put checked row j's cut at z (D_j(z) = d, gradient a) into the pool.

        It aims OVERSHOOT past the linearisation only if D_j is not affine in z. Row j itself
        is lifted (lower bound −∞) for the rest of the step: its cuts stand for it.
        """
        self.lo[self.rows[j]] = -math.inf
        slot = self._written % self._n_pool
        row = self._pool0 + slot
        lo = (sum(map(mul, a, z)) - d + EPS_D + self._over[j] * max(-d, 0.0) if d > -math.inf
              else math.inf)
        self._A[row] = a
        self.lo[row] = lo
        self._written += 1
        self._used = min(self._n_pool, self._written)

    def _begin(self) -> int:
        """Empty the pool and write the predicted cuts; how many."""
        used = self._used
        self._used = self._written = 0
        sticky, z = self._sticky, self._z_prev
        if sticky and z is not None:
            zl = z.tolist()
            D = self.one_step(z, zl[self.n_u:])[0]
            J = self.cut()
            for j in sticky:
                if -math.inf < D[j] < math.inf:
                    self._write(j, D[j], J[j], zl)
        n = self._written  # slots below n were just overwritten whole
        if used > n:
            p0 = self._pool0
            self._A[p0 + n:p0 + used] = 0.0
            self.lo[p0 + n:p0 + used] = -math.inf
        return n

    def _solve(self) -> FloatArray:
        """Solve; after a failure under nonzero margins, drop them and solve again.

        Raises:
            RuntimeError: DAQP did not solve (the harness counts the step as failed).
        """
        z = self.qp.attempt()
        if z is None:
            s, lo, had = self.s, self.lo, False
            for j, row in enumerate(self.rows):
                if s[j] != 0.0:
                    lo[row] = lo[row] - s[j]
                    s[j] = 0.0
                    had = True
            if had:
                z = self.qp.attempt()
            if z is None:
                raise RuntimeError("daqp did not solve")
        return z

    def _advance(self, z: FloatArray, kd: list[float], E: list[float]) -> list[float]:
        """Guard and margins; returns k̇ as kept (scaled if the guard backtracked)."""
        k, dt = self.k, self.dt
        k_next = [a + dt * b for a, b in zip(k, kd, strict=True)]
        first = self.guard(k_next)
        if first < -TAU:
            kd, k_next = self._backtrack(kd, first)
            E = self.one_step(z, kd)[1]
        self.s = [e * GROW + EPS_D if e > 0.0 else EPS_D for e in E]
        self.k = k_next
        return kd

    def _backtrack(self, kd: list[float], first: float) -> tuple[list[float], list[float]]:
        """The largest passing fraction of the k-step, else the one with the best margin."""
        k, dt = self.k, self.dt
        best, best_kd, best_k = first, kd, [a + dt * b for a, b in zip(k, kd, strict=True)]
        scale = 0.5
        for i in range(HALVINGS):
            f = 0.0 if i == HALVINGS - 1 else scale
            cand = [f * b for b in kd]
            kn = [a + dt * b for a, b in zip(k, cand, strict=True)]
            m = self.guard(kn)
            if m >= -TAU:
                return cand, kn
            if m > best:
                best, best_kd, best_k = m, cand, kn
            scale *= 0.5
        return best_kd, best_k

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float,
                 w: FloatArray | None = None) -> FloatArray:
        """One filter step; returns z = (u, k̇) with k̇ as kept."""
        self.t = t
        self.fill(x, u_ref, t, w)
        self.predicted = self._begin() if self._used or self._sticky else 0
        n_u = self.n_u
        z = self._solve()
        kd = z[n_u:].tolist()
        D, E = self.one_step(z, kd)
        cut_rows: list[int] = []
        rounds = 0
        while rounds < ROUNDS and min(D) < -EPS_D:
            J = self.cut()
            zl = z.tolist()
            for j, d in enumerate(D):
                if d < -EPS_D:
                    self._write(j, d, J[j], zl)
                    if j not in cut_rows:
                        cut_rows.append(j)
            rounds += 1
            z = self._solve()
            kd = z[n_u:].tolist()
            D, E = self.one_step(z, kd)
        self.rounds = rounds
        kept = self._advance(z, kd, E)
        if kept is not kd:
            z = z.copy()
            z[n_u:] = kept
        self._sticky = sorted(cut_rows) if cut_rows else []
        self._z_prev = z
        return z

    def predicted_state(self) -> FloatArray:
        """x̂⁺ of the last step (the model's RK4 step under its input)."""
        return np.array(self.xn)
