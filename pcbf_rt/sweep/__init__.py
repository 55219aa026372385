"""Validation sweeps: one base config, axes to vary, every case run on a Dask cluster.

    plan = load_sweep("configs/sweeps/acc_campaign.toml")   # reads and checks the file
    result = run_dask(plan, Path("out/acc_campaign"))         # validate, run, write the table

The file format, outputs and resume rules are in docs/sweeps.md. Modules: :mod:`.spec` (the
file), :mod:`.keypath`, :mod:`.values` and :mod:`.expr` (what a key is set to),
:mod:`.cases` (drawing and validating a case), :mod:`.execute` (what a worker does),
:mod:`.table` (journal, Parquet, CSV), :mod:`.engine` (the phases on Dask or in this
process), :mod:`.report` (summary and figures), :mod:`.command` (the CLI).
"""

from __future__ import annotations

from pcbf_rt.sweep.spec import SweepPlan, load_sweep, parse_sweep

__all__ = ["SweepPlan", "load_sweep", "parse_sweep"]
