"""Parameters on Lie groups (pcbf_rt.symbolic.lie): the exponential-map step stays on the
group to rounding over 10^6 steps, matches the closed-form one-parameter subgroup, and a filter
with a pose parameter keeps it on SE(2) at every sample on both engines."""

from __future__ import annotations

import ctypes
import math
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import InputError, Model, SafetyFilter
from pcbf_rt.native.build import compiler
from pcbf_rt.symbolic.lie import SE2, SO2, inverse_apply, off_group

N_STEPS = 10**6
EPS = np.finfo(float).eps


_DRIVER = r"""
#include <string.h>
int lie_step(const double** arg, double** res, long long int* iw, double* w, int mem);
void lie_walk(double* k, const double* xis, long n, int nk, int nxi) {
    double next[16], w[4096];
    long long int iw[64];
    const double* arg[2];
    double* res[1] = {next};
    for (long i = 0; i < n; ++i) {
        arg[0] = k;
        arg[1] = xis + i * nxi;
        lie_step(arg, res, iw, w, 0);
        memcpy(k, next, (size_t)nk * sizeof(double));
    }
}
"""


def _walk(space, k0: np.ndarray, xis: np.ndarray, tmp: Path) -> tuple[np.ndarray, float]:
    """k_N of k⁺ = retract(k, ξ_i) (i = 1..N) and max_i |c_i² + s_i² − 1| over every iterate.

    The step is CasADi's expression generated as C and iterated by a C loop (10^6 steps take
    well under a second; CasADi's virtual machine takes 16 s); without a C compiler the
    virtual machine runs the same expression graph.
    """
    k, xi, m = ca.SX.sym("k", k0.size), ca.SX.sym("xi", xis.shape[0]), ca.SX.sym("m")
    kn = space.retract(k, xi)
    off = ca.fabs(kn[-2] ** 2 + kn[-1] ** 2 - 1.0)
    step = ca.Function("lie_step", [ca.vertcat(k, m), xi], [ca.vertcat(kn, ca.fmax(m, off))])
    state = np.append(k0, 0.0)
    cc = compiler()
    if cc is None:
        state = np.array(step.mapaccum(xis.shape[1])(state, xis))[:, -1]
    else:
        assert step.sz_w() <= 4096 and step.sz_iw() <= 64 and state.size <= 16
        gen = ca.CodeGenerator("lie_step.c", {"casadi_int": "long long int"})
        gen.add(step)
        gen.generate(f"{tmp}/")
        (tmp / "driver.c").write_text(_DRIVER)
        lib = tmp / "lie_walk.so"
        subprocess.run([cc, "-O2", "-shared", "-fPIC", str(tmp / "lie_step.c"),
                        str(tmp / "driver.c"), "-o", str(lib)], check=True)
        walk = ctypes.CDLL(str(lib)).lie_walk
        data = np.ascontiguousarray(xis.T)  # one ξ after the other
        walk(state.ctypes.data_as(ctypes.c_void_p), data.ctypes.data_as(ctypes.c_void_p),
             ctypes.c_long(xis.shape[1]), ctypes.c_int(state.size), ctypes.c_int(xis.shape[0]))
    return state[:-1], float(state[-1])


def test_a_million_random_se2_steps_stay_on_the_group_to_rounding(tmp_path: Path) -> None:
    """Each step renormalises the rotation, so |c² + s² − 1| stays at a few ulps at every one
    of 10^6 steps (a product of rotations without it drifts by ~1 ulp per step: 1e-10 here)."""
    rng = np.random.default_rng(0)
    xis = rng.normal(scale=[[0.05], [0.05], [0.3]], size=(3, N_STEPS))
    k, worst = _walk(SE2, np.array([0.3, -0.2, 1.0, 0.0]), xis, tmp_path)
    assert np.isfinite(k).all()
    assert worst <= 4 * EPS, worst


def test_constant_twists_follow_the_one_parameter_subgroup(tmp_path: Path) -> None:
    """N steps of ξ equal one step of N·ξ (exp is a homomorphism on a one-parameter
    subgroup): rotation angle to N·ulp, position to N·ulp of its size — not Euler's O(dt)."""
    xi = np.array([0.01, 0.004, 0.003])
    k, worst = _walk(SE2, np.array([0.0, 0.0, 1.0, 0.0]),
                     np.repeat(xi[:, None], N_STEPS, axis=1), tmp_path)
    k_one = np.array(ca.Function("f", [], [SE2.retract(ca.DM([0.0, 0.0, 1.0, 0.0]),
                                                       ca.DM(N_STEPS * xi))])()["o0"]).ravel()
    angle = math.atan2(k[3], k[2])
    want = math.remainder(N_STEPS * xi[2], 2 * math.pi)
    assert abs(angle - want) <= N_STEPS * EPS * 4, (angle, want)
    scale = float(np.hypot(k_one[0], k_one[1])) + 1.0
    assert np.abs(k[:2] - k_one[:2]).max() <= N_STEPS * EPS * 4 * scale
    assert worst <= 4 * EPS, worst


