"""Compiling a symbolic model (pcbf_rt/symbolic/program.py): custom retractions, rotations.

A custom retraction must satisfy retract(k, 0) = k and ∂retract/∂ξ(k, 0) = I (checked at k0
when the filter compiles) and is then what moves k: with retract(k, ξ) = k + ξ + ξ² the step
k⁺ = k + ξ + ξ² with ξ = dt·k̇ holds to 1 ulp. A rotation parameter's (cos, sin) pair must be
a unit vector (to 1e-9) wherever the user sets k.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import InputError, Model, ProblemError, SafetyFilter


def _model(retraction=None, so2: bool = False) -> Model:
    m = Model("step", mu=1.0, alpha=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=0.5)
    if so2:
        m.param_so2("q", 0.3)
    m.dynamics(u)
    m.barrier("h", k[0] - x[0])
    if retraction is not None:
        m.retraction(retraction)
    return m


def test_a_custom_retraction_moves_k() -> None:
    flt = SafetyFilter(_model(lambda k, xi: k + xi + xi**2), dt=0.1)
    flt([0.0], [1.0], 0.0)
    r = flt.last
    xi = 0.1 * float(r.kdot[0])
    assert r.kdot[0] > 0.0
    assert abs(float(r.k_next[0]) - (0.5 + xi + xi * xi)) <= np.spacing(0.5)
    assert flt.k.tolist() == r.k_next.tolist()


@pytest.mark.parametrize("retraction", [lambda k, xi: k + 2.0 * xi,
                                        lambda k, xi: k + xi + 1.0,
                                        lambda k, xi: k * ca.exp(xi)])
def test_a_map_that_is_not_a_retraction_is_refused(retraction) -> None:
    with pytest.raises(ProblemError, match=r"^the retraction must satisfy retract\(k, 0\) = k "
                                           r"and ∂retract/∂ξ\(k, 0\) = I \(checked at k0\)$"):
        SafetyFilter(_model(retraction), dt=0.1)


def test_rotation_coordinates_must_be_a_unit_vector() -> None:
    flt = SafetyFilter(_model(so2=True), dt=0.1)
    assert np.abs(flt.k[1:] - [np.cos(0.3), np.sin(0.3)]).max() <= 1e-15
    flt.reset([0.5, 0.0, 1.0])  # a rotation by π/2
    with pytest.raises(InputError, match=r"^k0: \(q_c, q_s\) = \(0\.6, 0\.6\) is not a unit "
                                         r"vector \(a rotation\)$"):
        flt.reset([0.5, 0.6, 0.6])
    assert flt.k.tolist() == [0.5, 0.0, 1.0]  # unchanged by the refused reset
    with pytest.raises(InputError, match="is not a unit vector"):
        SafetyFilter(_model(so2=True), dt=0.1, k0=[0.5, 1.0 + 1e-6, 0.0])
    SafetyFilter(_model(so2=True), dt=0.1, k0=[0.5, 1.0 + 1e-10, 0.0])  # within 1e-9


def test_a_retraction_of_the_wrong_size_is_a_problem_error_naming_the_sizes() -> None:
    """Checked before the derivatives are taken (CasADi's own substitution error otherwise)."""
    m = Model("wrong_retraction", mu=1.0, alpha=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k")
    m.dynamics(u)
    m.barrier("h", 1.0 - (x - k) ** 2)
    m.retraction(lambda k, xi: ca.vertcat(k, k))
    with pytest.raises(ProblemError, match=r"retraction must return 1 coordinates, got 2"):
        SafetyFilter(m, dt=0.1)
