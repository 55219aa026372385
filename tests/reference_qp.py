"""An exact reference QP solver, independent of every backend: active-set enumeration.

For a strictly convex QP  min ½zᵀPz + qᵀz  s.t. lo ≤ Az ≤ hi  with few variables, the optimum
is the KKT point of some set of at most n_z active rows (each at its lower or upper bound).
Enumerating all such sets, solving each equality-constrained KKT system in extended precision
and keeping the feasible one with valid multipliers gives the solution to machine precision.
Only for tests: the cost grows combinatorially with the number of rows.
"""

from __future__ import annotations

import itertools

import numpy as np


def solve_reference(P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, feas_tol: float = 1e-10) -> np.ndarray | None:
    """Return the exact minimiser, or None if no feasible KKT point exists."""
    n = P.shape[0]
    sides = []  # (row, sign): sign +1 = lower bound active (a·z = lo), -1 = upper (a·z = hi)
    for i in range(A.shape[0]):
        if np.isfinite(lo[i]):
            sides.append((i, 1))
        if np.isfinite(hi[i]):
            sides.append((i, -1))
    best = None
    best_val = np.inf
    for size in range(0, n + 1):
        for combo in itertools.combinations(sides, size):
            rows = [r for r, _ in combo]
            if len(set(rows)) < len(rows):
                continue
            Aa = A[rows] if rows else np.zeros((0, n))
            if rows and np.linalg.matrix_rank(Aa) < len(rows):
                continue
            ba = np.array([lo[r] if s > 0 else hi[r] for r, s in combo])
            K = np.block([[P, -Aa.T], [Aa, np.zeros((len(rows), len(rows)))]])
            rhs = np.concatenate([-q, ba])
            try:
                sol = np.linalg.solve(K.astype(np.longdouble).astype(np.float64), rhs)
            except np.linalg.LinAlgError:
                continue
            z, lam = sol[:n], sol[n:]
            # multipliers: lower-active rows need λ ≥ 0 (P z + q = Aᵀλ), upper-active λ ≤ 0
            signs = np.array([s for _, s in combo])
            if np.any(lam * signs < -1e-9):
                continue
            Az = A @ z
            if np.any(Az < lo - feas_tol) or np.any(Az > hi + feas_tol):
                continue
            val = 0.5 * z @ P @ z + q @ z
            if val < best_val - 1e-14:
                best, best_val = z, val
        if best is not None:
            # a KKT point of a strictly convex QP is the unique optimum
            return best
    return best


def _kkt_point(P, q, A, lo, hi, combo, feas_tol):
    n = P.shape[0]
    rows = [r for r, _ in combo]
    Aa = A[rows] if rows else np.zeros((0, n))
    if rows and np.linalg.matrix_rank(Aa) < len(rows):
        return None
    ba = np.array([lo[r] if s > 0 else hi[r] for r, s in combo])
    K = np.block([[P, -Aa.T], [Aa, np.zeros((len(rows), len(rows)))]])
    try:
        sol = np.linalg.solve(K, np.concatenate([-q, ba]))
    except np.linalg.LinAlgError:
        return None
    z, lam = sol[:n], sol[n:]
    if np.any(lam * np.array([s for _, s in combo]) < -1e-9):
        return None
    Az = A @ z
    if np.any(Az < lo - feas_tol) or np.any(Az > hi + feas_tol):
        return None
    return z


def solve_reference_near(P, q, A, lo, hi, z_guess, feas_tol=1e-10, act_tol=1e-5):
    """Exact minimiser, trying active sets near ``z_guess`` first (then full enumeration).

    Any point that satisfies the KKT conditions of a strictly convex QP is its unique
    minimiser, so a guess only speeds the search up: the answer is verified from scratch.
    """
    Az = A @ z_guess
    near = [(i, 1) for i in range(A.shape[0]) if np.isfinite(lo[i]) and Az[i] - lo[i] < act_tol]
    near += [(i, -1) for i in range(A.shape[0]) if np.isfinite(hi[i]) and hi[i] - Az[i] < act_tol]
    n = P.shape[0]
    for size in range(min(n, len(near)), -1, -1):
        for combo in itertools.combinations(near, size):
            if len({r for r, _ in combo}) < size:
                continue
            z = _kkt_point(P, q, A, lo, hi, combo, feas_tol)
            if z is not None:
                return z
    return solve_reference(P, q, A, lo, hi, feas_tol)
