"""Export a scenario's safety filter as a standalone C library (docs/export.md).

:func:`export` writes a folder that builds with a plain ``make`` and runs with no Python,
CasADi or NumPy:

* the native engine's runtime (``csrc/``, copied) and the model's evaluation as CasADi
  generates it for the native engine (``model.c``);
* ``pcbf_filter.h`` (the API) and ``pcbf_filter.c`` (the filter's data, read from the
  filter bound to the native engine by :class:`~pcbf_rt.native.export_data.Image`, then
  ``filter.c``, the API's code);
* products that round as NumPy's OpenBLAS (``blas.c``), DAQP workspaces allocated once
  (``workspace.c``) and the slack policy in C (``fallback.c``);
* ``replay.c`` with the scenario's inputs as generated C (``scenario.c``,
  :mod:`pcbf_rt.native.export_scenario`) and a ``Makefile``; DAQP's C sources come from the
  folder the user names (``make DAQP_DIR=…``).

The exported filter is the one ``pcbf-rt replay --backend daqp`` runs: a config naming
another backend is exported with DAQP. What cannot be exported is refused with
:class:`ExportError` naming why: a model of Python callables (the runtime needs a symbolic
model), the ``hold`` policy (its LP is solved by HiGHS in Python), scenario inputs that are
not CasADi expressions, or a filter the native engine cannot run here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import shutil
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from string import Template
from typing import TYPE_CHECKING

from pcbf_rt.errors import PcbfError
from pcbf_rt.native.codegen import RUNTIME_FILES, model_source, runtime_dir
from pcbf_rt.native.export_data import MODEL_PREFIX, Image, ImageError, c_double, filter_source
from pcbf_rt.native.export_scenario import TraceError, inputs_function, scenario_sources

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario
    from pcbf_rt.filter import SafetyFilter

EXPORT_FILES = ("blas.c", "blas_gemv.c", "workspace.c", "fallback.c", "filter.c", "replay.c",
                "malloc_count.c", "Makefile")
"""Files of ``csrc/export/`` copied into every export."""


class ExportError(PcbfError):
    """The scenario's filter cannot be exported (the message says why)."""


@dataclass(frozen=True, slots=True)
class Exported:
    """What :func:`export` wrote.

    Attributes:
        directory: The folder.
        files: The files written, by name.
        scenario: The scenario's name.
        note: A remark on what differs from the config ('' if nothing does).
    """

    directory: Path
    files: tuple[str, ...]
    scenario: str
    note: str


def _names(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "(none)"


def _filter(scenario: Scenario) -> SafetyFilter:
    """The scenario's filter on the native engine (what the export mirrors)."""
    data = dict(scenario.data)
    data["filter"] = {**scenario.data["filter"], "engine": "native"}
    try:
        return dataclasses.replace(scenario, data=data).make_filter()
    except PcbfError as exc:
        raise ExportError(f"the export mirrors the native engine: {exc}") from None


def _header(scenario: Scenario, flt: SafetyFilter) -> str:
    L = flt.layout
    template = Template((runtime_dir() / "export" / "pcbf_filter.h.in").read_text("utf-8"))
    return template.substitute(
        scenario=scenario.name, version=version("pcbf_rt"), model=scenario.model.name,
        dt=f"{flt.dt:g}", dt_c=c_double(flt.dt), states=_names(L.state_names),
        params=_names(L.param_names), inputs=_names(L.input_names),
        measured=_names(L.measured_names), pieces=_names(L.piece_names),
        rho=_names(L.rho_names), reports=_names(flt.report_names), nx=L.n_x, nu=L.n_u,
        nk=L.n_k, nkd=L.n_kd, nw=L.n_w, npieces=len(L.piece_names), nrho=len(L.rho_names),
        nreports=len(flt.report_names))


def _columns(flt: SafetyFilter, signals: tuple[str, ...]) -> tuple[list[str], bool]:
    """trajectory.csv's columns for this filter, and whether it has a composite h."""
    from pcbf_rt.outputs import columns
    from pcbf_rt.stepper import Trajectory

    cols = columns(Trajectory.empty(flt, 1, signals))
    L = flt.layout
    plain = (1 + L.n_x + L.n_k + L.n_w + len(signals) + 2 * L.n_u + len(L.piece_names)
             + len(L.rho_names) + len(flt.report_names) + 3)
    return cols, len(cols) == plain + 1


def unsupported(scenario: Scenario) -> str | None:
    """Why ``scenario``'s filter cannot be exported (None if it can)."""
    from pcbf_rt.symbolic.model import Model

    if not isinstance(scenario.problem, Model):
        return (f"model {scenario.model.name!r} is plain Python callables; the export needs a "
                f"symbolic pcbf_rt.Model")
    if scenario.data["filter"]["infeasible"] == "hold":
        return ("filter.infeasible = \"hold\" solves an LP with HiGHS in Python; the export "
                "implements \"slack\" and \"raise\"")
    return None


def export(scenario: Scenario, out_dir: str | Path) -> Exported:
    """Write ``scenario``'s filter and replay as a standalone C library into ``out_dir``.

    Args:
        scenario: A validated scenario (:func:`pcbf_rt.config.load`).
        out_dir: The folder (created if needed; files of an earlier export are replaced).

    Returns:
        What was written.

    Raises:
        ExportError: Why the filter cannot be exported (module doc), or the folder cannot be
            written.
    """
    why = unsupported(scenario)
    if why is not None:
        raise ExportError(why)
    note = ""
    if scenario.backend != "daqp":
        note = f"filter.backend = {scenario.backend!r}: the exported filter solves with DAQP"
        scenario = scenario.with_overrides(backend="daqp")
    try:
        fn, signals = inputs_function(scenario)
    except TraceError as exc:
        raise ExportError(str(exc)) from None
    flt = _filter(scenario)
    try:
        image = Image(flt)
    except ImageError as exc:
        raise ExportError(str(exc)) from None
    model = model_source(flt)
    model_text = ('#define PCBF_DIGEST "' + model.digest + '"\n'
                  + model.text.replace(model.prefix, MODEL_PREFIX))
    cols, composite = _columns(flt, signals)
    scenario_c, scenario_h = scenario_sources(scenario, fn, cols, composite, flt.safe_tol)
    title = (f"The safety filter of scenario {scenario.name!r} ({scenario.source}), exported "
             f"by pcbf_rt {version('pcbf_rt')}.")
    digest = hashlib.sha256(model.digest.encode())
    digest.update(repr((image.cfg, image.params, image.mem.tobytes())).encode())
    generated = {
        "pcbf_filter.h": _header(scenario, flt),
        "pcbf_filter.c": filter_source(flt, image, digest.hexdigest()[:32], title),
        "model.c": model_text, "scenario.c": scenario_c, "scenario.h": scenario_h,
    }
    folder = Path(out_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for name in RUNTIME_FILES:
            shutil.copyfile(runtime_dir() / name, folder / name)
        for name in EXPORT_FILES:
            shutil.copyfile(runtime_dir() / "export" / name, folder / name)
        for name, text in generated.items():
            (folder / name).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ExportError(f"cannot write {exc.filename or folder}: {exc.strerror}") from None
    files = (*RUNTIME_FILES, *EXPORT_FILES, *generated)
    return Exported(folder, tuple(sorted(files)), scenario.name, note)
