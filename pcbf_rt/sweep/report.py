"""What a sweep reports: ``summary.json`` and two figures, from the table's rows.

``summary.json``: the counts (cases, passed, failed, errors, run now, skipped, duplicates,
lost, start redraws), the worst cases by min h (with their key values), the engine and
timing, and the machine and package versions.

Figures (matplotlib): ``map.png`` — every case at its values of the one or two map axes,
coloured by min h, failing cases marked; ``latency_ecdf.png`` — per backend, the empirical
distribution over cases of the per-case solver p50 and p99 [µs].
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pcbf_rt.sweep.table import finite

if TYPE_CHECKING:
    from pcbf_rt.sweep.engine import SweepRun
    from pcbf_rt.sweep.spec import SweepPlan

WORST = 10
"""Cases listed as the worst in the summary."""


def summary(plan: SweepPlan, run: SweepRun) -> dict[str, Any]:
    """The ``summary.json`` object."""
    from pcbf_rt.bench.machine import describe, load_average

    rows = run.rows
    status = Counter(r.get("status", "?") for r in rows)
    ranked = sorted(rows, key=lambda r: (math.inf if finite(r.get("min_h")) is None
                                         else float(r["min_h"])))
    worst = [{"case": r["case"], "key": r["key"], "status": r.get("status"),
              "min_h": r.get("min_h"), "violations": r.get("violations"),
              "unsafe_steps": r.get("unsafe_steps"), "non_optimal": r.get("non_optimal"),
              "values": {k: r.get(k) for k in plan.varied}} for r in ranked[:WORST]]
    failing = [{"case": r["case"], "key": r["key"], "status": r.get("status"),
                "error": r.get("error", ""),
                "values": {k: r.get(k) for k in plan.varied}}
               for r in rows if r.get("status") != "pass"][:100]
    machine = describe()
    machine["load_average_end"] = load_average()
    cases_s = run.ran / run.wall_s if run.wall_s > 0 else None
    return {
        "sweep": plan.name, "description": plan.description, "file": plan.source,
        "base": plan.base, "varied": list(plan.varied), "cases": plan.cases,
        "rows": len(rows), "passed": status.get("pass", 0), "failed": status.get("fail", 0),
        "errors": status.get("error", 0), "ran": run.ran, "skipped": run.skipped,
        "duplicates": run.duplicates, "lost": run.lost, "interrupted": run.interrupted,
        "redraws": {"safe_set": run.redraws[0], "require": run.redraws[1]},
        "steps": sum(int(r.get("steps", 0)) for r in rows),
        "min_h": min((h for r in rows if (h := finite(r.get("min_h"))) is not None),
                     default=None),
        "worst": worst, "failing": failing,
        "engine": run.engine, "workers": run.workers,
        "validate_s": round(run.validate_s, 3), "wall_s": round(run.wall_s, 3),
        "cases_per_s": cases_s, "machine": machine,
    }


def write_summary(data: dict[str, Any], path: Path) -> None:
    """Write the summary as indented JSON."""
    path.write_text(json.dumps(data, indent=2, ensure_ascii=False, default=str) + "\n",
                    encoding="utf-8")


def _numeric(values: list[Any]) -> bool:
    return bool(values) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                for v in values)


def _axis_values(rows: list[dict[str, Any]], key: str) -> tuple[list[Any], list[str] | None]:
    """Numbers of an axis, or category positions and their labels."""
    values = [r.get(key) for r in rows]
    if _numeric(values):
        return values, None
    labels = sorted({str(v) for v in values})
    return [labels.index(str(v)) for v in values], labels


def write_figures(plan: SweepPlan, rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """Write ``map.png`` and ``latency_ecdf.png``; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written: list[Path] = []
    ran = [r for r in rows if r.get("status") in ("pass", "fail")]
    if ran and plan.map_axes:
        fig, ax = plt.subplots(figsize=(7.0, 5.0))
        xkey = plan.map_axes[0]
        xs, xlabels = _axis_values(ran, xkey)
        if len(plan.map_axes) > 1:
            ykey = plan.map_axes[1]
            ys, ylabels = _axis_values(ran, ykey)
        else:
            ykey, ylabels = "min h", None
            ys = [finite(r.get("min_h")) or 0.0 for r in ran]
        h = np.array([finite(r.get("min_h")) or 0.0 for r in ran])
        scale = max(float(np.max(np.abs(h))), 1e-12)
        sc = ax.scatter(xs, ys, c=h, cmap="viridis", s=18,
                        norm=matplotlib.colors.SymLogNorm(linthresh=min(1e-6, scale),
                                                          vmin=min(float(h.min()), 0.0),
                                                          vmax=max(float(h.max()), 1e-12)))
        fig.colorbar(sc, ax=ax, label="min h over the run")
        bad = [i for i, r in enumerate(ran) if r.get("status") == "fail"]
        if bad:
            ax.scatter([xs[i] for i in bad], [ys[i] for i in bad], marker="x", color="red",
                       s=40, label=f"failing ({len(bad)})")
            ax.legend(loc="best")
        for labels, setter in ((xlabels, ax.set_xticks), (ylabels, ax.set_yticks)):
            if labels is not None:
                setter(range(len(labels)), labels)
        for values, labels, set_scale in ((xs, xlabels, ax.set_xscale),
                                          (ys, ylabels, ax.set_yscale)):
            pos = [v for v in values if isinstance(v, (int, float)) and v > 0]
            if labels is None and pos and len(pos) == len(values) and max(pos) / min(pos) > 100:
                set_scale("log")
        ax.set_xlabel(xkey)
        ax.set_ylabel(ykey)
        ax.set_title(f"{plan.name}: min h per case ({len(ran)} cases)")
        fig.tight_layout()
        path = folder / "map.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    backends = sorted({str(r.get("backend")) for r in ran})
    if ran:
        fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.0), sharey=True)
        for ax, stat in zip(axes, ("p50", "p99"), strict=True):
            for backend in backends:
                v = np.sort([float(r[f"solve_us.{stat}"]) for r in ran
                             if str(r.get("backend")) == backend
                             and finite(r.get(f"solve_us.{stat}")) is not None])
                if v.size:
                    ax.step(v, np.arange(1, v.size + 1) / v.size, where="post",
                            label=f"{backend} ({v.size})")
            ax.set_xscale("log")
            ax.set_xlabel(f"per-case solver {stat} [µs]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(loc="lower right")
        axes[0].set_ylabel("fraction of cases")
        fig.suptitle(f"{plan.name}: solver latency per backend (ECDF over cases)")
        fig.tight_layout()
        path = folder / "latency_ecdf.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
