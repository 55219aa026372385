"""The derivative functions of a symbolic model (pcbf_rt/symbolic/diffcheck.py).

They must be the rows' derivatives in the right coordinates: ∂/∂k in the tangent coordinates
of the parameter space (for S¹ stored as a unit vector, d/dθ of h(x, k) along k̇ = θ̇), and
∂/∂t, ∂/∂w of time- and measurement-dependent values. Compared with derivatives written by
hand to 1e-12 (CasADi evaluates the same arithmetic in another order).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from test_symbolic_spaces import S1

from pcbf_rt import Model
from pcbf_rt.symbolic.diffcheck import derivative_functions
from pcbf_rt.symbolic.spaces import ParamBlock


def _model() -> Model:
    m = Model("mixed", mu=1.0, alpha=1.0)
    x = m.state("x", "y")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    q = m.param_block(ParamBlock(("qc", "qs"), ca.SX.sym("q", 2), np.array([1.0, 0.0]), S1))
    r = m.param("r", init=1.0)
    c = m.measured("c", rate=(-1.0, 1.0))
    m.dynamics(u)
    m.barrier("leash", r[0] ** 2 - ca.sumsqr(x - 2.0 * q))
    m.barrier("wall", c + ca.sin(m.t) - x[0])
    m.rho("r_pos", r[0] - 0.5 * m.t)
    m.lmi("L", ca.vertcat(ca.horzcat(r[0], q[1]), ca.horzcat(q[1], 2.0)))
    return m


def test_names_and_dimensions() -> None:
    fns = derivative_functions(_model())
    assert fns.names == ("leash", "wall", "r_pos", "L[0,0]", "L[1,0]", "L[0,1]", "L[1,1]")
    assert fns.n_kd == 2  # θ of S¹, then r


def test_derivatives_match_hand_derivatives_in_tangent_coordinates() -> None:
    fns = derivative_functions(_model())
    x, k, t, w = np.array([0.3, 1.1]), np.array([0.6, 0.8, 1.2]), 0.7, np.array([0.4])
    q, r = k[:2], k[2]
    d = x - 2.0 * q
    dq = np.array([-q[1], q[0]])  # dq/dθ
    values = np.array(fns.values(x, k, t, w)).reshape(-1)
    assert np.abs(values - [r**2 - d @ d, w[0] + np.sin(t) - x[0], r - 0.5 * t,
                            r, q[1], q[1], 2.0]).max() <= 1e-12
    dx, dk, dt, dw = (np.array(v) for v in fns.derivatives(x, k, t, w))
    assert np.abs(dx[0] - (-2.0 * d)).max() <= 1e-12 and dx[1].tolist() == [-1.0, 0.0]
    assert np.abs(dk[0] - [4.0 * d @ dq, 2.0 * r]).max() <= 1e-12
    assert np.abs(dk[2] - [0.0, 1.0]).max() <= 1e-12
    assert np.abs(dk[4] - [dq[1], 0.0]).max() <= 1e-12  # L[1,0] = q_s: d q_s/dθ = q_c
    assert np.abs(dt.reshape(-1) - [0.0, np.cos(t), -0.5, 0, 0, 0, 0]).max() <= 1e-12
    assert dw.reshape(-1).tolist() == [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def test_the_retraction_is_the_spaces() -> None:
    fns = derivative_functions(_model())
    k = np.array([1.0, 0.0, 1.0])
    out = np.array(fns.retract(k, [np.pi / 2, 0.25])).reshape(-1)
    assert np.abs(out - [0.0, 1.0, 1.25]).max() <= 1e-15
