"""The rover in clutter (pcbf_rt.models.rover, configs/rover_clutter.toml, docs/rover.md).

The shipped run: every step optimal, the true positions outside every disc at every sample,
the goal reached; the same reference law without the filter enters a disc. Every derivative
of h and of every ρ agrees with central differences along the state and along the tangent
coordinates of k (through the exponential maps). The support function σ_D bounds the
positions of D_h(k) and is attained. Bad input: an obstacle list of the wrong shape is one
ConfigError line through the real CLI (exit 2); a hyperplane normal off the unit circle is an
InputError naming its coordinates. The engine is the environment's (``PCBF_RT_ENGINE``).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import InputError, SafetyFilter
from pcbf_rt.config import Scenario, load
from pcbf_rt.errors import ProblemError
from pcbf_rt.models import rover
from pcbf_rt.models.rover_spec import field_of
from pcbf_rt.stepper import Trajectory
from pcbf_rt.symbolic.diffcheck import derivative_functions
from pcbf_rt.symbolic.lie import SE2, off_group

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "rover_clutter.toml"
CLEARANCE_TOL = 1e-6
"""[m] The filter keeps h ≥ −ε/γ = −5e-8 and every ρ ≥ −τ ≈ −1e-8 at every sample
(docs/sampled.md); with ∂σ_D/∂b ≈ 1 these move a position at most ≈ 1e-7 m past a
hyperplane, so 1e-6 m covers them with a 10× reserve and nothing else."""
GOAL_TOL = 0.05
"""[m] The reference law converges to the goal (≈ 7 mm left after 40 s); 5 cm says it got
there, not that it got there exactly."""
FD_STEP = 1e-6
FD_TOL = 1e-6
"""Relative to 1 + |finite difference|. Central differences with step δ = 1e-6 carry a
truncation δ²/6·|f'''| ≤ 2e-9 (|f'''| ≲ 1/ε² = 1e4 for V's smoothed norm) and a rounding
error ≈ 1e-16·|f|/δ ≤ 1e-9 (|f| ≲ 10): the tolerance is ≥ 500× both, while a wrong
derivative is off by O(1)."""


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load(CONFIG)


@pytest.fixture(scope="module")
def run(scenario: Scenario) -> Trajectory:
    return scenario.run()


def test_every_step_is_optimal_and_every_sample_is_outside_every_disc(
        scenario: Scenario, run: Trajectory) -> None:
    field = field_of(scenario.params)
    assert field.n == 15 and field.radius == 0.3
    statuses = set(run.status[:-1])
    assert statuses == {"optimal"}, statuses
    assert bool(run.safe.all())
    clearance = field.clearance(run.x[:, :2])
    assert clearance.min() >= -CLEARANCE_TOL, clearance.min()
    assert run.h.min() >= -1e-6 and run.rho.min() >= -1e-6, (run.h.min(), run.rho.min())
    assert scenario.violations(run) == {"outside_obstacles": 0, "|u|<=1": 0}
    assert np.abs(run.x[:, 2]).max() <= 1.0  # |x3| ≤ √(2 b_max) = 1 on D_h(k)
    assert max(off_group(SE2, k[1:5]) for k in run.k) <= 1e-12  # q on SE(2)
    normals = run.k[:, 5:].reshape(len(run.k), 15, 3)[:, :, :2]
    assert np.abs((normals**2).sum(axis=2) - 1.0).max() <= 1e-12  # every n_j on SO(2)


@pytest.mark.parametrize("seed", [5, 8])
def test_other_fields_stay_safe_at_every_sample(seed: int, tmp_path: Path) -> None:
    """Other seeded fields (the goal law may stall behind a disc on some, so only safety is
    asserted). On seed 5 more hyperplane rows need cuts in one round than a pool of
    ROUNDS × 2 rows holds; with one pool row per checked row every step is optimal."""
    path = tmp_path / f"rover_{seed}.toml"
    path.write_text(CONFIG.read_text().replace("seed = 7", f"seed = {seed}"))
    sc = load(path)
    traj = sc.run()
    assert set(traj.status[:-1]) == {"optimal"}, set(traj.status[:-1])
    assert bool(traj.safe.all())
    assert field_of(sc.params).clearance(traj.x[:, :2]).min() >= -CLEARANCE_TOL


def test_the_goal_is_reached(scenario: Scenario, run: Trajectory) -> None:
    goal = np.array(scenario.params["goal"])
    err = float(np.linalg.norm(run.x[-1, :2] - goal))
    assert err <= GOAL_TOL, err


def test_the_reference_alone_enters_a_disc_where_the_filter_does_not(
        scenario: Scenario, run: Trajectory) -> None:
    """The filter is what keeps the rover out: u_ref alone cuts into a disc by centimetres,
    and the filter changed u on most steps."""
    field = field_of(scenario.params)
    free = rover.unfiltered(scenario.reference(), scenario.x0, scenario.steps, scenario.dt)
    assert field.clearance(free[:, :2]).min() < -0.01
    changed = np.abs(run.u[:-1] - run.u_ref[:-1]).max(axis=1) > 1e-6
    assert changed.mean() > 0.5


def _random_point(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A state and a parameter on its groups: b ∈ [0.05, 0.5], any pose, unit normals."""
    x = np.array([rng.uniform(-1, 9), rng.uniform(-2, 2), rng.uniform(-1, 1),
                  rng.uniform(-math.pi, math.pi)])
    th = rng.uniform(-math.pi, math.pi)
    k = [rng.uniform(0.05, 0.5), x[0] + rng.normal(scale=0.2), x[1] + rng.normal(scale=0.2),
         math.cos(th), math.sin(th)]
    for _ in range(n):
        a = rng.uniform(-math.pi, math.pi)
        k += [math.cos(a), math.sin(a), rng.uniform(-5, 5)]
    return x, np.array(k)


