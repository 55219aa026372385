"""The Markdown report and the figures of a results document."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def _f(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, float):
        if v == 0.0:
            return "0"
        if abs(v) >= 1000:
            return f"{v:,.0f}"
        if abs(v) < 1e-3:
            return f"{v:.1e}"
        return f"{v:.{digits}g}"
    return str(v)


def _pct(v: Any) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.3g} %"


def results_table(results: list[dict[str, Any]], scenario: str) -> list[str]:
    """The per-method latency table of one scenario."""
    lines = ["| method | n | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs | mean µs | "
             "miss 1 kHz | miss 10 kHz | p50 / floor | max abs Δu vs pcbf_rt:daqp | "
             "max abs u − u_SDP | non-opt. / failed |",
             "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for r in results:
        if r["scenario"] != scenario:
            continue
        lines.append(
            f"| `{r['method']}` | {r['n']} | {_f(r['p50_us'])} | {_f(r['p90_us'])} | "
            f"{_f(r['p99_us'])} | {_f(r['p999_us'])} | {_f(r['max_us'])} | "
            f"{_f(r['mean_us'])} | {_pct(r['miss_1khz'])} | {_pct(r['miss_10khz'])} | "
            f"{_f(r.get('p50_over_floor'))} | {_f(r.get('max_abs_du_ref'))} | "
            f"{_f(r.get('max_abs_du_sdp'))} | {r['non_optimal']} / {r['failures']} |")
    return lines


def targets_table(targets: list[dict[str, Any]]) -> list[str]:
    """The latency targets: value, limit, met or missed by how much."""
    lines = ["| scenario | target | measured | per repeat | met | missed by |",
             "|---|---|--:|---|---|--:|"]
    for t in targets:
        runs = ", ".join(_f(v) for v in t["per_repeat"])
        miss = "–" if t["missed_by_factor"] is None else f"{t['missed_by_factor']:.2f}×"
        lines.append(f"| {t['scenario']} | {t['description']} | {_f(t['value'])} | {runs} | "
                     f"{'yes' if t['met'] else '**no**'} | {miss} |")
    return lines


def alloc_table(alloc: list[dict[str, Any]]) -> list[str]:
    """The tracemalloc results."""
    lines = ["| loop | method | calls | baseline B | end B | growth B | growth outside the "
             "harness B | slope B / 10⁴ calls | peak B | non-opt. |",
             "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for a in alloc:
        lines.append(f"| {a['scenario']} | `{a['method']}` | {a['calls']:,} | "
                     f"{a['traced_bytes_baseline']:,} | {a['traced_bytes_end']:,} | "
                     f"{a['growth_bytes']:,} | {a['growth_outside_harness_bytes']:,} | "
                     f"{_f(a['slope_bytes_per_1e4_calls'])} | "
                     f"{a['traced_peak']:,} | {a['non_optimal_steps']} |")
    for a in alloc:
        top = "; ".join(f"{t['where']} {t['size_diff']:+,} B ({t['count_diff']:+} blocks)"
                        for t in a["top_growth"][:3])
        lines.append(f"\nLargest traced differences, {a['scenario']}: {top or 'none'}.")
    return lines


def scaling_table(records: list[dict[str, Any]], cross: dict[str, Any]) -> list[str]:
    """p50 / p99 per (axis, size, backend) and the crossover per axis."""
    backends = list(dict.fromkeys(r["backend"] for r in records))
    head = " | ".join(f"{b} p50 / p99 µs" for b in backends)
    lines = [f"| axis | size | rows × n_z | {head} | OSQP / best dense (p50) | "
             "solver share of p50 (daqp) | non-optimal steps |",
             "|---|--:|---|" + "--:|" * len(backends) + "--:|--:|---|"]
    for axis in dict.fromkeys(r["axis"] for r in records):
        ratio = {q["size"]: q for q in cross["p50_us"][axis]["per_size"]}
        for size in sorted({r["size"] for r in records if r["axis"] == axis}):
            at = {r["backend"]: r for r in records if r["axis"] == axis and r["size"] == size}
            any_r = next(iter(at.values()))
            cells = " | ".join(f"{_f(at[b]['p50_us'])} / {_f(at[b]['p99_us'])}"
                               if b in at else "–" for b in backends)
            q = ratio.get(size)
            d = at.get("daqp")
            share = "–" if d is None else f"{100 * d['solver_p50_us'] / d['p50_us']:.0f} %"
            mark = " (ext.)" if any_r.get("extended") else ""
            bad = ", ".join(f"{b} {at[b]['non_optimal']}" for b in backends
                            if b in at and at[b]["non_optimal"]) or "0"
            lines.append(f"| {axis} | {size}{mark} | {any_r['rows']} × {any_r['n_z']} | {cells} "
                         f"| {_f(q['osqp_over_best_dense']) if q else '–'} | {share} | {bad} |")
    return lines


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

    recs = doc["scaling"]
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


def summary_table(results: list[dict[str, Any]]) -> list[str]:
    """Methods × scenarios, each cell p50 / p99 in µs."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in results))
    methods = list(dict.fromkeys(r["method"] for r in results))
    cell = {(r["scenario"], r["method"]): r for r in results}
    lines = ["| method | " + " | ".join(scenarios) + " |",
             "|---|" + "--:|" * len(scenarios)]
    for m in methods:
        cells = [f"{_f(cell[(s, m)]['p50_us'])} / {_f(cell[(s, m)]['p99_us'])}"
                 if (s, m) in cell else "–" for s in scenarios]
        lines.append(f"| `{m}` | " + " | ".join(cells) + " |")
    return lines


