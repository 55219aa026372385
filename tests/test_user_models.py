"""A user's own model in the CLI: ``package.module:function`` and the ``pcbf_rt.models`` group.

The user module lives in a temporary folder put on PYTHONPATH; the entry point is registered
by a ``*.dist-info`` folder next to it (what ``pip install`` of a package with that entry point
writes), so the registry sees it through ``importlib.metadata`` exactly as for a real package.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pcbf_rt import config
from pcbf_rt.errors import ConfigError
from pcbf_rt.models import registry

MODULE = '''
import casadi as ca
from pcbf_rt import Model


def obstacle_robot(gain: float = 2.0, radius: float = 1.0, mu: float = 1.0) -> Model:
    """Single integrator kept inside a disc whose measured centre moves (user model)."""
    m = Model("obstacle_robot", mu=mu, alpha=gain, alpha_rho=1.0)
    x = m.state("px", "py")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param("slack", init=0.1)
    cx = m.measured("cx", rate=(-0.5, 0.5))
    m.dynamics(u)
    m.barrier("inside", (radius + k[0]) ** 2 - ca.sumsqr(x - ca.vertcat(cx, 0.0)))
    m.rho("slack_pos", k[0])
    m.rho("slack_max", 0.2 - k[0])
    return m


def leash_robot(gain: float = 2.0) -> Model:
    """Single integrator within 1 m of a fixed anchor (concave h: its one-step change falls
    short of dt·ḣ)."""
    m = Model("leash_robot", mu=1.0, alpha=gain)
    x = m.state("px", "py")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param("anchor", init=0.0)
    m.dynamics(u)
    m.barrier("leash", 1.0 - ca.sumsqr(x - ca.vertcat(k[0], 0.0)))
    m.rho("anchor_fixed_lo", k[0])
    m.rho("anchor_fixed_hi", -k[0])
    return m


not_a_model = 3
'''

CONFIG = '''
[scenario]
name = "{name}"
model = "{model}"
horizon = 6.0
dt = 0.01

[initial]
x = [0.0, 0.05]

[model]
gain = 2.0

[filter]
sample_exact = {exact}

[signals.reference.vx]
kind = "constant"
value = 1.0

[signals.reference.vy]
kind = "constant"
value = 0.0

[signals.cx]
kind = "sinusoid"
offset = 0.0
amplitudes = [0.4]
omegas = [1.0]
'''


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    (root / "mymodels.py").write_text(MODULE)
    info = root / "mymodels-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mymodels\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[pcbf_rt.models]\nobstacle = "
                                           "mymodels:obstacle_robot\n")
    return root


def _cli(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run([sys.executable, "-m", "pcbf_rt", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=180)


def _write(tmp: Path, name: str, model: str, exact: bool = True) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(CONFIG.format(name=name, model=model, exact=str(exact).lower()))
    return path


def test_a_module_reference_and_an_entry_point_replay_the_same_model(site: Path,
                                                                      tmp_path: Path) -> None:
    by_ref = _write(tmp_path, "by_ref", "mymodels:obstacle_robot")
    by_ep = _write(tmp_path, "by_ep", "obstacle")
    run = _cli(site, "replay", str(by_ref), str(by_ep), "--out", str(tmp_path / "out"),
               cwd=tmp_path)
    assert run.returncode == 0, run.err if hasattr(run, "err") else run.stderr
    a, b = (json.loads((tmp_path / "out" / n / "summary.json").read_text())
            for n in ("by_ref", "by_ep"))
    assert a["min_h"] == b["min_h"] and a["final"] == b["final"]
    assert a["min_h"] >= 0.0 and a["unsafe_steps"] == 0
    assert (tmp_path / "out" / "by_ref" / "timeseries.png").is_file()
    header = (tmp_path / "out" / "by_ref" / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,px,py,slack,cx,u_ref.vx,u_ref.vy,vx,vy,inside,")


def test_list_shows_registered_models(site: Path, tmp_path: Path) -> None:
    run = _cli(site, "list", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    line = next(ln for ln in run.stdout.splitlines() if ln.split()[:1] == ["obstacle"])
    assert "Single integrator kept inside a disc" in line and "entry point" in line


def _circling(text: str) -> str:
    """The config with u_ref = (cos 0.5t, sin 0.5t) (a circle of radius 2 the leash stops at
    radius 1, so the robot slides along the boundary) and no measured-input signal."""
    head = text.split("[signals.reference.vx]")[0]
    return head + ("[signals.reference.vx]\nkind = \"sinusoid\"\noffset = 0.0\n"
                   "amplitudes = [1.0]\nomegas = [0.5]\n\n[signals.reference.vy]\n"
                   "kind = \"sinusoid\"\noffset = 0.0\namplitudes = [1.0]\nomegas = [0.5]\n"
                   "phases = [-1.5707963267948966]\n")


def test_losing_safety_is_exit_1_and_named(site: Path, tmp_path: Path) -> None:
    """Without the one-step check the default rows of this model let h dip below 0: the run
    reports unsafe steps (exit 1) instead of staying silent."""
    cfg = _write(tmp_path, "unchecked", "mymodels:leash_robot", exact=False)
    cfg.write_text(_circling(cfg.read_text()))
    run = _cli(site, "replay", str(cfg), "--out", str(tmp_path / "o"), "--no-plot",
               cwd=tmp_path)
    summary = json.loads((tmp_path / "o" / "unchecked" / "summary.json").read_text())
    assert summary["unsafe_steps"] > 0
    assert run.returncode == 1
    assert f"unsafe ({summary['unsafe_steps']} steps)" in run.stderr
    checked = _write(tmp_path, "checked", "mymodels:leash_robot", exact=True)
    checked.write_text(_circling(checked.read_text()))
    run = _cli(site, "replay", str(checked), "--out", str(tmp_path / "o"), "--no-plot",
               cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "o" / "checked" / "summary.json").read_text())
    assert summary["unsafe_steps"] == 0 and summary["min_h"] >= -1e-9


@pytest.mark.parametrize(("model", "expect"), [
    ("mymodels:nope", "module 'mymodels' has no attribute 'nope'"),
    ("mymodels:not_a_model", "is a int, not a ModelSpec"),
    ("missing_pkg:f", "cannot import 'missing_pkg'"),
])
def test_bad_references_are_one_line_exit_2(site: Path, tmp_path: Path, model: str,
                                            expect: str) -> None:
    cfg = _write(tmp_path, "bad", model)
    run = _cli(site, "check", str(cfg), cwd=tmp_path)
    assert run.returncode == 2
    assert len(run.stderr.splitlines()) == 1 and "Traceback" not in run.stderr
    assert expect in run.stderr


def test_unknown_model_key_of_a_user_function_is_named(site: Path, tmp_path: Path,
                                                       monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(site))
    cfg = _write(tmp_path, "typo", "mymodels:obstacle_robot")
    cfg.write_text(cfg.read_text().replace("gain = 2.0", "gian = 2.0"))
    with pytest.raises(ConfigError, match=r"model\.gian: unknown key.*did you mean 'gain'"):
        config.load(cfg)
    spec = registry.get("mymodels:obstacle_robot")
    assert [k.name for k in spec.params.keys] == ["gain", "radius", "mu"]
    assert spec.origin == "module mymodels"
