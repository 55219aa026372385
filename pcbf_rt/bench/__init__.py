"""Latency benchmark harness (issue 4): ``pcbf-rt bench``, ``python benchmarks/bench.py``.

Modules: :mod:`~pcbf_rt.bench.cli` (options), :mod:`~pcbf_rt.bench.runner` (parent process:
plan, workers, pooling), :mod:`~pcbf_rt.bench.measure` (the timing worker),
:mod:`~pcbf_rt.bench.scenarios`, :mod:`~pcbf_rt.bench.methods` (what is compared),
:mod:`~pcbf_rt.bench.hand_acc` / :mod:`~pcbf_rt.bench.hand_lmi` (hand-written floors and
baselines), :mod:`~pcbf_rt.bench.breakdown` (where one call's time goes),
:mod:`~pcbf_rt.bench.alloc` (tracemalloc), :mod:`~pcbf_rt.bench.synthetic` and
:mod:`~pcbf_rt.bench.scaling` (growing problems), :mod:`~pcbf_rt.bench.stats`,
:mod:`~pcbf_rt.bench.report`, :mod:`~pcbf_rt.bench.machine`. Documented in
``docs/benchmarks.md``.
"""

from pcbf_rt.bench.cli import main

__all__ = ["main"]