def test_every_derivative_of_h_and_rho_matches_central_differences(
        scenario: Scenario) -> None:
    """∂/∂x and the tangent ∂/∂k of h and of all 32 ρ at 20 random points; k is moved along
    each tangent coordinate by the model's own exponential maps (k(s) = retract(k, s·e_l))."""
    fns = derivative_functions(scenario.problem)
    n_x, n_kd = 4, fns.n_kd
    assert n_kd == 4 + 2 * 15
    assert len(fns.names) == 1 + 2 + 2 * 15
    rng = np.random.default_rng(0)

    def values(x: np.ndarray, k: np.ndarray) -> np.ndarray:
        return np.array(fns.values(x, k, 0.0, ca.DM(0, 1))).ravel()

    worst = 0.0
    for _ in range(20):
        x, k = _random_point(rng, 15)
        dx, dk, _dt, _dw = (np.array(d) for d in fns.derivatives(x, k, 0.0, ca.DM(0, 1)))
        fd_x = np.stack([(values(x + FD_STEP * e, k) - values(x - FD_STEP * e, k))
                         / (2 * FD_STEP) for e in np.eye(n_x)], axis=1)
        fd_k = np.stack([(values(x, np.array(fns.retract(k, FD_STEP * e)).ravel())
                          - values(x, np.array(fns.retract(k, -FD_STEP * e)).ravel()))
                         / (2 * FD_STEP) for e in np.eye(n_kd)], axis=1)
        for got, fd in ((dx, fd_x), (dk, fd_k)):
            err = np.abs(got - fd) / (1.0 + np.abs(fd))
            worst = max(worst, float(err.max()))
            assert err.max() <= FD_TOL, (fns.names[int(np.argmax(err.max(axis=1)))], err.max())
    assert worst > 0.0  # the comparison ran


def test_rho_set_is_c_minus_the_support_function_and_sigma_bounds_the_set(
        scenario: Scenario) -> None:
    """σ_D(n) = max over the positions of D_h(k) of nᵀp: every sampled position with h ≥ 0
    lies below it, and the ellipse point maximising nᵀp reaches it to 1e-12 (tight)."""
    fns = derivative_functions(scenario.problem)
    rng = np.random.default_rng(1)
    for _ in range(10):
        x, k = _random_point(rng, 15)
        vals = np.array(fns.values(x, k, 0.0, ca.DM(0, 1))).ravel()
        b, q = k[0], k[1:5]
        for j in range(15):
            n, c = k[5 + 3 * j: 7 + 3 * j], k[7 + 3 * j]
            assert vals[3 + 2 * j + 1] == pytest.approx(c - rover.support(n, q, b), abs=1e-12)
        n = k[5:7]
        sigma = rover.support(n, q, b)
        a = rover.ellipse_radius(b)
        s = np.linspace(0.0, 2.0 * math.pi, 20001)
        R = np.array([[q[2], -q[3]], [q[3], q[2]]])
        pts = np.stack([a * np.cos(s), 0.5 * a * np.sin(s)], axis=1) @ R.T + q[:2]
        assert (pts @ n).max() == pytest.approx(sigma, abs=1e-7)  # grid of 2π/20000
        inside = q[:2] + rng.uniform(-1, 1, size=(4000, 2)) @ R.T * a
        p_local = (inside - q[:2]) @ R
        V = np.sqrt(p_local[:, 0] ** 2 + 4 * p_local[:, 1] ** 2 + rover.EPS ** 2) - rover.EPS
        assert (inside[V <= b] @ n).max() <= sigma + 1e-12


