"""Compile-time checks of symbolic models (pcbf_rt/symbolic/checks.py).

Every inconsistent declaration is refused when the filter compiles it, with a ProblemError
naming the declaration and what it may depend on; the messages are compared in full.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import Model, ProblemError, SafetyFilter
from pcbf_rt.symbolic.checks import affine_dynamics, as_sx

PIECE_DEPS = "allowed: the state x, the parameter k, the time t, the measured inputs w"


def _base(name: str = "m"):
    m = Model(name, mu=1.0, alpha=1.0)
    return m, m.state("x"), m.input("u", lo=-1.0, hi=1.0), m.param("k")


def _piece_uses_u():
    m, x, u, _k = _base()
    m.dynamics(u)
    m.barrier("h", 1 - x[0] + u[0])
    return m


def _rho_uses_x():
    m, x, u, k = _base()
    m.dynamics(u)
    m.barrier("h", 1 - x[0])
    m.rho("r", k[0] - x[0])
    return m


def _lmi_uses_x():
    m, x, u, k = _base()
    m.dynamics(u)
    m.barrier("h", 1 - x[0])
    m.lmi("L", ca.vertcat(ca.horzcat(k, x), ca.horzcat(x, k)))
    return m


def _lmi_not_square():
    m, x, u, k = _base()
    m.dynamics(u)
    m.barrier("h", 1 - x[0])
    m.lmi("L", ca.horzcat(k, k))
    return m


def _not_affine():
    m, x, u, _k = _base()
    m.dynamics(u**2)
    m.barrier("h", 1 - x[0])
    return m


def _dynamics_uses_k():
    m, x, u, k = _base()
    m.dynamics(u + k)
    m.barrier("h", 1 - x[0])
    return m


def _wrong_size():
    m, x, u, _k = _base()
    m.dynamics(ca.vertcat(u, u))
    m.barrier("h", 1 - x[0])
    return m


def _foreign_symbol():
    m, x, u, _k = _base()
    m.dynamics(u)
    m.barrier("h", 1 - x[0] + ca.SX.sym("z"))
    return m


def _vector_piece():
    m, x, u, _k = _base()
    m.dynamics(u)
    m.barrier("h", ca.vertcat(1 - x[0], 2.0))
    return m


def _no_dynamics():
    m, x, _u, _k = _base()
    m.barrier("h", 1 - x[0])
    return m


def _no_piece():
    m, _x, u, _k = _base()
    m.dynamics(u)
    return m


def _no_param():
    m = Model("m")
    x, u = m.state("x"), m.input("u", lo=-1.0, hi=1.0)
    m.dynamics(u)
    m.barrier("h", 1 - x[0])
    return m


def _no_input():
    m = Model("m")
    x = m.state("x")
    m.param("k")
    m.dynamics(0 * x)
    m.barrier("h", 1 - x[0])
    return m


@pytest.mark.parametrize(("build", "message"), [
    (_piece_uses_u, f"barrier piece 'h' depends on the input u (u); {PIECE_DEPS}"),
    (_rho_uses_x, "parameter constraint 'r' depends on the state x (x); allowed: the parameter "
                  "k, the time t, the measured inputs w"),
    (_lmi_uses_x, "LMI 'L' depends on the state x (x); allowed: the parameter k, the time t"),
    (_lmi_not_square, "LMI 'L' must be a square matrix, got 1×2"),
    (_not_affine, "dynamics: ẋ must be affine in u (ẋ = f(x) + g(x)u, paper eq. 1)"),
    (_dynamics_uses_k, "dynamics depends on the parameter k (k); allowed: the state x, the "
                       "input u"),
    (_wrong_size, "dynamics: ẋ must have 1 entries (the state), got 2"),
    (_foreign_symbol, "barrier piece 'h' uses the symbol 'z', which is not a symbol of model "
                      "'m' (declare it with Model.state, input, param or measured)"),
    (_vector_piece, "barrier piece 'h' must be a scalar expression, got shape (2, 1)"),
    (_no_dynamics, "model 'm': set the dynamics with Model.dynamics"),
    (_no_piece, "model 'm': add at least one barrier piece"),
    (_no_param, "model 'm': declare at least one parameter"),
    (_no_input, "model 'm': declare the inputs with Model.input"),
])
def test_bad_declarations_are_refused_naming_them(build, message: str) -> None:
    with pytest.raises(ProblemError) as err:
        SafetyFilter(build(), dt=0.01)
    assert str(err.value) == message


def test_affine_dynamics_splits_f_and_g() -> None:
    m = Model("m")
    x = m.state("p", "v")
    u = m.input("a", lo=-1.0, hi=1.0)
    m.dynamics(ca.vertcat(x[1], -ca.sin(x[0]) + (1 + x[0] ** 2) * u[0]))
    f, g = affine_dynamics(m)
    fg = ca.Function("fg", [m.x], [f, g])
    fv, gv = (np.array(v).reshape(-1) for v in fg([0.5, 2.0]))
    assert fv.tolist() == [2.0, -np.sin(0.5)] and gv.tolist() == [0.0, 1.25]


def test_as_sx_takes_numbers_arrays_and_nested_lists() -> None:
    assert as_sx([]).shape == (0, 1)
    assert as_sx(2.5).shape == (1, 1) and float(ca.DM(as_sx(2.5))) == 2.5
    mat = as_sx([[1.0, 2.0], [3.0, 4.0]])
    assert mat.shape == (2, 2) and np.array(ca.DM(mat)).tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert as_sx(np.array([1.0, 2.0, 3.0])).shape == (3, 1)
    with pytest.raises(ProblemError, match="expected an expression or numbers, got 'x'"):
        as_sx("x")
