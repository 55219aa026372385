"""Synthetic problems that grow along one axis, built with the library's public API only.

Every problem is a single integrator ẋ = u with a box |u_i| ≤ 1, driven open loop by
u_ref(t) = 1.2 (cos(ω_i t + φ_i))_i (ω_i, φ_i fixed), so the barrier rows keep switching
between active and inactive:

* :func:`pieces_problem` (N barrier pieces, N = 1 … 64): x ∈ R², the anchor k ∈ R², and the
  regular N-gon leash h_j = r − n_jᵀ(x − k) (``SmoothPiece`` each, all imposed), the anchor kept
  in a box by four ``ScalarParamConstraint`` rows. n_z = 4, rows = 2 + N + 4.
* :func:`params_problem` (parameter dimension n_k = 2 … 32): x ∈ R², k ∈ R^{n_k} read as n_k/2
  anchor points whose mean c(k) is the centre of an octagon leash h_j = r − n_jᵀ(x − c(k)),
  every k_i in a box (2·n_k ``ScalarParamConstraint`` rows). n_z = 2 + n_k, rows = 10 + 2n_k.
* :func:`lmi_problem` (LMI size r = 2 … 8): x ∈ R^r, k = (b, P) with P ∈ S^r packed by
  :class:`~pcbf_rt.matrix.MatrixPacking`, h = b − ½xᵀPx (``SmoothPiece``), and two r×r LMIs
  P − 2b·I ⪰ 0 (the ellipse inside the unit ball) and p_max·I − P ⪰ 0, as eigen-cut rows with ten
  refinement rows each (``LmiRows``). n_z = r + 1 + r(r+1)/2, rows = r + 1 + 2(r + 10).

The linear pieces are exact under zero-order hold; the quadratic h gets the sampled-data
margin ½·p_max·r ≥ ½uᵀPu.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pcbf_rt import InputPolytope, Problem, ScalarParamConstraint, SmoothPiece
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi import LmiRows, MatrixConstraint
from pcbf_rt.matrix import MatrixPacking

RADIUS = 1.0
BOX = 2.0
P_MAX = 10.0


@dataclass(frozen=True)
class Synthetic:
    """A synthetic closed loop.

    Attributes:
        axis: ``"pieces"``, ``"params"`` or ``"lmi"``.
        size: The size along the axis.
        problem: The library problem.
        n_x: State dimension.
        u_ref: u_ref(t) → shape (n_x,).
        dt: Control period [s].
    """

    axis: str
    size: int
    problem: Problem
    n_x: int
    u_ref: Callable[[float], FloatArray]
    dt: float = 0.01


def _reference(n: int) -> Callable[[float], FloatArray]:
    omega = 0.6 + 0.37 * np.arange(n)
    phase = 1.3 * np.arange(n)

    def u_ref(t: float) -> FloatArray:
        return 1.2 * np.cos(omega * t + phase)

    return u_ref


def _box_rows(n_k: int) -> list[ScalarParamConstraint]:
    rows = []
    for i in range(n_k):
        for sign, side in ((1.0, "lo"), (-1.0, "hi")):
            w = np.zeros(n_k)
            w[i] = sign

            def value(k: FloatArray, t: float, w: FloatArray = w) -> float:
                return BOX + float(w @ k)

            def grad(k: FloatArray, t: float, w: FloatArray = w) -> FloatArray:
                return w

            rows.append(ScalarParamConstraint(f"k{i}_{side}", value, grad))
    return rows


def _leash(j: int, n: int, M: FloatArray) -> SmoothPiece:
    theta = 2.0 * math.pi * j / n
    nj = np.array([math.cos(theta), math.sin(theta)])
    gk = nj @ M

    def value(x: FloatArray, k: FloatArray, t: float) -> float:
        return RADIUS - float(nj @ (x - M @ k))

    def grad_x(x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        return -nj

    def grad_k(x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        return gk

    return SmoothPiece(f"h{j}", value, grad_x, grad_k)


def _integrator(n: int) -> tuple[Callable[[FloatArray], FloatArray],
                                  Callable[[FloatArray], FloatArray]]:
    zero, eye = np.zeros(n), np.eye(n)
    return (lambda x: zero), (lambda x: eye)


def pieces_problem(n_pieces: int) -> Synthetic:
    """The N-gon leash with N = ``n_pieces`` barrier pieces (module doc)."""
    f, g = _integrator(2)
    M = np.eye(2)
    problem = Problem(f=f, g=g, n_x=2, inputs=InputPolytope.box(-1.0, 1.0, m=2), params=2,
                      barrier=[_leash(j, n_pieces, M) for j in range(n_pieces)],
                      rho=_box_rows(2), mu=0.5, alpha=2.0, alpha_rho=1.0, k0=[0.0, 0.0],
                      name=f"pieces{n_pieces}")
    return Synthetic("pieces", n_pieces, problem, 2, _reference(2))


def params_problem(n_k: int) -> Synthetic:
    """The octagon leash centred at the mean of n_k/2 anchor points (module doc)."""
    if n_k < 2 or n_k % 2:
        raise ValueError(f"n_k must be even and ≥ 2, got {n_k}")
    f, g = _integrator(2)
    M = np.tile(np.eye(2), n_k // 2) / (n_k // 2)
    problem = Problem(f=f, g=g, n_x=2, inputs=InputPolytope.box(-1.0, 1.0, m=2), params=n_k,
                      barrier=[_leash(j, 8, M) for j in range(8)], rho=_box_rows(n_k),
                      mu=0.5, alpha=2.0, alpha_rho=1.0, k0=np.zeros(n_k),
                      name=f"params{n_k}")
    return Synthetic("params", n_k, problem, 2, _reference(2))


class AffineLmi(MatrixConstraint):
    """R(k) = R0 + Σ_l k_l E_l with constant E_l (written in place, no per-call checks)."""

    def __init__(self, name: str, R0: FloatArray, E: FloatArray) -> None:
        self.name = name
        self.size = R0.shape[0]
        self.R0 = R0
        self.E = E
        self._flat = E.reshape(E.shape[0], -1)

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write R(k)."""
        np.matmul(k, self._flat, out=R.reshape(-1))
        R += self.R0

    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """R(k) and its constant derivatives."""
        self.value(k, t, R)
        dR[:] = self.E


