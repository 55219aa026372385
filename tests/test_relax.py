"""The exact-penalty slack relaxation: zero slack and the same solution whenever feasible."""

from __future__ import annotations

import numpy as np
import pytest

from pcbf_rt import SafetyFilter
from pcbf_rt.backends import QpStatus, make_backend
from pcbf_rt.models import acc
from pcbf_rt.relax import SlackQP


# DAQP is the fallback solver. The iterative backends are not used for it: cold on this
# degenerate QP, OSQP and ProxSuite fail on 4 % and 3 % of the sampled steps of this replay
# and PIQP hits its iteration limit on some.
@pytest.mark.parametrize("backend", ["daqp"])
def test_slack_is_zero_on_feasible_steps(backend: str) -> None:
    sc = acc.SCENARIOS["sudden_stop"]
    flt = SafetyFilter(acc.make_model(sc.leader), backend="daqp", dt=0.01)
    relaxed = SlackQP(flt.qp)
    solver = make_backend(backend)
    solver.setup(relaxed)
    x = np.array(sc.x0)
    for i in range(1500):
        t = i * 0.01
        u = flt(x, [1.0], t)
        if i % 10 == 0:
            relaxed.sync()
            solver.reset_warm_start()  # the filter solves the relaxation cold
            assert solver.solve() is QpStatus.SOLVED
            # exact penalty: with w = 1e6 above every multiplier the slack vanishes and the
            # relaxed solution is the PCBF-QP's; 1e-5 is the backend agreement tolerance
            assert relaxed.slack(solver.z) <= 1e-6
            assert abs(solver.z[0] - u[0]) <= 1e-5
        x = flt.predicted_state()


def test_fallback_solver_is_independent_of_the_main_backend() -> None:
    flt = SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader), backend="osqp")
    assert flt.fallback.backend_name == "daqp"
    with pytest.raises(Exception, match="unknown backend"):
        SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader),
                     fallback_backend="nope")
