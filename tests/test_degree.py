"""Relative degree of barrier pieces: found ("auto"), checked against the declared r, and
checked at the start (the coefficient of u in the chain's last row must not vanish there).

The start check is exercised through the library call and through the real ``pcbf-rt``
command line (a user model module on PYTHONPATH, run in a subprocess).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import pytest

from pcbf_rt import Model, ProblemError, SafetyFilter
from pcbf_rt.symbolic.degree import MAX_DEGREE, check_start

Barrier = Callable[[ca.SX, ca.SX], ca.SX]


def _integrator(order: int, h_of: Barrier, relative_degree: int | str | None,
                k0: float = 1.0) -> Model:
    """A chain of ``order`` integrators x1' = x2, …, x_n' = u with one scalar parameter k
    (k(0) = ``k0``) and the barrier h_of(x, k)."""
    m = Model(f"integrator{order}", mu=1.0, alpha=2.0, alpha_rho=1.0)
    x = m.state(*[f"x{i + 1}" for i in range(order)])
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=k0)
    m.dynamics(ca.vertcat(*[x[i + 1] for i in range(order - 1)], u))
    m.barrier("wall", h_of(x, k), relative_degree=relative_degree)
    m.rho("k_max", 2.0 - k[0])
    return m


def _wall(x: ca.SX, k: ca.SX) -> ca.SX:
    return k[0] - x[0]


def _cubic(x: ca.SX, k: ca.SX) -> ca.SX:
    return k[0] - x[0] ** 3


@pytest.mark.parametrize(("order", "expect"), [(1, 1), (2, 2), (3, 3)])
def test_auto_finds_the_relative_degree_of_an_integrator_chain(order: int, expect: int) -> None:
    """h = k − x1 on n integrators has relative degree n: u appears first in h^(n)."""
    flt = SafetyFilter(_integrator(order, _wall, "auto"), dt=0.01)
    assert flt.layout.piece_degrees == (expect,)
    stated = SafetyFilter(_integrator(order, _wall, expect), dt=0.01)
    assert stated.layout.piece_degrees == (expect,)


def test_a_wrong_relative_degree_is_refused_naming_the_piece() -> None:
    with pytest.raises(ProblemError, match=r"barrier piece 'wall': relative_degree = 1, but u "
                                           r"first appears in derivative 2"):
        SafetyFilter(_integrator(2, _wall, 1), dt=0.01)
    with pytest.raises(ProblemError, match=r"barrier piece 'wall': relative_degree = 3, but u "
                                           r"first appears in derivative 2"):
        SafetyFilter(_integrator(2, _wall, 3), dt=0.01)


def test_a_piece_without_u_in_any_derivative_has_no_relative_degree() -> None:
    """h = k (no x at all): no derivative contains u, for "auto" and for a stated r."""
    with pytest.raises(ProblemError, match=rf"barrier piece 'wall': u does not appear in its "
                                           rf"first {MAX_DEGREE} time derivatives"):
        SafetyFilter(_integrator(2, lambda x, k: k[0] + 0.0 * x[0], "auto"), dt=0.01)
    with pytest.raises(ProblemError, match=r"relative_degree = 2, but u does not appear"):
        SafetyFilter(_integrator(2, lambda x, k: k[0] + 0.0 * x[0], 2), dt=0.01)


def test_an_unset_degree_is_the_papers_first_order_row_unchecked() -> None:
    """Without relative_degree the piece gets the row of eq. 9 (k̇ enters through ∂h/∂k)."""
    flt = SafetyFilter(_integrator(2, _wall, None), dt=0.01)
    assert flt.layout.piece_degrees == (1,)
    assert check_start(_integrator(2, _wall, None), [0.0, 0.0]) == {}


def test_the_start_where_the_input_gain_vanishes_is_refused_naming_the_piece() -> None:
    """h = k − x1³ on a double integrator: L_g L_f h = −3·x1² is 0 at x1 = 0, so the chain's
    last row loses u there; elsewhere the gain is −3·x1² ≠ 0 and the start is accepted."""
    m = _integrator(2, _cubic, 2)
    SafetyFilter(m, dt=0.01)  # symbolically the degree is 2: it compiles
    with pytest.raises(ProblemError, match=r"barrier piece 'wall': L_g L_f h = \[-?0\] at the "
                                           r"start \(x0 = \[0, 0.3\], k0 = \[1\], t = 0\).*"
                                           r"allowed: a start where L_g L_f h ≠ 0"):
        check_start(m, [0.0, 0.3])
    assert check_start(m, [-0.5, 0.0]) == {"wall": 2}
    assert check_start(_integrator(2, _cubic, "auto"), [0.2, 0.0], k0=[1.5]) == {"wall": 2}


def test_start_check_names_a_wrong_dimension() -> None:
    m = _integrator(2, _wall, 2)
    with pytest.raises(ProblemError, match=r"check_start: x0 has 3 entries, the model "
                                           r"'integrator2' 2"):
        check_start(m, [0.0, 0.0, 0.0])
    with pytest.raises(ProblemError, match=r"check_start: k0 has 2 entries"):
        check_start(m, [0.0, 0.0], k0=[1.0, 2.0])


MODULE = '''
import casadi as ca
from pcbf_rt import Model


def cubic_wall(k0: float = 1.0) -> Model:
    """Double integrator kept left of x1³ = k (relative degree 2 except at x1 = 0)."""
    m = Model("cubic_wall", mu=1.0, alpha=2.0, alpha_rho=1.0)
    x = m.state("x1", "x2")
    u = m.input("u", lo=-1.0, hi=1.0)
    k = m.param("k", init=k0)
    m.dynamics(ca.vertcat(x[1], u))
    m.barrier("cubic", k[0] - x[0] ** 3, relative_degree=2, alphas=[2.0])
    m.rho("k_max", 2.0 - k[0])
    return m
'''

CONFIG = '''
[scenario]
name = "cubic"
model = "degree_models:cubic_wall"
horizon = 1.0
dt = 0.01

[initial]
x = [{x1}, 0.0]

[signals.reference]
kind = "constant"
value = 0.0
'''


def _cli(site: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run([sys.executable, "-m", "pcbf_rt", *args], capture_output=True,
                          text=True, cwd=site, env=env, timeout=300)


def test_the_cli_refuses_a_start_where_the_degree_fails_in_one_line(tmp_path: Path) -> None:
    """``pcbf-rt check`` and ``replay`` exit 2 with one line naming the piece; the same model
    started at x1 = −0.5 (gain −0.75) checks and replays (exit 0)."""
    (tmp_path / "degree_models.py").write_text(MODULE)
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG.format(x1="0.0"))
    for command in (["check", str(bad)], ["replay", str(bad), "--no-plot", "--out",
                                          str(tmp_path / "out")]):
        run = _cli(tmp_path, *command)
        assert run.returncode == 2, run.stderr
        lines = run.stderr.splitlines()
        assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
        assert "barrier piece 'cubic': L_g L_f h" in lines[0]
        assert "initial = " in lines[0] and str(bad) in lines[0]
    assert not (tmp_path / "out" / "cubic").exists()
    good = tmp_path / "good.toml"
    good.write_text(CONFIG.format(x1="-0.5"))
    run = _cli(tmp_path, "check", str(good))
    assert run.returncode == 0, run.stderr
    run = _cli(tmp_path, "replay", str(good), "--no-plot", "--out", str(tmp_path / "out"))
    assert run.returncode == 0, run.stderr