def lmi_problem(r: int) -> Synthetic:
    """The ellipse h = b − ½xᵀPx on R^r, LMIs P − 2b·I ⪰ 0 and p_max·I − P ⪰ 0 (module doc)."""
    packing = MatrixPacking().scalar("b").symmetric("P", r)
    n_k = packing.dim
    basis = np.zeros((n_k, r, r))
    basis[1:] = packing.field("P").basis
    half_basis = 0.5 * basis
    E1 = basis.copy()
    E1[0] = -2.0 * np.eye(r)
    lmis = LmiRows([AffineLmi("inside_ball", np.zeros((r, r)), E1),
                    AffineLmi("bounded", P_MAX * np.eye(r), -basis)], 5.0)

    def value(x: FloatArray, k: FloatArray, t: float) -> float:
        return float(k[0] - x @ np.tensordot(k, half_basis, axes=1) @ x)

    def grad_x(x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        return -(np.tensordot(k, basis, axes=1) @ x)

    def grad_k(x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        out = -(half_basis @ x) @ x
        out[0] = 1.0
        return out

    f, g = _integrator(r)
    piece = SmoothPiece("h", value, grad_x, grad_k, sampled_margin=0.5 * P_MAX * r)
    k0 = packing.pack(b=0.01, P=np.eye(r))
    problem = Problem(f=f, g=g, n_x=r, inputs=InputPolytope.box(-1.0, 1.0, m=r),
                      params=n_k, barrier=[piece], blocks=[lmis], mu=0.2, alpha=5.0, k0=k0,
                      name=f"lmi{r}")
    return Synthetic("lmi", r, problem, r, _reference(r))


AXES: dict[str, Callable[[int], Synthetic]] = {
    "pieces": pieces_problem, "params": params_problem, "lmi": lmi_problem}
"""Problem generator per axis."""
SIZES = {"pieces": (1, 2, 4, 8, 16, 32, 64), "params": (2, 4, 8, 16, 32),
         "lmi": (2, 3, 4, 5, 6, 7, 8)}
"""The sizes swept per axis (the issue's ranges)."""
