"""Running a sweep (pcbf_rt/sweep/engine.py): the precheck, both phases, the table, resuming.

Sweeps vary the shipped adaptive-cruise config over a 0.3 s horizon (30 steps a case), so a
case takes milliseconds. ``limits.v_max = 0.001`` makes a case fail (its speed passes the
counted limit within a few steps, while the filter's own v_max stays 4). One sweep also runs on
a one-worker LocalCluster to check that the Dask engine gives the serial engine's table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep.cases import resolve
from pcbf_rt.sweep.engine import SweepError, SweepRun, precheck, run_dask, run_serial
from pcbf_rt.sweep.spec import SweepPlan, parse_sweep

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
MACHINE = {"wall_s", "setup_s", "worker", "pid"}
"""Row fields that depend on the machine or the process, not on the case."""


def _plan(grid: dict[str, list[Any]], random: dict[str, Any] | None = None,
          **sweep: Any) -> SweepPlan:
    data: dict[str, Any] = {"base": "acc_sudden_stop", "grid": grid,
                            "random": {"samples": 1, "scenario.horizon": 0.3, **(random or {})}}
    if sweep:
        data["sweep"] = sweep
    return parse_sweep(data, "s.toml", CONFIGS)


def _case_fields(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k not in MACHINE and not k.startswith("solve_us")}


def test_the_precheck_names_the_first_bad_grid_value_and_uniform_end() -> None:
    precheck(_plan({"model.mu": [0.1, 0.2]}))  # a valid sweep passes
    bad_grid = _plan({"model.mu": [0.1, 0.2], "model.gamma_h": [5.0, 0.5]})
    with pytest.raises(ConfigError) as err:
        precheck(bad_grid)  # gamma_h varies fastest: its second value is case 1
    assert str(err.value).startswith("s.toml: case 1 (model.mu=0.1, model.gamma_h=0.5, "
                                     "scenario.horizon=0.3): model.gamma_h = 0.5: must be ≥ 1")
    bad_end = _plan({"model.mu": [0.1]},
                    {"model.gamma_h": {"dist": "uniform", "low": 0.5, "high": 5.0}})
    with pytest.raises(ConfigError) as err:
        precheck(bad_end)
    assert str(err.value) == ("s.toml: [random] 'model.gamma_h' at its low end 0.5 (with case "
                              "0's other values): model.gamma_h = 0.5: must be ≥ 1")
    # the ends of a start draw are not checked: starts outside the safe set are redrawn
    precheck(_plan({"model.mu": [0.1]},
                   {"initial.x[0]": {"dist": "uniform", "low": -2.0, "high": 2.0}}))


def test_a_serial_sweep_runs_each_config_once_and_writes_its_table(tmp_path: Path) -> None:
    """Two samples of each grid value draw the same config (the horizon is the only random
    entry, a constant): four cases, two runs, two duplicates."""
    plan = _plan({"limits.v_max": [4.0, 0.001]}, {"samples": 2})
    assert plan.cases == 4
    folder = tmp_path / "out"
    result = run_serial(plan, folder, keep=True)
    assert isinstance(result, SweepRun)
    assert (result.cases, result.ran, result.duplicates, result.skipped, result.lost) == (
        4, 2, 2, 0, 0)
    assert result.engine == "serial" and result.workers == 1 and not result.interrupted
    assert result.redraws == (0, 0)
    assert [r["case"] for r in result.rows] == [0, 2]  # each config as its first case
    assert [r["status"] for r in result.rows] == ["pass", "fail"]
    assert [r["limits.v_max"] for r in result.rows] == [4.0, 0.001]
    assert result.rows[1]["violations"] > 0 and result.rows[0]["violations"] == 0
    assert [o.row["key"] for o in result.outcomes] == [r["key"] for r in result.rows]
    table = pq.read_table(folder / "cases.parquet").to_pylist()
    assert [r["key"] for r in table] == [r["key"] for r in result.rows]
    assert list(table[0])[:4] == ["case", "key", "limits.v_max", "scenario.horizon"]
    assert (folder / "cases.csv").is_file() and not (folder / "cases.jsonl").exists()
    # trajectories = "failing": only the failing case's trajectory and config are written
    failing = result.rows[1]["key"]
    assert sorted(p.name for p in (folder / "trajectories").iterdir()) == [f"{failing}.csv"]
    assert sorted(p.name for p in (folder / "cases").iterdir()) == [f"{failing}.toml"]
    lines = (folder / "trajectories" / f"{failing}.csv").read_text().splitlines()
    assert len(lines) == 1 + 31 and lines[0].startswith("t,p,v,")  # t = 0, 0.01, …, 0.3 s
    assert lines[-1].startswith("0.3,")


@pytest.mark.parametrize(("trajectories", "written"), [("all", 2), ("none", 0)])
def test_the_trajectories_option_picks_the_cases_written(tmp_path: Path, trajectories: str,
                                                         written: int) -> None:
    plan = _plan({"limits.v_max": [4.0, 0.001]}, trajectories=trajectories)
    run_serial(plan, tmp_path / "out")
    found = list((tmp_path / "out").glob("trajectories/*.csv"))
    assert len(found) == written
    assert len(list((tmp_path / "out").glob("cases/*.toml"))) == written


def test_resume_skips_the_cases_in_the_table_and_a_new_run_refuses_it(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    first = run_serial(_plan({"model.mu": [0.1, 0.2]}), folder)
    assert first.ran == 2
    with pytest.raises(SweepError, match=rf"^--out {folder}: already holds a sweep table; "
                                         r"pass --resume to continue it"):
        run_serial(_plan({"model.mu": [0.1, 0.2]}), folder)
    more = run_serial(_plan({"model.mu": [0.1, 0.2, 0.3]}), folder, resume=True)
    assert (more.ran, more.skipped) == (1, 2)
    assert [r["model.mu"] for r in more.rows] == [0.1, 0.2, 0.3]
    assert [_case_fields(r) for r in more.rows[:2]] == [_case_fields(r) for r in first.rows]
    again = run_serial(_plan({"model.mu": [0.1, 0.2, 0.3]}), folder, resume=True)
    assert (again.ran, again.skipped) == (0, 3) and len(again.rows) == 3


def test_an_output_path_that_is_a_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "taken"
    path.write_text("x")
    with pytest.raises(SweepError, match=rf"^--out {path}: exists and is not a directory$"):
        run_serial(_plan({"model.mu": [0.1]}), path)


def test_an_invalid_case_stops_the_sweep_before_any_case_runs(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    with pytest.raises(ConfigError, match=r"^s\.toml: case 1 \(model\.mu=-1, "
                                          r"scenario\.horizon=0\.3\): model\.mu = -1\.0: must "
                                          r"be > 0$"):
        run_serial(_plan({"model.mu": [0.1, -1.0]}), folder)
    assert not (folder / "cases.parquet").exists() and not (folder / "cases.jsonl").exists()


def test_redraws_of_every_case_are_summed(tmp_path: Path) -> None:
    plan = _plan({"model.mu": [0.1]},
                 {"samples": 2, "seed": 5,
                  "initial.x[0]": {"dist": "uniform", "low": -2.0, "high": 2.0}})
    result = run_serial(plan, tmp_path / "out")
    each = [resolve(plan, i)[0].redraws_safe for i in range(plan.cases)]
    assert sum(each) > 0 and result.redraws == (sum(each), 0)
    assert [r["redraws_safe"] for r in result.rows] == each


def test_the_dask_engine_gives_the_serial_table(tmp_path: Path) -> None:
    plan = _plan({"limits.v_max": [4.0, 0.001]}, {"samples": 2})
    serial = run_serial(plan, tmp_path / "serial")
    dask = run_dask(plan, tmp_path / "dask", workers=1)
    assert dask.engine.startswith("dask tcp://") and dask.workers == 1
    for field in ("cases", "ran", "duplicates", "skipped", "lost", "redraws", "interrupted"):
        assert getattr(dask, field) == getattr(serial, field), field
    # which of two equal configs' cases a row names depends on the validation order
    same = [{k: v for k, v in _case_fields(r).items() if k != "case"} for r in serial.rows]
    assert [{k: v for k, v in _case_fields(r).items() if k != "case"} for r in dask.rows] == same
    written = [sorted(p.name for p in (tmp_path / run / "trajectories").iterdir())
               for run in ("dask", "serial")]
    assert written[0] == written[1] and len(written[0]) == 1  # the failing config's
