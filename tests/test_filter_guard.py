"""The filter's ``guard`` switch (SafetyFilter argument and property; docs/sampled.md).

Model: ẋ = u, h = k − x, ρ = 1 − k² with α_ρ = 10 and dt = 0.1, one-step check off, so the
Euler ρ row alone lets k⁺ cross ρ = 0 (ρ is concave along the k-step). With the guard on, the
step is backtracked (guard_scale < 1) and ρ ≥ −τ at every sample (τ = flt.guard_tol); with it
off, the k-step is never scaled (guard_scale = 1 exactly) and ρ falls below −1e-4, far beyond
rounding or the solver's accuracy.
"""

from __future__ import annotations

import numpy as np
from test_guard import _curved

from pcbf_rt import SafetyFilter, StepStatus


def _run(flt: SafetyFilter, steps: int, t0: float = 0.0, x0: float = 0.0):
    x = np.array([x0])
    out = []
    for i in range(steps):
        flt(x, [1.0], t0 + i * 0.1)
        out.append(flt.last)
        x = flt.predicted_state()
    return out, float(x[0])


def _rho_next(rec) -> float:
    return 1.0 - float(rec.k_next[0]) ** 2


def test_without_the_guard_the_k_step_is_never_backtracked() -> None:
    off = SafetyFilter(_curved(), dt=0.1, guard=False, sample_exact=False)
    assert off.guard is False
    recs, _ = _run(off, 40)
    assert all(r.guard_scale == 1.0 for r in recs)
    assert min(_rho_next(r) for r in recs) < -1e-4
    assert any(r.status is StepStatus.UNSAFE for r in recs)
    on = SafetyFilter(_curved(), dt=0.1, sample_exact=False)
    assert on.guard is True
    guarded, _ = _run(on, 40)
    assert any(r.guard_scale < 1.0 for r in guarded)
    assert min(_rho_next(r) for r in guarded) >= -on.guard_tol
    assert all(r.status is StepStatus.OPTIMAL for r in guarded)
    # the first backtracked step: same sample, same QP answer, only the k-step differs
    i = next(j for j, r in enumerate(guarded) if r.guard_scale < 1.0)
    assert _rho_next(recs[i]) < -on.guard_tol <= _rho_next(guarded[i])
    assert recs[i].k.tolist() == guarded[i].k.tolist()


def test_the_guard_can_be_switched_between_steps() -> None:
    flt = SafetyFilter(_curved(), dt=0.1, sample_exact=False)
    flt.guard = False
    assert flt.guard is False
    first, x = _run(flt, 40)
    assert all(r.guard_scale == 1.0 for r in first)
    assert min(_rho_next(r) for r in first) < -1e-4  # k left D_ρ
    flt.guard = True
    assert flt.guard is True
    flt.reset([0.999])  # back inside D_ρ, near its edge; the switch survives a reset
    assert flt.guard is True
    second, _ = _run(flt, 30, t0=4.0, x0=x)
    assert all(_rho_next(r) >= -flt.guard_tol for r in second)
    assert any(r.guard_scale < 1.0 for r in second)
    assert all(r.status is StepStatus.OPTIMAL for r in second)

