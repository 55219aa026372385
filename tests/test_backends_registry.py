"""The backend registry (pcbf_rt/backends/registry.py): names to backends, options passed on."""

from __future__ import annotations

import pytest

from pcbf_rt import BackendError, SolverOptions
from pcbf_rt.backends import registry


@pytest.mark.parametrize("name", [*registry.NAMES, "qpsolvers:quadprog"])
def test_each_name_creates_its_backend_with_the_options(name: str) -> None:
    options = SolverOptions(eps=1e-7, max_iter=50)
    be = registry.create(name, options)
    assert be.name == name and be.options is options


def test_default_options() -> None:
    assert registry.create("daqp").options == SolverOptions()


@pytest.mark.parametrize(("name", "message"), [
    ("DAQP", r"^unknown backend 'DAQP'; allowed: daqp, osqp, proxsuite, piqp, "
             r"qpsolvers:<solver>$"),
    ("qpsolver:osqp", r"^unknown backend 'qpsolver:osqp'"),
    ("qpsolvers:", r"^qpsolvers solver '' is not available; installed: .*quadprog"),
    ("qpsolvers:gurobi", r"^qpsolvers solver 'gurobi' is not available; installed: "),
])
def test_unknown_names_list_what_is_allowed(name: str, message: str) -> None:
    with pytest.raises(BackendError, match=message):
        registry.create(name)