def test_so2_steps_stay_unit_and_add_angles(tmp_path: Path) -> None:
    k, worst = _walk(SO2, np.array([1.0, 0.0]), np.full((1, N_STEPS), 2e-3), tmp_path)
    assert worst <= 4 * EPS, worst
    assert abs(math.atan2(k[1], k[0])
               - math.remainder(N_STEPS * 2e-3, 2 * math.pi)) <= N_STEPS * EPS * 4


def test_the_step_is_the_exponential_map_near_zero_rotation() -> None:
    """The series branch of V(φ) (|φ| < 1e-4) and the closed form agree to rounding on both
    sides of the switch, and the step's derivative at ξ = 0 is (R, 1) exactly."""
    k, xi = ca.SX.sym("k", 4), ca.SX.sym("xi", 3)
    f = ca.Function("f", [k, xi], [SE2.retract(k, xi)])
    k0 = np.array([0.5, 1.0, math.cos(0.7), math.sin(0.7)])
    for phi in (0.99e-4, 1.01e-4):
        got = np.array(f(k0, [0.3, -0.2, phi])).ravel()
        c, s = math.cos(0.7 + phi), math.sin(0.7 + phi)
        a, b = math.sin(phi) / phi, 2 * math.sin(phi / 2) ** 2 / phi
        dx, dy = a * 0.3 + b * 0.2, b * 0.3 - a * 0.2
        R = np.array([[k0[2], -k0[3]], [k0[3], k0[2]]])
        want = np.concatenate([k0[:2] + R @ [dx, dy], [c, s]])
        assert np.abs(got - want).max() <= 8 * EPS, (phi, got - want)
    J = np.array(ca.Function("J", [k, xi], [ca.jacobian(SE2.retract(k, xi), xi)])(k0, 0))
    want = np.zeros((4, 3))
    want[:2, :2] = [[k0[2], -k0[3]], [k0[3], k0[2]]]
    want[2:, 2] = [-k0[3], k0[2]]
    assert np.abs(J - want).max() <= 2 * EPS


def _pose_model() -> Model:
    """A single integrator kept in an ellipse carried by a pose q ∈ SE(2):
    h = b − p1² − 4 p2² with p = q⁻¹ ∘ x, b ≤ 1 and q's translation within 2 of the origin."""
    m = Model("pose_disc", mu=0.05, alpha=2.0, alpha_rho=2.0)
    x = m.state("x1", "x2")
    u = m.input("u1", "u2", lo=-1.0, hi=1.0)
    b = m.param("b", init=0.5)
    q = m.param_se2("q", pose=(0.0, 0.0, 0.3))
    m.dynamics(ca.vertcat(u[0], u[1]))
    p = inverse_apply(q, x)
    m.barrier("h", b - p[0] ** 2 - 4 * p[1] ** 2)
    m.rho("b_max", 1.0 - b)
    m.rho("reach", 4.0 - q[0] ** 2 - q[1] ** 2)
    return m


@pytest.mark.parametrize("engine", ["python", "native"])
def test_a_pose_parameter_stays_on_se2_at_every_sample_of_a_closed_loop(engine: str) -> None:
    """A reference that circles at radius 2.5 drags the ellipse after it: q translates and
    turns; c² + s² = 1 to 1e-12 and h ≥ 0 at every sample."""
    flt = SafetyFilter(_pose_model(), dt=0.01, engine=engine)
    if engine == "native":
        assert flt.engine.startswith("native"), flt.engine
    x = np.zeros(2)
    worst_off, min_h = 0.0, math.inf
    for i in range(3000):
        t = 0.01 * i
        goal = 2.5 * np.array([math.cos(0.5 * t), math.sin(0.5 * t)])
        u = flt(x, np.clip(2.0 * (goal - x), -1, 1), t=t)
        x = x + 0.01 * u
        k = flt.k
        worst_off = max(worst_off, off_group(SE2, k[1:]))
        c, s = k[3], k[4]
        p = np.array([c * (x[0] - k[1]) + s * (x[1] - k[2]), -s * (x[0] - k[1])
                      + c * (x[1] - k[2])])
        min_h = min(min_h, k[0] - p[0] ** 2 - 4 * p[1] ** 2)
        assert flt.last is not None and flt.last.status.value == "optimal", (i, flt.last)
    assert worst_off <= 1e-12, worst_off
    assert min_h >= -1e-9, min_h
    assert abs(math.atan2(flt.k[4], flt.k[3]) - 0.3) > 0.1  # q actually turned


def test_a_rotation_off_the_unit_circle_is_refused_naming_it() -> None:
    flt = SafetyFilter(_pose_model(), dt=0.01, engine="python")
    before = flt.k
    with pytest.raises(InputError, match=r"\(q_c, q_s\) = \(1\.0, 0\.5\) is not a unit vector"):
        flt.reset([0.5, 0.0, 0.0, 1.0, 0.5])
    assert np.array_equal(flt.k, before)