def _unit_normal_broken(text: str) -> str:
    k = list(load(CONFIG).k0)
    k[5:7] = [1.0, 0.5]
    return text.replace("x = [0.0, 0.0, 0.0, 0.0]", f"x = [0.0, 0.0, 0.0, 0.0]\nk = {k}", 1)


@pytest.mark.parametrize(("edit", "want"), [
    (lambda text: text.replace("seed = 7\n", "seed = 7\nobstacles = [[3.0, 0.5], "
                               "[4.0, 1.0, 2.0]]\n"),
     r"model\.obstacles = .*: entry 1 has 3 entries; expected an array of \[x, y\] centres"),
    (_unit_normal_broken, r"k0: \(n1_c, n1_s\) = \(1\.0, 0\.5\) is not a unit vector"),
], ids=["obstacle_shape", "normal_not_unit"])
def test_a_bad_config_is_one_error_line_from_the_cli(edit: Callable[[str], str], want: str,
                                                     tmp_path: Path) -> None:
    """Through a real ``pcbf-rt check`` process: exit code 2 and one stderr line naming the
    key or coordinates."""
    bad = tmp_path / "rover_bad.toml"
    bad.write_text(edit(CONFIG.read_text()))
    p = subprocess.run([sys.executable, "-m", "pcbf_rt", "check", str(bad)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert re.search(want, lines[0]), lines[0]


def test_a_given_field_replaces_the_drawn_one(tmp_path: Path) -> None:
    text = CONFIG.read_text().replace("seed = 7\n", "seed = 7\nobstacles = [[3.0, 0.6], "
                                      "[6.0, -0.6]]\n")
    path = tmp_path / "rover_two.toml"
    path.write_text(text)
    sc = load(path)
    field = field_of(sc.params)
    np.testing.assert_array_equal(field.centres, [[3.0, 0.6], [6.0, -0.6]])
    assert len(sc.layout.rho_names) == 2 + 2 * 2


def test_a_normal_off_the_unit_circle_is_refused_naming_it(scenario: Scenario) -> None:
    flt = SafetyFilter(scenario.problem, dt=scenario.dt)
    before = flt.k
    k = before.copy()
    k[5:7] = [1.0, 0.5]
    with pytest.raises(InputError, match=r"\(n1_c, n1_s\) = \(1\.0, 0\.5\) is not a unit"):
        flt.reset(k)
    np.testing.assert_array_equal(flt.k, before)


def test_a_drawn_field_is_reproducible_and_keeps_its_spacing() -> None:
    args = (15, 0.3, (1.0, 9.0, -2.5, 2.5), 0.8, [(0.0, 0.0), (10.0, 0.0)], 0.5)
    a, b = rover.generate_field(7, *args), rover.generate_field(7, *args)
    np.testing.assert_array_equal(a.centres, b.centres)
    d = np.linalg.norm(a.centres[:, None] - a.centres[None], axis=2) + np.eye(15) * 1e9
    assert d.min() >= 2 * 0.3 + 0.8
    assert a.clearance(np.array([[0.0, 0.0], [10.0, 0.0]])).min() >= 0.5
    with pytest.raises(ProblemError, match=r"n_obstacles = 200"):
        rover.generate_field(7, 200, *args[1:], tries=2000)


def test_the_plot_writes_a_png_and_a_gif(scenario: Scenario, run: Trajectory,
                                         tmp_path: Path) -> None:
    from PIL import Image

    from pcbf_rt.plots_rover import rover_animation, rover_figure, write_figure

    field, goal = field_of(scenario.params), np.array(scenario.params["goal"])
    png = write_figure(rover_figure(run, field, goal), tmp_path / "rover.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 400
    gif = rover_animation(run, field, goal, tmp_path / "rover.gif", frames=3, dpi=30)
    with Image.open(gif) as im:
        assert im.format == "GIF" and getattr(im, "n_frames", 1) == 3
