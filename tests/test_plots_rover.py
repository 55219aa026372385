"""Figures of the rover in clutter (pcbf_rt/plots_rover.py): the ellipse, the figure, the GIF.

A closed-loop rover replay takes seconds, so the figures are drawn from a short trajectory made
up here: 41 samples 0.1 s apart of a rover driving straight along x2 = 0 past two discs, with
its set D_h(k) carried along (b shrinking from 0.3 to 0.1) and one plane per disc in k. The
ellipse points are checked against the level set p1² + 4p2² = a(b)² in q's frame to 1e-12
(rounding of a rotation and a product of O(1) numbers). Images are checked as files.
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.models.rover import EPS, Field, ellipse_radius
from pcbf_rt.plots_rover import DPI, ellipse, rover_animation, rover_figure, write_figure
from pcbf_rt.stepper import Trajectory

FIELD = Field(np.array([[1.5, 1.0], [3.0, -1.2]]), 0.4)
GOAL = np.array([4.0, 0.0])
T = 41
DT = 0.1


def _trajectory() -> Trajectory:
    t = np.arange(T) * DT
    x = np.zeros((T, 4))
    x[:, 0] = t  # 1 m/s along x1, on x2 = 0
    b = np.linspace(0.3, 0.1, T)
    planes = []
    for o in FIELD.centres:  # the plane n·p = c half-way to each disc
        n = o / np.linalg.norm(o)
        planes += [n[0], n[1], 0.5 * float(np.linalg.norm(o))]
    k = np.column_stack([b, x[:, 0], x[:, 1], np.ones(T), np.zeros(T),
                         np.tile(planes, (T, 1))])
    nan = np.full((T, 2), math.nan)
    return Trajectory(
        t=t, x=x, k=k, w=np.zeros((T, 0)), u_ref=nan, u=nan, kdot=np.zeros((T, k.shape[1] - 1)),
        pieces=np.ones((T, 1)), h=np.ones(T), rho=np.ones((T, 2)), safe=np.ones(T, bool),
        status=["optimal"] * (T - 1) + [""], solve_us=np.full(T, 5.0), slack=np.zeros(T),
        guard_scale=np.ones(T), deadline_missed=np.zeros(T, bool),
        iterations=np.ones(T, np.int64), rounds=np.zeros(T, np.int64),
        reports=np.zeros((T, 0)), signals={}, state_names=("x1", "x2", "v", "theta"),
        param_names=tuple(f"k{i}" for i in range(k.shape[1])), input_names=("a", "omega"),
        measured_names=(), piece_names=("h",), rho_names=("r0", "r1"), report_names=())


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize(("b", "theta", "eps"), [(0.3, 0.0, EPS), (1.2, 0.7, EPS),
                                                 (0.05, -2.0, 0.1)])
def test_the_ellipse_is_the_level_set_in_the_frame_of_q(b: float, theta: float,
                                                        eps: float) -> None:
    q = np.array([0.5, -1.0])
    k = np.array([b, q[0], q[1], math.cos(theta), math.sin(theta), 9.0, 9.0, 9.0])
    pts = ellipse(k, eps, points=50)
    assert pts.shape == (50, 2)
    R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    local = (pts - q) @ R  # back into q's frame: Rᵀ(p − q) for each row
    a = float(ellipse_radius(b, eps))
    assert a == pytest.approx(math.sqrt(b * (b + 2.0 * eps)), rel=1e-15)
    np.testing.assert_allclose(local[:, 0] ** 2 + 4.0 * local[:, 1] ** 2, a * a, rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(pts[0], pts[-1], rtol=0, atol=1e-12)  # a closed curve
    np.testing.assert_allclose(local[0], [a, 0.0], rtol=0, atol=1e-12)  # starts on the axis


def test_a_negative_level_draws_the_set_as_its_centre() -> None:
    pts = ellipse(np.array([-0.5, 2.0, 3.0, 1.0, 0.0]))
    assert pts.shape == (96, 2)
    np.testing.assert_array_equal(pts, np.tile([2.0, 3.0], (96, 1)))


def test_the_figure_draws_the_field_the_sets_and_the_clearance() -> None:
    traj = _trajectory()
    ref = np.column_stack([np.linspace(0.0, 4.0, 9), np.full(9, 0.3)])
    fig = rover_figure(traj, FIELD, GOAL, every=1.0, reference_path=ref, title="a rover")
    top, bottom = fig.axes
    assert fig.get_suptitle() == "a rover"
    assert len(top.patches) == FIELD.n  # one disc each
    sets = [ln for ln in top.lines if ln.get_linewidth() == 0.9]
    assert len(sets) == len(range(0, T, 10))  # every 1 s = 10 samples: 0, 1, 2, 3, 4 s
    np.testing.assert_allclose(sets[2].get_xydata(), ellipse(traj.k[20]), rtol=0, atol=0)
    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert sorted(legend) == sorted(["obstacles", "start", "goal", "D_h(k) (position)",
                                     "u_ref alone (no filter)", "filtered path"])
    (lo_x, hi_x), (lo_y, hi_y) = top.get_xlim(), top.get_ylim()
    assert (lo_x, hi_x) == pytest.approx((0.0 - 0.8, 4.0 + 0.8))
    assert (lo_y, hi_y) == pytest.approx((-1.2 - 0.8, 1.0 + 0.8))
    lines = {ln.get_label(): ln for ln in bottom.lines}
    np.testing.assert_array_equal(lines["min_j ‖p − o_j‖ − r_j [m]"].get_ydata(),
                                  FIELD.clearance(traj.x[:, :2]))
    np.testing.assert_array_equal(lines["b"].get_ydata(), traj.k[:, 0])
    assert bottom.get_ylim() == (-0.1, 1.0)  # max(1, max b + 0.1)
    plain = rover_figure(traj, FIELD, GOAL)
    assert "u_ref alone (no filter)" not in [t.get_text()
                                             for t in plain.axes[0].get_legend().get_texts()]
    assert plain.get_suptitle() == ""


def test_the_png_is_written_at_the_figures_size(tmp_path: Path) -> None:
    path = write_figure(rover_figure(_trajectory(), FIELD, GOAL), tmp_path / "a" / "b.png")
    assert path == tmp_path / "a" / "b.png"
    assert _png_size(path) == (round(11.0 * DPI), round(7.5 * DPI))


def test_the_animation_has_the_frames_and_size_asked_for(tmp_path: Path) -> None:
    from PIL import Image

    path = rover_animation(_trajectory(), FIELD, GOAL, tmp_path / "gif" / "r.gif", frames=3,
                           fps=5, dpi=20)
    assert path == tmp_path / "gif" / "r.gif"
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 3
        assert im.size == (8 * 20, round(4.2 * 20))
        assert im.info["duration"] == 200  # 5 frames per second


def test_matplotlib_and_pyplot_stay_unimported() -> None:
    """Importing the module imports no matplotlib; drawing a figure uses no pyplot state."""
    code = ("import sys, numpy as np\n"
            "import pcbf_rt.plots_rover as pr\n"
            "print('matplotlib' in sys.modules)\n"
            "pr.ellipse(np.array([0.3, 0.0, 0.0, 1.0, 0.0]))\n"
            "print('matplotlib' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
    fig = rover_figure(_trajectory(), FIELD, GOAL)
    assert fig.canvas.manager is None  # a bare Figure: no pyplot window or figure number
