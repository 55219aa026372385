"""The symbolic front end (pcbf_rt.symbolic): derived rows against finite differences of the
values alone, and every malformed declaration named."""

from __future__ import annotations

import math
import re
from collections.abc import Callable

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcbf_rt import InputError, Model, ModelError, ProblemError, SafetyFilter

# ---------------------------------------------------------------- derived rows
# Expression trees over the symbols a declaration may use, with smooth operations only (the
# central difference below needs three derivatives); leaves are scaled so values stay O(1).
_UNARY: list[Callable[[ca.SX], ca.SX]] = [ca.sin, ca.cos, ca.tanh, lambda e: e * e,
                                          lambda e: ca.exp(0.3 * e)]
_BINARY: list[Callable[[ca.SX, ca.SX], ca.SX]] = [lambda a, b: a + b, lambda a, b: a - b,
                                                  lambda a, b: a * b]


def _tree(leaves: int) -> st.SearchStrategy:
    """A strategy of functions (list of leaf symbols) → expression."""
    leaf = st.tuples(st.integers(0, leaves - 1), st.floats(-2.0, 2.0)).map(
        lambda p: (lambda syms: p[1] * syms[p[0]]))

    def extend(child: st.SearchStrategy) -> st.SearchStrategy:
        unary = st.tuples(st.sampled_from(_UNARY), child).map(
            lambda p: (lambda syms: p[0](p[1](syms))))
        binary = st.tuples(st.sampled_from(_BINARY), child, child).map(
            lambda p: (lambda syms: p[0](p[1](syms), p[2](syms))))
        return unary | binary

    return st.recursive(leaf, extend, max_leaves=6)


def _model(h_of: Callable, rho_of: Callable, alpha: float, alpha_rho: float) -> Model:
    """ẋ = (x2 + u2·cos x1, sin x1 + u1): a drift and an x-dependent g."""
    m = Model("generated", mu=0.5, alpha=alpha, alpha_rho=alpha_rho)
    x = m.state("x1", "x2")
    u = m.input("u1", "u2", lo=-1.0, hi=1.0)
    k = m.param("k1", "k2", init=(0.1, -0.2))
    m.dynamics(ca.vertcat(x[1] + u[1] * ca.cos(x[0]), ca.sin(x[0]) + u[0]))
    m.barrier("h", h_of([x[0], x[1], k[0], k[1], m.t]))
    m.rho("rho", rho_of([k[0], k[1], m.t]))
    return m


def _value(m: Model, expr: ca.SX) -> ca.Function:
    return ca.Function("v", [m.x, m.k, m.t], [expr])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(h_of=_tree(5), rho_of=_tree(3), alpha=st.floats(0.1, 20.0),
       alpha_rho=st.floats(0.1, 20.0), point=st.lists(st.floats(-1.0, 1.0), min_size=9,
                                                      max_size=9))
def test_default_rows_are_the_time_derivative_of_the_values(h_of, rho_of, alpha, alpha_rho,
                                                            point) -> None:
    """For z = (u, k̇): A·z − lo = d/dε φ(x + ε(f + g u), k + ε k̇, t + ε) + α φ at ε = 0 (eq. 9),
    with the derivative by central differences of the values only (ε = 1e-5; truncation
    O(ε²) ≈ 1e-10 and rounding ≈ 1e-16/ε = 1e-11 for O(1) values: tolerance 1e-6 relative)."""
    m = _model(h_of, rho_of, alpha, alpha_rho)
    x, k, t = np.array(point[:2]), np.array(point[2:4]), 0.5 * (point[4] + 1.0)
    u, kdot = np.array(point[5:7]), np.array(point[7:9])
    flt = SafetyFilter(m, dt=0.01)
    A, lo, _ = flt.rows_at(x, k, t)
    z = np.concatenate([u, kdot])
    xdot = np.asarray(ca.Function("f", [m.x, m.u], [ca.vec(m.xdot)])(x, u)).ravel()
    h = _value(m, m.pieces[0].expr)
    rho = _value(m, m.rhos[0].expr)
    eps = 1e-5

    def along(fn: ca.Function, e: float, with_x: bool) -> float:
        return float(fn(x + e * xdot if with_x else x, k + e * kdot, t + e))

    for row, fn, gamma, with_x in ((0, h, alpha, True), (1, rho, alpha_rho, False)):
        d = (along(fn, eps, with_x) - along(fn, -eps, with_x)) / (2 * eps)
        expected = d + gamma * float(fn(x, k, t))
        got = float(A[row] @ z - lo[row])
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-6), (row, got, expected)


# ---------------------------------------------------------------- bad models
def _base(**drop: bool) -> tuple[Model, ca.SX, ca.SX, ca.SX]:
    m = Model("bad", mu=1.0, alpha=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=1.0)
    return m, x, u, k


def _rho_on_x(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    m.rho("limit", 1.0 - x[0] * k[0])


def _piece_on_u(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0] - u[0])


def _lmi_on_x(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    m.lmi("R", ca.diag(ca.vertcat(k[0], x[0])))


def _dynamics_on_k(m, x, u, k):
    m.dynamics(u + k[0])
    m.barrier("h", k[0] - x[0])


def _stranger(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0] + ca.SX.sym("q"))


