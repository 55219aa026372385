"""Synthetic problems that grow along one axis, written with the public symbolic API only.

Every problem is a single integrator ẋ = u with a box |u_i| ≤ 1, driven open loop by
u_ref(t) = 1.2 (cos(ω_i t + φ_i))_i (ω_i, φ_i fixed), so the barrier rows keep switching
between active and inactive:

* :func:`pieces_problem` (N barrier pieces, N = 1 … 256): x ∈ R², the anchor k ∈ R², and the
  regular N-gon leash h_j = r − n_jᵀ(x − k) (all imposed), the anchor kept in a box by four
  ρ rows. n_z = 4, rows = 2 + N + 4.
* :func:`params_problem` (parameter dimension n_k = 2 … 64): x ∈ R², k ∈ R^{n_k} read as n_k/2
  anchor points whose mean c(k) is the centre of an octagon leash h_j = r − n_jᵀ(x − c(k)),
  every k_i in a box (2·n_k ρ rows). n_z = 2 + n_k, rows = 10 + 2n_k.
* :func:`lmi_problem` (LMI size r = 2 … 10): x ∈ R^r, k = (b, P) with P ∈ S^r
  (``Model.param_symmetric``), h = b − ½xᵀPx, and two r×r LMIs P − 2b·I ⪰ 0 (the ellipse
  inside the unit ball) and p_max·I − P ⪰ 0, as eigen-cut rows with their refinement rows.

The linear pieces are exact under zero-order hold; the quadratic h is made sample-exact by the
library's one-step check (docs/sampled.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.symbolic import Model

RADIUS = 1.0
BOX = 2.0
P_MAX = 10.0


@dataclass(frozen=True)
class Synthetic:
    """A synthetic closed loop.

    Attributes:
        axis: ``"pieces"``, ``"params"`` or ``"lmi"``.
        size: The size along the axis.
        problem: The symbolic model.
        n_x: State dimension.
        u_ref: u_ref(t) → shape (n_x,).
        dt: Control period [s].
    """

    axis: str
    size: int
    problem: Any
    n_x: int
    u_ref: Callable[[float], FloatArray]
    dt: float = 0.01


def _reference(n: int) -> Callable[[float], FloatArray]:
    omega = 0.6 + 0.37 * np.arange(n)
    phase = 1.3 * np.arange(n)

    def u_ref(t: float) -> FloatArray:
        return 1.2 * np.cos(omega * t + phase)

    return u_ref


def _integrator(name: str, n: int) -> tuple[Model, ca.SX]:
    m = Model(name, mu=0.5, alpha=2.0, alpha_rho=1.0)
    x = m.state(*[f"x{i}" for i in range(n)])
    u = m.input(*[f"u{i}" for i in range(n)], lo=-1.0, hi=1.0)
    m.dynamics(u)
    return m, x


def _box(m: Model, k: ca.SX) -> None:
    for i in range(k.numel()):
        m.rho(f"k{i}_lo", BOX + k[i])
        m.rho(f"k{i}_hi", BOX - k[i])


def _leashes(m: Model, x: ca.SX, centre: ca.SX, n: int) -> None:
    for j in range(n):
        theta = 2.0 * math.pi * j / n
        nj = ca.DM([math.cos(theta), math.sin(theta)])
        m.barrier(f"h{j}", RADIUS - ca.dot(nj, x - centre))


def pieces_problem(n_pieces: int) -> Synthetic:
    """The N-gon leash with N = ``n_pieces`` barrier pieces (module doc)."""
    m, x = _integrator(f"pieces{n_pieces}", 2)
    k = m.param("k0", "k1")
    _leashes(m, x, k, n_pieces)
    _box(m, k)
    return Synthetic("pieces", n_pieces, m, 2, _reference(2))


def params_problem(n_k: int) -> Synthetic:
    """The octagon leash centred at the mean of n_k/2 anchor points (module doc)."""
    if n_k < 2 or n_k % 2:
        raise ValueError(f"n_k must be even and ≥ 2, got {n_k}")
    m, x = _integrator(f"params{n_k}", 2)
    k = m.param(*[f"k{i}" for i in range(n_k)])
    centre = ca.vertcat(ca.sum1(k[0::2]), ca.sum1(k[1::2])) / (n_k // 2)
    _leashes(m, x, centre, 8)
    _box(m, k)
    return Synthetic("params", n_k, m, 2, _reference(2))


def lmi_problem(r: int) -> Synthetic:
    """The ellipse h = b − ½xᵀPx on R^r, LMIs P − 2b·I ⪰ 0 and p_max·I − P ⪰ 0 (module doc)."""
    m, x = _integrator(f"lmi{r}", r)
    m.mu, m.alpha = 0.2, 5.0
    m.alpha_fn = lambda y: 5.0 * y
    b = m.param("b", init=0.01)
    P = m.param_symmetric("P", r, init=np.eye(r))
    m.barrier("h", b - 0.5 * ca.mtimes(ca.mtimes(x.T, P), x))
    eye = ca.DM.eye(r)
    m.lmi("inside_ball", P - 2.0 * b * eye, gamma=5.0)
    m.lmi("bounded", P_MAX * eye - P, gamma=5.0)
    return Synthetic("lmi", r, m, r, _reference(r))


AXES: dict[str, Callable[[int], Synthetic]] = {
    "pieces": pieces_problem, "params": params_problem, "lmi": lmi_problem}
"""Problem generator per axis."""
SIZES = {"pieces": (1, 2, 4, 8, 16, 32, 64, 128, 256), "params": (2, 4, 8, 16, 32, 64),
         "lmi": (2, 3, 4, 5, 6, 8, 10)}
"""The sizes swept per axis."""
