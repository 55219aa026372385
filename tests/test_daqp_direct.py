"""DAQP's C API path (pcbf_rt.backends.daqp_c) against ``daqp.Model``: the same C code on the
same buffers, so whole replays must agree bit for bit (no tolerance)."""

from __future__ import annotations

from importlib.metadata import version

import numpy as np
import pytest

from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.daqp_ import DaqpBackend
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.models import acc, lmi

SCENARIOS = {
    "acc_sudden_stop": (lambda: acc.make_model(acc.SCENARIOS["sudden_stop"].leader), 0.01, 1500,
                        lambda t: 1.0),
    "lmi_double_integrator": (lmi.make_model, 0.005, 500, lmi.reference().value),
}


def test_direct_path_is_available_for_the_installed_daqp() -> None:
    """The mirrored struct layouts are those of the DAQP this project installs."""
    assert version("daqp") in daqp_c.SUPPORTED, (
        f"daqp {version('daqp')} has no mirrored layout; check csrc/include/types.h of that "
        f"version and extend daqp_c.SUPPORTED")
    assert daqp_c.available()
    flt = SafetyFilter(acc.make_model(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    assert isinstance(flt.backend, DaqpBackend) and flt.backend.direct


def _replay(name: str, direct: bool) -> tuple[np.ndarray, np.ndarray, list[int]]:
    make, dt, steps, ref = SCENARIOS[name]
    flt = SafetyFilter(make(), backend=DaqpBackend(direct=direct), dt=dt)
    assert flt.backend.direct is direct
    x = np.zeros(2)
    us, ks, its = [], [], []
    for i in range(steps):
        u = flt(x, ref(i * dt), i * dt)
        us.append(u.copy())
        ks.append(flt.k)
        its.append(flt.last.iterations if flt.last else -1)
        x = flt.predicted_state()
    return np.array(us), np.array(ks), its


@pytest.mark.parametrize("name", ["acc_sudden_stop", "lmi_double_integrator"])
def test_direct_and_model_paths_agree_bit_for_bit(name: str) -> None:
    """Every u, k and iteration count of a whole replay is identical on both paths."""
    u_c, k_c, it_c = _replay(name, direct=True)
    u_m, k_m, it_m = _replay(name, direct=False)
    assert np.array_equal(u_c, u_m)
    assert np.array_equal(k_c, k_m)
    assert it_c == it_m


def test_workspace_rejects_buffers_it_cannot_alias() -> None:
    """A non-contiguous or non-float64 buffer is refused before DAQP sees it."""
    H, f, A = np.eye(2), np.zeros(2), np.eye(2)
    lo, hi, z = np.full(2, -1.0), np.full(2, 1.0), np.zeros(2)
    with pytest.raises(RuntimeError, match="C-contiguous float64"):
        daqp_c.DaqpWorkspace(H, f, np.asfortranarray(np.ones((2, 2))), hi, lo, z,
                             iter_limit=10, primal_tol=1e-8, time_limit=0.0)
    with pytest.raises(RuntimeError, match="C-contiguous float64"):
        daqp_c.DaqpWorkspace(H, f, A, hi, lo, np.zeros(2, dtype=np.float32),
                             iter_limit=10, primal_tol=1e-8, time_limit=0.0)
    ws = daqp_c.DaqpWorkspace(H, np.array([-4.0, 0.0]), A, hi, lo, z, iter_limit=10,
                              primal_tol=1e-8, time_limit=0.0)
    assert ws.solve() == 1 and np.allclose(z, [1.0, 0.0])  # min (z1 − 2)² + z2², |z| ≤ 1
    ws.close()
    ws.close()  # idempotent
