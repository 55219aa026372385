"""The latency and scaling figures of a results document (matplotlib, Agg)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def ecdf_figure(doc: dict[str, Any], path: Path, raw: dict[tuple[str, str], Any]) -> None:
    """Latency ECDF per scenario (log-x), one line per method, deadlines marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(r["scenario"] for r in doc["results"]))
    cols = 2 if len(scenarios) > 1 else 1
    rows = math.ceil(len(scenarios) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(8.6 * cols, 5.0 * rows), squeeze=False)
    styles = {"pcbf_rt": "-", "floor": "-", "qpsolvers": "--", "cvxpy": ":", "sdp": "-."}
    for ax, sc in zip(axes.flat, scenarios, strict=False):
        names = [r["method"] for r in doc["results"] if r["scenario"] == sc]
        seen: dict[str, int] = {}
        for name in names:
            family = name.split(":")[0]
            i = seen[family] = seen.get(family, -1) + 1
            us = np.sort(np.asarray(raw[(sc, name)], dtype=float) / 1e3)
            y = np.arange(1, us.size + 1) / us.size
            color = ("black", "0.55")[i % 2] if family == "floor" else f"C{i % 10}"
            ax.step(us, y, where="post", ls=styles.get(family, "-"), color=color,
                    lw=2.0 if family in ("pcbf_rt", "floor") else 1.3, label=name)
        for limit, text in ((100.0, "10 kHz"), (1000.0, "1 kHz")):
            ax.axvline(limit, color="0.5", lw=0.8, ls=":")
            ax.text(limit, 1.01, text, color="0.4", fontsize=8, ha="center")
        ax.set_xscale("log")
        ax.set_ylim(0.0, 1.06)
        ax.set_xlabel("filter call latency [µs] (log)")
        ax.set_ylabel("fraction of calls ≤ latency")
        ax.set_title(sc, pad=14)
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    for ax in list(axes.flat)[len(scenarios):]:
        ax.set_visible(False)
    m = doc["machine"]
    fig.suptitle(f"pcbf_rt latency ECDF — {m['cpu_model']}, {m['cores']} cores, "
                 f"Python {m['python']}", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scaling_figure(doc: dict[str, Any], path: Path) -> None:
    """p50 (solid) and p99 (dashed) against problem size per axis and backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = [r for r in doc["scaling"] if "p50_us" in r]
    axes_names = list(dict.fromkeys(r["axis"] for r in recs))
    fig, axes = plt.subplots(1, len(axes_names), figsize=(5.2 * len(axes_names), 4.4),
                             squeeze=False)
    labels = {"pieces": "barrier pieces", "params": "parameter dimension n_k",
              "lmi": "LMI size r"}
    for ax, axis in zip(axes.flat, axes_names, strict=True):
        for i, b in enumerate(dict.fromkeys(r["backend"] for r in recs)):
            pts = sorted((r["size"], r["p50_us"], r["p99_us"]) for r in recs
                         if r["axis"] == axis and r["backend"] == b)
            xs = [p[0] for p in pts]
            color = f"C{i}"
            ax.plot(xs, [p[1] for p in pts], "-o", ms=3, color=color, label=f"{b} p50")
            ax.plot(xs, [p[2] for p in pts], "--", color=color, alpha=0.6, label=f"{b} p99")
        cross = doc["crossover"]["p50_us"][axis]["crossover_size"]
        ax.set_title(f"{labels.get(axis, axis)} — crossover: {cross or 'none'}")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel(labels.get(axis, axis))
        ax.set_ylabel("filter call [µs]")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