def _not_affine(m, x, u, k):
    m.dynamics(u * u)
    m.barrier("h", k[0] - x[0])


def _wrong_dynamics_size(m, x, u, k):
    m.dynamics(ca.vertcat(u, u))
    m.barrier("h", k[0] - x[0])


def _vector_piece(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", ca.vertcat(k[0] - x[0], x[0]))


def _non_square_lmi(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    m.lmi("R", ca.SX.ones(2, 3) * k[0])


def _row_too_long(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    m.row("cap", u=[1.0, 2.0], lo=-1.0)


def _row_unknown_param(m, x, u, k):
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    m.row("cap", kdot={"q": 1.0}, lo=-1.0)


def _no_barrier(m, x, u, k):
    m.dynamics(u)


@pytest.mark.parametrize(("build", "expect"), [
    (_rho_on_x, "parameter constraint 'limit' depends on the state x (x); allowed: the "
                "parameter k, the time t, the measured inputs w"),
    (_piece_on_u, "barrier piece 'h' depends on the input u (u); allowed: the state x"),
    (_lmi_on_x, "LMI 'R' depends on the state x (x); allowed: the parameter k, the time t"),
    (_dynamics_on_k, "dynamics depends on the parameter k (k); allowed: the state x, the "
                     "input u"),
    (_stranger, "barrier piece 'h' uses the symbol 'q', which is not a symbol of model 'bad'"),
    (_not_affine, "dynamics: ẋ must be affine in u"),
    (_wrong_dynamics_size, "dynamics: ẋ must have 1 entries (the state), got 2"),
    (_vector_piece, "barrier piece 'h' must be a scalar expression, got shape (2, 1)"),
    (_non_square_lmi, "LMI 'R' must be a square matrix, got 2×3"),
    (_row_too_long, "cap: u coefficients must have 1 entries, got shape (2, 1)"),
    (_row_unknown_param, "cap: no parameter 'q'; parameters: k"),
    (_no_barrier, "model 'bad': add at least one barrier piece"),
], ids=lambda v: getattr(v, "__name__", None))
def test_a_malformed_model_is_refused_naming_the_declaration(build, expect: str) -> None:
    m, x, u, k = _base()
    build(m, x, u, k)
    with pytest.raises(ProblemError, match=re.escape(expect)):
        SafetyFilter(m, dt=0.01)


@pytest.mark.parametrize(("kwargs", "expect"), [
    ({"bounds": (1.0, 0.0)}, "measured input 'd': bounds (1.0, 0.0) are empty"),
    ({"bounds": (math.nan, 1.0)}, "measured input 'd': bounds (nan, 1.0) are empty"),
    ({"rate": (0.0, math.nan)}, "measured input 'd': rate bounds (0.0, nan) are empty"),
])
def test_bad_measured_bounds_are_refused(kwargs: dict, expect: str) -> None:
    m, *_ = _base()
    with pytest.raises(ProblemError, match=re.escape(expect)):
        m.measured("d", **kwargs)


def _runtime_model() -> Model:
    """Every declaration turns non-finite somewhere: h at x < −1.5, ρ at t > 1.5, R at k > 2."""
    m, x, u, k = _base()
    m.dynamics(u)
    m.barrier("wall", 2.0 - x[0] + 1e-3 * ca.log(x[0] + 1.5))
    m.rho("cap", 3.0 - k[0] + 1e-3 * ca.log(1.5 - m.t))
    m.lmi("ball", ca.diag(ca.vertcat(3.0 - k[0] + 1e-3 * ca.sqrt(2.0 - k[0]), 1.0)))
    return m


@pytest.mark.parametrize(("x", "t", "k", "name"), [
    (-2.0, 0.5, 1.0, "wall"), (0.0, 2.0, 1.0, "cap"), (0.0, 0.5, 2.5, "ball"),
])
def test_a_non_finite_value_at_run_time_names_the_declaration_and_keeps_state(
        x: float, t: float, k: float, name: str) -> None:
    flt = SafetyFilter(_runtime_model(), dt=0.01)
    flt([0.0], [0.0], 0.0)
    last = flt.last
    if name == "ball":  # the bad R is at a parameter the filter starts from
        flt.reset([k])
    k_before = flt.k
    with pytest.raises(ModelError) as err:
        flt([x], [0.0], t)
    assert err.value.constraint == name and str(err.value).startswith(f"{name}: ")
    assert np.array_equal(flt.k, k_before)
    assert flt.last is (None if name == "ball" else last)


def test_wrong_argument_sizes_are_input_errors_naming_the_argument() -> None:
    m, x, u, k = _base()
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    flt = SafetyFilter(m, dt=0.01)
    for args, argument in ((([0.0, 1.0], [0.0], 0.0), "x"), (([0.0], [0.0, 1.0], 0.0), "u_ref"),
                           (([0.0], [0.0], 0.0, [1.0]), "w")):
        with pytest.raises(InputError) as err:
            flt(*args)
        assert err.value.argument == argument
    assert flt.last is None
