"""The backend protocol (pcbf_rt/backends/base.py): options, creation, solve and verify.

The tiny QP min (u − 0.3)² + k̇² s.t. u ≥ lo_u, u ≤ hi_u has the minimiser u = clip(0.3);
every compiled backend must reach it (1e-6: OSQP's and PIQP's accuracy at default eps), and a
"solved" answer moved outside its rows must fail the verification.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKENDS

from pcbf_rt import BackendError, SafetyFilter, SolverOptions
from pcbf_rt.backends import QpStatus, make_backend
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.inputs import InputPolytope, InputRows
from pcbf_rt.models import acc


@pytest.mark.parametrize(("kw", "message"), [
    ({"eps": 0.0}, "solver option eps must be finite and > 0, got 0.0"),
    ({"eps": float("nan")}, "solver option eps must be finite and > 0, got nan"),
    ({"max_iter": 0}, "solver option max_iter must be a positive integer, got 0"),
    ({"max_iter": 10.0}, "solver option max_iter must be a positive integer, got 10.0"),
    ({"time_limit": -1.0}, r"solver option time_limit must be ≥ 0 \[s\], got -1.0"),
    ({"time_limit": float("inf")}, r"solver option time_limit must be ≥ 0 \[s\], got inf"),
])
def test_bad_options_name_the_option_and_value(kw: dict, message: str) -> None:
    with pytest.raises(BackendError, match=f"^{message}$"):
        SolverOptions(**kw)


def _qp(lo_u: float, hi_u: float) -> CompiledQP:
    layout = Layout(n_x=1, n_u=1, n_k=1, n_kd=1)
    rows = InputRows(InputPolytope(np.array([[1.0]]), np.array([lo_u]), np.array([hi_u])))
    qp = CompiledQP(layout, [rows], np.eye(1), 1.0, np.eye(1))
    qp.q[0] = -2.0 * 0.3
    return qp


@pytest.mark.parametrize("name", BACKENDS)
def test_every_backend_solves_and_follows_changed_bounds(name: str) -> None:
    qp = _qp(-1.0, 1.0)
    be = make_backend(name)
    be.setup(qp)
    assert be.name == name and be.solve() is QpStatus.SOLVED and be.error == ""
    assert abs(be.z[0] - 0.3) <= 1e-6 and abs(be.z[1]) <= 1e-6
    qp.hi[0] = 0.1  # the same QP object, new bound: the warm-started solver must see it
    assert be.solve() is QpStatus.SOLVED and abs(be.z[0] - 0.1) <= 1e-6


def test_verify_rejects_an_answer_outside_its_rows() -> None:
    qp = _qp(-1.0, 1.0)
    be = make_backend("daqp")
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    qp.hi[0] = 0.2  # the answer u = 0.3 now lies 0.1 outside, far beyond verify_tol = 1e-6
    assert be.verify() is QpStatus.ERROR
    assert be.error == "solution violates row 0 ('inputs') by 0.1"
    off = make_backend("daqp", SolverOptions(verify_tol=0.0))  # 0 disables the check
    off.setup(_qp(-1.0, 1.0))
    assert off.solve() is QpStatus.SOLVED
    off.qp.hi[0] = 0.2
    assert off.verify() is QpStatus.SOLVED


def test_a_backend_instance_is_used_as_given() -> None:
    be = make_backend("osqp", SolverOptions(eps=1e-10))
    sc = acc.SCENARIOS["constant_speed_leader"]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=be, dt=0.01, engine="python")
    assert flt.backend is be and flt.backend_name == "osqp"
    flt(np.array(sc.x0), [1.0], 0.0)
    assert flt.last.status.value == "optimal"
