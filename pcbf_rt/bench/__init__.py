"""Latency benchmark harness: ``pcbf-rt bench``, ``python benchmarks/bench.py``.

Modules: :mod:`~pcbf_rt.bench.cli` (options), :mod:`~pcbf_rt.bench.runner` (parent process:
plan, workers, pooling), :mod:`~pcbf_rt.bench.measure` (the timing worker),
:mod:`~pcbf_rt.bench.scenarios` and :mod:`~pcbf_rt.bench.problems` (what is replayed),
:mod:`~pcbf_rt.bench.methods` (what is compared), the hand-written floors and baselines
:mod:`~pcbf_rt.bench.hand_acc`, :mod:`~pcbf_rt.bench.hand_lmi`,
:mod:`~pcbf_rt.bench.hand_examples` and :mod:`~pcbf_rt.bench.hand_point_robot` (with cbfpy's
own filter) on the shared loop of :mod:`~pcbf_rt.bench.hand_base`,
:mod:`~pcbf_rt.bench.daqp_alone` (DAQP's own time on a replay's QPs, timed in C),
:mod:`~pcbf_rt.bench.alloc` (tracemalloc), :mod:`~pcbf_rt.bench.synthetic` and
:mod:`~pcbf_rt.bench.scaling` (growing problems), :mod:`~pcbf_rt.bench.compile_time` (the
native engine's builds), :mod:`~pcbf_rt.bench.stats`, :mod:`~pcbf_rt.bench.targets`,
:mod:`~pcbf_rt.bench.report` with :mod:`~pcbf_rt.bench.tables` and
:mod:`~pcbf_rt.bench.figures`, :mod:`~pcbf_rt.bench.machine`. Documented in
``docs/benchmarks.md``.
"""

from pcbf_rt.bench.cli import main

__all__ = ["main"]
