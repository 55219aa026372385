"""Figures: each model kind draws valid PNGs; matplotlib stays unimported until needed."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_config import CONFIGS

from pcbf_rt import config, plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("name,dt,files", [
    ("acc_stop_and_go", 0.05, ["fig3.png"]),
    ("lmi_double_integrator", 0.01, ["fig4.png", "fig5.png"]),
])
def test_write_figures(tmp_path: Path, name: str, dt: float, files: list[str]) -> None:
    scenario = config.load(CONFIGS / f"{name}.toml", dt=dt)
    traj = scenario.run()
    paths = plots.write_figures(scenario, traj, tmp_path)
    assert [p.name for p in paths] == files
    for p in paths:
        assert p.stat().st_size > 10_000
        w, h = png_size(p)
        assert w == round(plots.DPI * (11.0 if p.name != "fig5.png" else 7.5))
        assert h > 500


def test_figure_panels() -> None:
    scenario = config.load(CONFIGS / "lmi_double_integrator.toml", dt=0.01)
    traj = scenario.run()
    fig4 = plots.lmi_eigen_figure(scenario, traj)
    labels = [ax.get_ylabel() for ax in fig4.axes if ax.get_visible()]
    assert labels == ["eigenvalues of R1 (symlog)", "eigenvalues of R2 (symlog)",
                      "eigenvalues of R3 (symlog)", "h (symlog)", "input u", "parameter b"]
    fig5 = plots.lmi_phase_figure(scenario, traj, n_ellipses=5)
    assert len(fig5.axes[0].lines) == 5 + 3  # ellipses, trajectory, two bound lines
    acc = config.load(CONFIGS / "acc_sudden_stop.toml", dt=0.05)
    fig3 = plots.acc_figure(acc, acc.run())
    assert [ax.get_ylabel() for ax in fig3.axes] == [
        "position [m]", "velocity [m/s]", "input u [m/s²]",
        "h [m], ρ1 [m], ρ2, ρ3 [m/s] (symlog)"]


def test_figures_show_what_a_reader_needs() -> None:
    """u_ref on a bound is drawn above the bound line (u_ref = 1 in Fig. 3 sits on +1), the
    zero line of h and ρ is in the legend, and λ_min near 0 is on a symlog axis."""
    acc = config.load(CONFIGS / "acc_sudden_stop.toml", dt=0.05)
    fig3 = plots.acc_figure(acc, acc.run())
    inputs, barrier = fig3.axes[2], fig3.axes[3]
    lines = {ln.get_label(): ln for ln in inputs.get_lines()}
    assert lines["u_ref"].get_zorder() > lines["input bounds"].get_zorder()
    assert lines["u_ref"].get_linewidth() > lines["input bounds"].get_linewidth()
    assert "0 (safe-set boundary)" in [t.get_text() for t in barrier.get_legend().get_texts()]
    lmi = config.load(CONFIGS / "lmi_double_integrator.toml", dt=0.01)
    fig4 = plots.lmi_eigen_figure(lmi, lmi.run())
    assert all(ax.get_yscale() == "symlog" for ax in fig4.axes[:3])


def test_ellipse_boundary_is_the_level_set() -> None:
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    pts = plots._ellipse(0.3, P)
    assert pts.shape == (200, 2)
    np.testing.assert_allclose(0.5 * np.einsum("ni,ij,nj->n", pts, P, pts), 0.3, rtol=1e-12)
    assert plots._ellipse(0.0, P).shape == (0, 2)
    assert plots._ellipse(1.0, -P).shape == (0, 2)


def test_matplotlib_is_imported_lazily() -> None:
    code = ("import sys, pcbf_rt.cli, pcbf_rt.config, pcbf_rt.plots, pcbf_rt.outputs; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"
