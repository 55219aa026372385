"""A wheel install (not a source checkout) still lists and replays the shipped configs by name.

Builds the wheel with pip, installs it without dependencies into a fresh virtual environment
that borrows this environment's packages (numpy, the solvers) through a ``.pth`` path line —
which does not run the editable install's finder, so ``pcbf_rt`` comes from the wheel — and
runs the installed ``pcbf-rt`` there from a folder without ``configs/``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout)
    assert p.returncode == 0, (cmd, p.stdout[-2000:], p.stderr[-2000:])
    return p


@pytest.mark.long  # a wheel build and a fresh environment (≈ 20 s)
def test_wheel_install_finds_the_shipped_configs(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels),
          str(ROOT)], cwd=tmp_path)
    (wheel,) = wheels.glob("pcbf_rt-*.whl")
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp_path).stdout.strip())
    (site / "borrowed.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)], cwd=tmp_path)
    where = _run([str(py), "-c", "import pcbf_rt; print(pcbf_rt.__file__)"], cwd=tmp_path)
    assert where.stdout.strip().startswith(str(site)), where.stdout  # the wheel, not ROOT

    work = tmp_path / "work"
    work.mkdir()
    listing = _run([str(env_dir / "bin" / "pcbf-rt"), "list"], cwd=work).stdout
    assert str(env_dir / "share" / "pcbf_rt" / "configs") in listing, listing
    shipped = sorted(p.stem for p in (ROOT / "configs").glob("*.toml"))
    for name in shipped:
        assert name in listing, (name, listing)
    _run([str(env_dir / "bin" / "pcbf-rt"), "replay", "acc_sudden_stop", "--no-plot",
          "--quiet", "--out", "out"], cwd=work)
    summary = json.loads((work / "out" / "acc_sudden_stop" / "summary.json").read_text())
    assert summary["status_counts"] == {"optimal": summary["steps"]}, summary
    assert not any(summary["violations"].values()), summary
