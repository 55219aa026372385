"""Deriving a symbolic model's functions (pcbf_rt/symbolic/derive.py): rows, next and cut.

The functions read one input vector inp = (x, k, t, w, dt, u_ref, s, z). Their outputs are
compared with rows derived by hand for small models:

* ``drift``: ẋ = −a·p + u (a = 1/2), h = c − p², ρ = 2 − c², α(y) = 2y, α_ρ(y) = y, an extra
  hard row −3 ≤ ċ ≤ 3 and W = 3. Eq. 9 gives the piece row −2p·u + ċ ≥ −2a·p² − 2h and the
  ρ row −2c·ċ ≥ −ρ; the coefficient blocks come out transposed (z-column by row), as the
  evaluator reads them.
* variants for the affine/exact test, the activity rule, the LMIs and the high-order chain.

Values are O(1) and the derived expressions are the hand formulas in another order:
tolerance 1e-12 unless a comment says otherwise.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import Model
from pcbf_rt.errors import ProblemError
from pcbf_rt.evaluation import RowSpec
from pcbf_rt.symbolic.derive import Derived, derive

A_DRIFT, GAMMA, W = 0.5, 2.0, 3.0
TOL = 1e-12


def _drift() -> Model:
    m = Model("drift", mu=1.0, alpha=GAMMA, alpha_rho=1.0)
    x = m.state("p")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    m.dynamics(-A_DRIFT * x[0] + u)
    m.barrier("gap", k[0] - x[0] ** 2)
    m.rho("cap", 2.0 - k[0] ** 2)
    m.row("rate", kdot=1.0, lo=-3.0, hi=3.0, soft=False)
    return m


def _inp(p: float, c: float, t: float, dt: float, u_ref: float, s: tuple[float, ...],
         u: float, cdot: float) -> np.ndarray:
    return np.r_[p, c, t, dt, u_ref, s, u, cdot]  # no w in these models


def _out(fn: ca.Function, inp: np.ndarray) -> list[np.ndarray]:
    res = fn(inp)
    return [np.asarray(o) for o in (res if isinstance(res, (list, tuple)) else [res])]


def _rk4(p: float, u: float, dt: float) -> float:
    """The classic RK4 step of ṗ = −a·p + u under held u (the stepper's formula)."""
    def f(y: float) -> float:
        return -A_DRIFT * y + u
    k1 = f(p)
    k2 = f(p + 0.5 * dt * k1)
    k3 = f(p + 0.5 * dt * k2)
    k4 = f(p + dt * k3)
    return p + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.fixture(scope="module")
def drift() -> Derived:
    return derive(_drift(), ca.DM(W))


def test_the_row_layout_names_every_row(drift: Derived) -> None:
    assert drift.rows == (
        RowSpec("gap", "piece", True, True, (True, True), False),
        RowSpec("cap", "rho", True, True, (False, True), False),
        RowSpec("rate", "row", False, False, (False, True), False),
    )
    assert drift.n_in == 1 + 1 + 1 + 0 + 1 + 1 + 3 + 2  # x, k, t, w, dt, u_ref, s, z
    assert drift.piece_degrees == (1,) and drift.lmi_sizes == () and drift.lmi_depends == ()
    for fn, name in ((drift.rows_fn, "drift_rows"), (drift.next_fn, "drift_next"),
                     (drift.cut_fn, "drift_cut")):
        assert fn.name() == name and fn.size1_in(0) == drift.n_in


@pytest.mark.parametrize(("p", "c", "t"), [(0.3, 0.8, 0.1), (-1.2, 1.4, 2.0), (0.0, 0.0, 0.0)])
def test_the_rows_are_eq_9_derived_by_hand(drift: Derived, p: float, c: float,
                                           t: float) -> None:
    out = _out(drift.rows_fn, _inp(p, c, t, 0.01, 0.2, (0.0, 0.0, 0.0), 0.4, -0.2))
    A, lo, hi, A2, lo2, hi2, rec, lmi, q, stats = out
    h, rho = c - p * p, 2.0 - c * c
    np.testing.assert_allclose(A.T, [[-2.0 * p, 1.0], [0.0, -2.0 * c]], rtol=0, atol=TOL)
    np.testing.assert_allclose(lo.ravel(), [-2.0 * A_DRIFT * p * p - GAMMA * h, -rho],
                               rtol=0, atol=TOL)
    assert hi.ravel().tolist() == [math.inf, math.inf]
    assert A2.T.tolist() == [[0.0, 1.0]] and lo2.ravel().tolist() == [-3.0]
    assert hi2.ravel().tolist() == [3.0]
    np.testing.assert_allclose(rec.ravel(), [h, 1.0, rho], rtol=0, atol=TOL)  # h, on, ρ
    assert lmi.size == 0
    np.testing.assert_allclose(q.ravel(), [-2.0 * W * 0.2, 0.0], rtol=0, atol=TOL)
    assert stats.ravel()[0] == pytest.approx(min(h, rho), abs=TOL)  # the safe-set margin
    assert math.isfinite(stats.ravel()[1])


def test_the_margins_s_shift_every_lower_bound(drift: Derived) -> None:
    plain = _out(drift.rows_fn, _inp(0.3, 0.8, 0.1, 0.01, 0.2, (0.0, 0.0, 0.0), 0.0, 0.0))
    moved = _out(drift.rows_fn, _inp(0.3, 0.8, 0.1, 0.01, 0.2, (0.1, 0.2, 0.3), 0.0, 0.0))
    np.testing.assert_allclose(moved[1].ravel() - plain[1].ravel(), [0.1, 0.2], atol=TOL)
    np.testing.assert_allclose(moved[4].ravel() - plain[4].ravel(), [0.3], atol=TOL)
    for i in (0, 2, 3, 5, 6):  # coefficients, upper bounds and values do not move
        np.testing.assert_array_equal(moved[i], plain[i])


def test_a_non_finite_number_shows_in_the_checksum(drift: Derived) -> None:
    stats = _out(drift.rows_fn, _inp(math.inf, 0.8, 0.1, 0.01, 0.2, (0.0,) * 3, 0.0, 0.0))[-1]
    assert not math.isfinite(stats.ravel()[1])


@pytest.mark.parametrize(("p", "c", "u", "cdot", "dt"), [(0.3, 0.8, 0.4, -0.2, 0.01),
                                                        (-1.0, 1.3, -1.0, 0.7, 0.05)])
def test_next_is_the_one_step_condition_at_the_rk4_step(drift: Derived, p: float, c: float,
                                                        u: float, cdot: float,
                                                        dt: float) -> None:
    """D = (φ(x̂⁺, k⁺) − φ)/dt + α(φ) with x̂⁺ = RK4, k⁺ = c + dt·ċ; E = A·z − lo − D."""
    inp = _inp(p, c, 0.1, dt, 0.2, (0.0, 0.0, 0.0), u, cdot)
    D, E, guard, k_next, lmi_next, x_next = _out(drift.next_fn, inp)
    p1, c1 = _rk4(p, u, dt), c + dt * cdot
    assert x_next.ravel()[0] == pytest.approx(p1, abs=TOL)
    # RK4 is fourth order: within dt⁵·|p⁽⁵⁾|/120-ish of the exact flow (≤ 1e-9 here)
    exact = u / A_DRIFT + (p - u / A_DRIFT) * math.exp(-A_DRIFT * dt)
    assert abs(p1 - exact) <= 1e-9
    assert k_next.ravel().tolist() == [pytest.approx(c1, abs=TOL)]
    h, h1, rho, rho1 = c - p * p, c1 - p1 * p1, 2.0 - c * c, 2.0 - c1 * c1
    d_expect = [(h1 - h) / dt + GAMMA * h, (rho1 - rho) / dt + rho]
    np.testing.assert_allclose(D.ravel()[:2], d_expect, rtol=0, atol=1e-10)  # ÷ dt: 1e-12/dt
    assert D.ravel()[2] == math.inf and E.ravel()[2] == 0.0  # the extra row is not checked
    A, lo = (_out(drift.rows_fn, inp)[i] for i in (0, 1))
    z = np.array([u, cdot])
    np.testing.assert_allclose(E.ravel()[:2], A.T @ z - lo.ravel() - D.ravel()[:2], rtol=0,
                               atol=1e-10)
    assert guard.ravel().tolist() == [pytest.approx(rho1, abs=TOL)]  # ρ(k⁺) for the guard
    assert lmi_next.size == 0


def test_the_cut_is_the_gradient_of_the_one_step_condition(drift: Derived) -> None:
    """∂D/∂z against central differences of D (step 1e-6; D is quadratic in z here, so only
    rounding remains: ≈ 1e-16·|D|/1e-6 ≈ 1e-10, tolerance 1e-7) and, for ρ, by hand:
    ∂D_ρ/∂ċ = −2(c + dt·ċ), ∂D_ρ/∂u = 0."""
    base = _inp(0.3, 0.8, 0.1, 0.01, 0.2, (0.0, 0.0, 0.0), 0.4, -0.2)
    cut = _out(drift.cut_fn, base)[0].T  # rows × z
    assert cut.shape == (2, 2)
    step = 1e-6
    for j in range(2):
        up, down = base.copy(), base.copy()
        up[-2 + j] += step
        down[-2 + j] -= step
        fd = (_out(drift.next_fn, up)[0].ravel()[:2]
              - _out(drift.next_fn, down)[0].ravel()[:2]) / (2 * step)
        np.testing.assert_allclose(cut[:, j], fd, rtol=0, atol=1e-7)
    assert cut[1, 0] == 0.0
    assert cut[1, 1] == pytest.approx(-2.0 * (0.8 + 0.01 * -0.2), abs=TOL)


def test_an_exact_default_row_is_not_checked_and_an_affine_condition_is_marked() -> None:
    """ẋ = u, h = c − p + t, ρ = 2 − c: affine in (x, k, t) with constant f, g, so each row is
    its own one-step condition (unchecked, D = ∞). With a drift ẋ = −p/2 + u the piece is
    checked, and its D is affine in z (x̂⁺ is affine in u): a cut is then exact."""
    m = Model("exact", alpha=GAMMA)
    x = m.state("p")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    m.dynamics(u)
    m.barrier("gap", k[0] - x[0] + m.t)
    m.rho("cap", 2.0 - k[0])
    d = derive(m, ca.DM(1.0))
    assert [(r.owner, r.checked, r.affine) for r in d.rows] == [("gap", False, False),
                                                               ("cap", False, False)]
    D, E = _out(d.next_fn, np.r_[0.3, 0.8, 0.1, 0.01, 0.0, 0.0, 0.0, 0.5, 0.1])[:2]
    assert D.ravel().tolist() == [math.inf, math.inf] and E.ravel().tolist() == [0.0, 0.0]
    m2 = Model("affine", alpha=GAMMA)
    x = m2.state("p")
    u = m2.input("u", lo=-1.0, hi=1.0)
    k = m2.param("c", init=1.0)
    m2.dynamics(-A_DRIFT * x[0] + u)
    m2.barrier("gap", k[0] - x[0])
    assert [(r.checked, r.affine) for r in derive(m2, ca.DM(1.0)).rows] == [(True, True)]


def test_a_piece_outside_its_activity_margin_is_not_imposed() -> None:
    """Pieces near = c − p and far = 10 − p with activity margin 1: far is imposed only while
    far ≤ min(near, far) + 1; a row not imposed has lower bound −∞ (and D = ∞)."""
    def model(margin: float) -> Derived:
        m = Model("two", alpha=GAMMA)
        x = m.state("p")
        u = m.input("u", lo=-1.0, hi=1.0)
        k = m.param("c", init=1.0)
        m.dynamics(u)
        m.barrier("near", k[0] - x[0], activity_margin=margin)
        m.barrier("far", 10.0 - x[0] ** 2, activity_margin=margin)
        return derive(m, ca.DM(1.0))

    inp = np.r_[0.5, 1.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
    _, lo, *_, rec, _, _, stats = _out(model(1.0).rows_fn, inp)
    assert rec.ravel().tolist() == [0.5, 9.75, 1.0, 0.0]  # near, far, imposed flags
    assert math.isfinite(lo.ravel()[0]) and lo.ravel()[1] == -math.inf
    assert stats.ravel()[0] == 0.5
    D = _out(model(1.0).next_fn, inp)[0].ravel()
    assert D[1] == math.inf
    rec_always = _out(model(math.inf).rows_fn, inp)[6].ravel()
    assert rec_always[2:].tolist() == [1.0, 1.0]  # ∞: always imposed
    far = np.r_[0.5, 9.8, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]  # near = 9.3, far = 9.75: both
    assert _out(model(1.0).rows_fn, far)[6].ravel()[2:].tolist() == [1.0, 1.0]


def test_an_imposed_flag_of_an_unknown_piece_is_named() -> None:
    m = _drift()
    m.row("when_gap", kdot=1.0, lo=-m.imposed("gapp"))
    with pytest.raises(ProblemError, match=r"^imposed\('gapp'\): no barrier piece of that "
                                           r"name; pieces: gap$"):
        derive(m, ca.DM(W))


@pytest.mark.parametrize(("declare", "message"), [
    (lambda m, x, u, k: (m.dynamics(u * u), m.barrier("gap", k[0] - x[0])),
     r"dynamics: ẋ must be affine in u"),
    (lambda m, x, u, k: (m.dynamics(u), m.barrier("gap", k[0] - x[0]), m.rho("r", k[0] - x[0])),
     r"parameter constraint 'r' depends on the state x"),
    (lambda m, x, u, k: (m.dynamics(u), m.barrier("gap", k[0] - x[0] + u[0])),
     r"barrier piece 'gap' depends on the input u"),
    (lambda m, x, u, k: (m.dynamics(u), m.barrier("gap", k[0] - x[0], relative_degree=2)),
     r"barrier piece 'gap': relative_degree = 2, but u first appears in derivative 1"),
])
def test_a_malformed_declaration_is_named(declare, message: str) -> None:
    m = Model("bad", alpha=GAMMA)
    x = m.state("p")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    declare(m, x, u, k)
    with pytest.raises(ProblemError, match=message):
        derive(m, ca.DM(1.0))


def test_lmis_give_vec_r_its_k_jacobian_the_rhs_and_guard_margins() -> None:
    """R1 = [[c, ½], [½, 1]] (γ_R = ½) depends on c only; R2 = diag(e, e, 1 + t) on e only.
    λ_min of the 2×2 R1 is in closed form (its k⁺ value goes to the guard, 1e-12 against
    NumPy's eigvalsh); the 3×3 R2 goes to the guard as vec R2(k⁺), with a NaN placeholder."""
    m = Model("lmis", alpha=GAMMA)
    x = m.state("p")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", "e", init=(2.0, 1.0))
    m.dynamics(u)
    m.barrier("gap", k[0] - x[0])
    R1 = ca.blockcat([[k[0], 0.5], [0.5, 1.0]])
    R2 = ca.diag(ca.vertcat(k[1], k[1], 1.0 + m.t))
    m.lmi("R1", R1, gamma=0.5)
    m.lmi("R2", R2, gamma=1.0)
    d = derive(m, ca.DM(1.0))
    assert d.lmi_sizes == (2, 3) and d.lmi_depends == ((0,), (1,))
    c, e, t, dt, cdot, edot = 2.0, 1.5, 0.3, 0.01, -0.5, 0.2
    inp = np.r_[0.1, c, e, t, dt, 0.0, 0.0, 0.0, cdot, edot]  # one row: the gap piece
    lmi = _out(d.rows_fn, inp)[7].ravel()
    C = 4 + 9
    vec1 = [c, 0.5, 0.5, 1.0]
    vec2 = np.diag([e, e, 1.0 + t]).ravel(order="F")
    np.testing.assert_allclose(lmi[:C], [*vec1, *vec2], rtol=0, atol=TOL)
    J = lmi[C:3 * C].reshape(C, 2)  # ∂vec R/∂k, C × n_kd row-major (the LMI block reads it)
    np.testing.assert_allclose(J[:, 0], [1.0] + [0.0] * 12, atol=TOL)
    np.testing.assert_allclose(J[:, 1], [0.0] * 4 + np.diag([1.0, 1.0, 0.0]).ravel().tolist(),
                               atol=TOL)
    rhs2 = -vec2 - np.diag([0.0, 0.0, 1.0]).ravel(order="F")  # −γ vec R − vec ∂R/∂t
    np.testing.assert_allclose(lmi[3 * C:], [*(-0.5 * np.array(vec1)), *rhs2], atol=TOL)
    stats = _out(d.rows_fn, inp)[9].ravel()
    lam1 = float(np.linalg.eigvalsh([[c, 0.5], [0.5, 1.0]])[0])
    assert stats[0] == pytest.approx(min(c - 0.1, lam1), abs=TOL)
    guard, _, lmi_next = (_out(d.next_fn, inp)[i].ravel() for i in (2, 3, 4))
    c1, e1 = c + dt * cdot, e + dt * edot
    assert guard[0] == pytest.approx(float(np.linalg.eigvalsh([[c1, .5], [.5, 1.0]])[0]),
                                     abs=TOL)
    assert math.isnan(guard[1])
    np.testing.assert_allclose(lmi_next, np.diag([e1, e1, 1.0 + t + dt]).ravel(order="F"),
                               atol=TOL)


def test_a_high_order_piece_gets_one_row_per_level() -> None:
    """ẋ = (v, u), h = c − p, degree 2 (auto): level 1 is φ₁ + ∂h/∂c·ċ ≥ 0 with
    φ₁ = L_f h + α₁h = −v + 3h (alphas = [3]), i.e. ċ ≥ v − 3h (no u); level 2 is the rate row
    of φ₁ with α = 2: −u + 3ċ ≥ 3v − 2φ₁. Both are checked (f depends on x), so level 1's
    pattern also has the u column of its cut (x̂⁺ depends on u) though its coefficient is 0."""
    m = Model("chain", alpha=GAMMA)
    x = m.state("p", "v")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    m.dynamics(ca.vertcat(x[1], u))
    m.barrier("stop", k[0] - x[0], relative_degree="auto", alphas=[3.0])
    d = derive(m, ca.DM(1.0))
    assert d.piece_degrees == (2,)
    assert [(r.owner, r.checked, r.pattern) for r in d.rows] == [
        ("stop", True, (True, True)), ("stop", True, (True, True))]
    p, v, c = 0.2, 0.5, 1.0
    A, lo = (_out(d.rows_fn, np.r_[p, v, c, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0])[i]
             for i in (0, 1))
    h = c - p
    phi1 = -v + 3.0 * h
    np.testing.assert_allclose(A.T, [[0.0, 1.0], [-1.0, 3.0]], rtol=0, atol=TOL)
    np.testing.assert_allclose(lo.ravel(), [v - 3.0 * h, 3.0 * v - GAMMA * phi1], rtol=0,
                               atol=TOL)