def _machine_lines(doc: dict[str, Any]) -> list[str]:
    return [*machine_lines(doc["machine"]), _code_line(doc)]


def machine_lines(m: dict[str, Any]) -> list[str]:
    """Markdown bullet lines for a :func:`pcbf_rt.bench.machine.describe` record.

    Args:
        m: The ``machine`` object (CPU, cores, Python, NumPy/BLAS, versions, git, load).
    """
    blas = m.get("blas", {}).get("blas") or {}
    ver = ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    env = ", ".join(f"{k}={v}" for k, v in m["env"].items() if v is not None) or "none set"
    git = m.get("git", {})
    return [f"- CPU: {m['cpu_model']}, {m['cores']} cores (hypervisor: {m.get('hypervisor')}, "
            f"AVX2 {m.get('avx2')}, AVX-512 {m.get('avx512f')}), {m['platform']}",
            f"- Python {m['python']}; NumPy {m['blas']['numpy']} with BLAS "
            f"{blas.get('name', '?')} {blas.get('version', '')}; threadpools: "
            f"{m['blas'].get('threadpools')}",
            f"- versions: {ver}",
            f"- environment: {env}",
            f"- git: {git.get('commit')} (tracked files modified: {git.get('dirty')})",
            f"- load average (1, 5, 15 min): start {m.get('load_average_start')}, end "
            f"{m.get('load_average_end')}"]


def _code_line(doc: dict[str, Any]) -> str:
    code = doc.get("code")
    if not code:
        return "- library source digest: not recorded"
    what = ("the work tree as it was at the start (copied)" if code.get("commit") is None
            else f"git {code.get('library')} = {code['commit']} (with this harness)")
    if code["consistent"]:
        return (f"- library measured: {what}; source digest (every source file of pcbf_rt but "
                f"the harness) {code['source_digests'][0]}, the same in all "
                f"{code['workers']} worker processes")
    return (f"- **WARNING: the library source changed during the run**: workers saw digests "
            f"{', '.join(code['source_digests'])}; results mix code versions")


def _method_text(c: dict[str, Any], doc: dict[str, Any]) -> str:
    """How the calls were timed (the quick run says what it did, not its zero budgets)."""
    head = (f"Every filter call of whole closed-loop replays timed with "
            f"`time.perf_counter_ns` after {c['warmup']} untimed warm-up steps")
    if c["quick"]:
        return (f"{head}; QUICK: one replay per method and process, truncated to "
                f"{c.get('max_steps') or 300} steps (not for publication). Wall time "
                f"{doc.get('wall_s', 0):.0f} s.")
    return (f"{head}; at least {c['min_calls']:,} calls per method and process unless that "
            f"exceeds {c['budget_s']} s (then fewer whole replays, at least one). Wall time "
            f"{doc.get('wall_s', 0):.0f} s.")


