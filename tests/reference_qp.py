"""An exact reference QP solver, independent of every backend: active-set enumeration.

For a strictly convex QP  min ½zᵀPz + qᵀz  s.t. lo ≤ Az ≤ hi  with few variables, the optimum
is the KKT point of some set of at most n_z linearly independent active rows (each at its lower
or upper bound). Every float64 number is a rational, so the KKT system of a candidate set is
solved in exact rational arithmetic (:class:`fractions.Fraction`, Gaussian elimination) and the
KKT conditions — stationarity by construction, primal feasibility lo ≤ Az ≤ hi and the signs
of the multipliers — are checked exactly, with no tolerance. A point passing them is the unique
minimiser; :func:`solve_reference_exact` returns it as fractions, the float functions return it
correctly rounded to float64 (error ≤ ½ ulp per entry), so a tolerance in a test comparing a
backend against it is the backend's alone.

Candidate sets are screened in float64 first, only to order the search: every answer is
verified exactly, and if no screened candidate passes, every set is tried exactly. Only for
tests: the cost grows combinatorially with the number of rows.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from fractions import Fraction

import numpy as np

Side = tuple[int, int]  # (row, sign): +1 = lower bound active (a·z = lo), −1 = upper (a·z = hi)

# A float64 KKT point whose rows miss their bounds by more than this is not worth an exact
# check (screening only: an exact check decides, and a full exact search follows a miss).
_SCREEN_TOL = 1e-7


def _int_row(values: Iterable[float]) -> list[int]:
    """The row scaled by a power of two to integers (exact: a float64 is m·2^e)."""
    ratios = [float(v).as_integer_ratio() for v in values]
    den = max((d for _, d in ratios), default=1)  # every denominator is a power of two
    return [n * (den // d) for n, d in ratios]


def _solve_exact(M: list[list[int]]) -> list[Fraction] | None:
    """x with K x = b for the integer augmented matrix M = [K | b], or None if K is singular.

    Fraction-free (Bareiss) elimination keeps every entry an integer; only the back
    substitution divides.
    """
    n = len(M)
    M = [row[:] for row in M]
    prev = 1
    for col in range(n):
        piv = next((r for r in range(col, n) if M[r][col] != 0), None)
        if piv is None:
            return None
        M[col], M[piv] = M[piv], M[col]
        p = M[col][col]
        for r in range(col + 1, n):
            f = M[r][col]
            M[r] = [(a * p - f * c) // prev for a, c in zip(M[r], M[col], strict=True)]
        prev = p
    x = [Fraction(0)] * n
    for r in range(n - 1, -1, -1):
        s = M[r][n] - sum(M[r][c] * x[c] for c in range(r + 1, n))
        x[r] = Fraction(s) / M[r][r]
    return x


class _ExactQP:
    """The QP's data as exact integers, and the exact KKT check of one active set."""

    def __init__(self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> None:
        self.n = P.shape[0]
        self.m = A.shape[0]
        self.P, self.q, self.A, self.lo, self.hi = P, q, A, lo, hi
        # each row of A with its finite bounds, scaled to integers together
        self.rows = []
        for i in range(self.m):
            bounds = [v for v in (lo[i], hi[i]) if np.isfinite(v)]
            ints = _int_row([*A[i], *bounds])
            it = iter(ints[self.n:])
            lo_i = next(it) if np.isfinite(lo[i]) else None
            hi_i = next(it) if np.isfinite(hi[i]) else None
            self.rows.append((ints[:self.n], lo_i, hi_i))

    def kkt_point(self, combo: Sequence[Side]) -> list[Fraction] | None:
        """The exact minimiser if ``combo`` is its active set, else None."""
        n, na = self.n, len(combo)
        rows = [r for r, _ in combo]
        if len(set(rows)) < na:
            return None
        P, A = self.P, self.A
        M = [_int_row([*P[i], *(-A[r, i] for r in rows), -self.q[i]]) for i in range(n)]
        M += [_int_row([*A[r], *([0.0] * na), self.lo[r] if s > 0 else self.hi[r]])
              for r, s in combo]
        sol = _solve_exact(M)  # singular: dependent active rows
        if sol is None:
            return None
        z, lam = sol[:n], sol[n:]
        # P z + q = Aᵀλ: a lower-active row needs λ ≥ 0, an upper-active one λ ≤ 0
        if any(lm * s < 0 for lm, (_, s) in zip(lam, combo, strict=True)):
            return None
        den = math.lcm(*(v.denominator for v in z))
        num = [v.numerator * (den // v.denominator) for v in z]  # z = num / den, den > 0
        for a, lo, hi in self.rows:
            az = sum(ai * vi for ai, vi in zip(a, num, strict=True))
            if (lo is not None and az < lo * den) or (hi is not None and az > hi * den):
                return None
        return z


def _sides(lo: np.ndarray, hi: np.ndarray) -> list[Side]:
    out: list[Side] = []
    for i in range(len(lo)):
        if np.isfinite(lo[i]):
            out.append((i, 1))
        if np.isfinite(hi[i]):
            out.append((i, -1))
    return out


def _all_sets(sides: list[Side], n: int) -> Iterable[tuple[Side, ...]]:
    for size in range(0, n + 1):
        yield from itertools.combinations(sides, size)


def _float_plausible(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray, combo: Sequence[Side]) -> bool:
    """A cheap float64 pre-check of one active set (screening only, never a verdict)."""
    n = P.shape[0]
    rows = [r for r, _ in combo]
    if len(set(rows)) < len(rows):
        return False
    K = np.zeros((n + len(rows), n + len(rows)))
    K[:n, :n] = P
    if rows:
        K[n:, :n] = A[rows]
        K[:n, n:] = -A[rows].T
    rhs = np.concatenate([-q, [lo[r] if s > 0 else hi[r] for r, s in combo]])
    try:
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        return False
    if not np.isfinite(sol).all():
        return False
    lam = sol[n:]
    scale = 1.0 + float(np.abs(sol).max())
    if np.any(lam * np.array([s for _, s in combo], dtype=float) < -_SCREEN_TOL * scale):
        return False
    Az = A @ sol[:n]
    slack = _SCREEN_TOL * scale
    return not (np.any(Az < lo - slack) or np.any(Az > hi + slack))


def _search(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            order: Iterable[tuple[Side, ...]]) -> list[Fraction] | None:
    exact = _ExactQP(P, q, A, lo, hi)
    sets = list(order)
    for combo in sets:  # screened: most sets are rejected in float64 at once
        if _float_plausible(P, q, A, lo, hi, combo):
            z = exact.kkt_point(combo)
            if z is not None:
                return z
    for combo in _all_sets(_sides(lo, hi), P.shape[0]):  # a screening miss: decide exactly
        z = exact.kkt_point(combo)
        if z is not None:
            return z
    return None


def solve_reference_exact(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                          hi: np.ndarray) -> list[Fraction] | None:
    """The exact minimiser as fractions, or None if the QP is infeasible.

    Args:
        P: Hessian, symmetric positive definite, shape (n, n).
        q: Linear term, shape (n,).
        A: Rows, shape (r, n).
        lo: Lower bounds (−inf: none), shape (r,).
        hi: Upper bounds (+inf: none), shape (r,).
    """
    P, q, A = np.asarray(P, float), np.asarray(q, float), np.asarray(A, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return _search(P, q, A, lo, hi, _all_sets(_sides(lo, hi), P.shape[0]))


def solve_reference(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray) -> np.ndarray | None:
    """The exact minimiser rounded to float64, or None if the QP is infeasible."""
    z = solve_reference_exact(P, q, A, lo, hi)
    return None if z is None else np.array([float(v) for v in z])


def solve_reference_near(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                         hi: np.ndarray, z_guess: np.ndarray,
                         act_tol: float = 1e-5) -> np.ndarray | None:
    """The exact minimiser rounded to float64, trying active sets near ``z_guess`` first.

    Any point that satisfies the KKT conditions of a strictly convex QP is its unique
    minimiser, so the guess only orders the search: the answer is verified exactly, and
    every set is tried if none near the guess passes.
    """
    P, q, A = np.asarray(P, float), np.asarray(q, float), np.asarray(A, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    Az = A @ np.asarray(z_guess, float)
    near = [(i, 1) for i in range(A.shape[0]) if np.isfinite(lo[i]) and Az[i] - lo[i] < act_tol]
    near += [(i, -1) for i in range(A.shape[0]) if np.isfinite(hi[i]) and hi[i] - Az[i] < act_tol]
    n = P.shape[0]
    order = (c for size in range(min(n, len(near)), -1, -1)
             for c in itertools.combinations(near, size))
    z = _search(P, q, A, lo, hi, order)
    return None if z is None else np.array([float(v) for v in z])
