"""Fault injection for tests: a backend wrapper that fails on chosen solves.

This wraps a *real* backend (no solver is mocked): on the chosen solve indices it returns an
error status, corrupts the solution with NaN, returns a point violating a row with a success
status, raises inside the solve, or sleeps. It exists
only to test the filter's failure semantics and says so.
"""

from __future__ import annotations

import time

import numpy as np

from pcbf_rt.backends.base import Backend, QpStatus, make_backend


class FakeClock:
    """A clock that only moves when told to (for deadline tests independent of load)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class FaultyBackend(Backend):
    """FAULT INJECTION: delegates to ``inner`` except on ``fail_at`` solve indices."""

    def __init__(self, inner: str, fail_at: set[int], mode: str, sleep: float = 0.005,
                 clock: FakeClock | None = None) -> None:
        self.inner = make_backend(inner)
        super().__init__(self.inner.options)
        self.name = f"faulty:{inner}"
        self.fail_at, self.mode, self.sleep, self.clock = fail_at, mode, sleep, clock
        self.calls = 0
        self.resets = 0

    def _setup(self, qp) -> None:
        self.inner.setup(qp)

    def _solve(self) -> QpStatus:
        self.calls += 1
        fault = self.calls in self.fail_at
        if fault and self.mode == "exception":
            raise RuntimeError("injected solver crash")
        if fault and self.mode == "status":
            return QpStatus.ERROR
        if fault and self.mode == "slow":  # on an injected clock if there is one
            if self.clock is not None:
                self.clock.now += self.sleep
            else:
                time.sleep(self.sleep)
        status = self.inner.solve()
        self.iterations = self.inner.iterations
        self.z[:] = self.inner.z
        if fault and self.mode == "nan":
            self.z[0] = np.nan
        if fault and self.mode == "violate":
            self.z[0] += 10.0  # breaks |u| ≤ u_max while reporting success
        return status

    def reset_warm_start(self) -> None:
        self.resets += 1
        self.inner.reset_warm_start()