def unavailable_lines(doc: dict[str, Any]) -> list[str]:
    """One line per method left out because it cannot run on the measuring machine."""
    return [f"- `{u['method']}` ({u['scenario']}): not measured: {u['reason']}"
            for u in doc.get("unavailable", [])]


def short_table(doc: dict[str, Any]) -> str:
    """A few plain-text lines per scenario: method, p50, p99 and p50 over the floor's p50."""
    lines = []
    for sc in dict.fromkeys(r["scenario"] for r in doc["results"]):
        lines.append(sc)
        for r in doc["results"]:
            if r["scenario"] == sc:
                ratio = r.get("p50_over_floor")
                bad = (f"  non-optimal {r['non_optimal']}, failed {r['failures']}"
                       if r["non_optimal"] or r["failures"] else "")
                lines.append(f"  {r['method']:<24} p50 {_f(r['p50_us']):>7} µs  p99 "
                             f"{_f(r['p99_us']):>7} µs  p50/floor "
                             f"{'–' if ratio is None else f'{ratio:.2f}':>5}{bad}")
        lines += [f"  {u['method']}: not measured: {u['reason']}"
                  for u in doc.get("unavailable", []) if u["scenario"] == sc]
    if doc.get("crossover"):
        cross = ", ".join(f"{axis} {cr['crossover_size'] or 'none'}"
                          for axis, cr in doc["crossover"]["p50_us"].items())
        lines.append(f"scaling: {len(doc['scaling'])} (axis, size, backend) records; OSQP "
                     f"fastest from size: {cross}")
    return "\n".join(lines)


def markdown(doc: dict[str, Any]) -> str:
    """The whole results document as Markdown."""
    c, m = doc["config"], doc["machine"]
    pin = "not pinned" if c["pin"] is None else f"pinned to CPU {c['pin']}"
    lines = [f"# pcbf_rt latency benchmark — {doc['created'][:10]}, {m['cpu_model']} "
             f"({m['cores']} cores)", "",
             f"Command: `{' '.join(doc['command']) or 'pcbf-rt bench'}` — {c['repeat']} "
             f"repetition(s) in separate processes, {pin}, garbage collector "
             f"{'on' if c['gc'] else 'off'} during replays. {_method_text(c, doc)}", "",
             "## Machine", "", *_machine_lines(doc), "",
             "## Summary: p50 / p99 per call [µs]", "", *summary_table(doc["results"]), "",
             *unavailable_lines(doc), *([""] if doc.get("unavailable") else []),
             "## Targets (p50 ratios measured side by side in the same processes)", "",
             *targets_table(doc["targets"]), ""]
    for sc in dict.fromkeys(r["scenario"] for r in doc["results"]):
        lines += [f"## {sc}", "", *results_table(doc["results"], sc), ""]
        lines += [*(f"- `{u['method']}`: not measured: {u['reason']}"
                    for u in doc.get("unavailable", []) if u["scenario"] == sc)]
        if lines[-1] != "":
            lines.append("")
    if doc.get("alloc"):
        lines += ["## Allocation (tracemalloc)", "", *alloc_table(doc["alloc"]), ""]
    if doc.get("scaling"):
        lines += ["## Scaling: dense backends against OSQP", "",
                  *scaling_table(doc["scaling"], doc["crossover"]), ""]
        for key, label in (("p50_us", "whole call p50"), ("solver_p50_us", "solver p50")):
            for axis, cr in doc["crossover"][key].items():
                size = cr["crossover_size"]
                worst = min(cr["per_size"], key=lambda q: q["osqp_over_best_dense"],
                            default=None)
                text = (f"OSQP best from size {size} on" if size is not None else
                        "no crossover: a dense backend is faster at every size measured")
                if worst is not None:
                    text += (f" (OSQP / best dense, smallest ratio "
                             f"{worst['osqp_over_best_dense']:.2f} at size {worst['size']})")
                lines.append(f"- {axis}, {label}: {text}")
        lines.append("")
    lines += ["## Notes", "", *doc.get("notes", []), ""]
    return "\n".join(lines)
