"""The Markdown tables of a results document (assembled by :mod:`pcbf_rt.bench.report`)."""

from __future__ import annotations

import math
from typing import Any


def fmt(v: Any, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, thousands separated, ``–`` for none."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, float):
        if v == 0.0:
            return "0"
        if math.isinf(v):
            return "∞"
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
             "C step p50 / p99 µs | miss 1 kHz | miss 10 kHz | p50 / floor | max abs Δu vs "
             "pcbf_rt:daqp | max abs u − u_SDP | non-opt. / failed |",
             "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for r in results:
        if r["scenario"] != scenario:
            continue
        c_step = (f"{fmt(r['c_step_p50_us'])} / {fmt(r['c_step_p99_us'])}"
                  if "c_step_p50_us" in r else "–")
        lines.append(
            f"| `{r['method']}` | {r['n']} | {fmt(r['p50_us'])} | {fmt(r['p90_us'])} | "
            f"{fmt(r['p99_us'])} | {fmt(r['p999_us'])} | {fmt(r['max_us'])} | "
            f"{fmt(r['mean_us'])} | {c_step} | {_pct(r['miss_1khz'])} | "
            f"{_pct(r['miss_10khz'])} | {fmt(r.get('p50_over_floor'))} | "
            f"{fmt(r.get('max_abs_du_ref'))} | {fmt(r.get('max_abs_du_sdp'))} | "
            f"{r['non_optimal']} / {r['failures']} |")
    return lines


def targets_table(targets: list[dict[str, Any]]) -> list[str]:
    """The targets: measured value, limit, per repeat, met, and by how much."""
    lines = ["| where | target | measured | limit | per repeat | met | by |",
             "|---|---|--:|--:|---|---|--:|"]
    for t in targets:
        runs = ", ".join(fmt(v) for v in t["per_repeat"])
        if t["met"] is None:
            met, by = "not measured", "–"
        elif t["met"]:
            m = t.get("margin_factor")
            met, by = "yes", "–" if m is None else f"{m:.2f}× to spare"
        else:
            f = t["missed_by_factor"]
            met = "**no**"
            by = f"missed {f:,.0f} B" if t["limit"] == 0 else f"missed {f:.2f}×"
        lines.append(f"| {t['scenario']} | {t['description']} | {fmt(t['value'])} | "
                     f"{fmt(float(t['limit']))} | {runs} | {met} | {by} |")
    return lines


def gap_table(gaps: list[dict[str, Any]]) -> list[str]:
    """The native call against its C-timed step and DAQP alone, per scenario (p50, µs)."""
    lines = ["| scenario | call p50 / p99 | C step p50 / p99 | C solve loop p50 | DAQP alone "
             "p50 / p99 | DAQP solves / step | call − C step | C step − DAQP | Python "
             "engine p50 | Python / native |",
             "|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for g in gaps:
        lines.append(
            f"| {g['scenario']} | {fmt(g['call_p50'])} / {fmt(g['call_p99'])} | "
            f"{fmt(g['c_step_p50'])} / {fmt(g['c_step_p99'])} | {fmt(g['c_solve_p50'])} | "
            f"{fmt(g['daqp_p50'])} / {fmt(g['daqp_p99'])} | {fmt(g['solves_per_step'])} | "
            f"{fmt(g['python_side_p50'])} | {fmt(g['beyond_daqp_p50'])} | "
            f"{fmt(g['python_engine_p50'])} | {fmt(g['python_over_native'])} |")
    return lines


def alloc_table(alloc: list[dict[str, Any]]) -> list[str]:
    """The tracemalloc (and C heap) results."""
    lines = ["| loop | method | calls | baseline B | end B | growth B | growth outside the "
             "harness B | growth after the 1st checkpoint B | slope B / 10⁴ calls | C heap "
             "growth B (calls) | "
             "peak B | non-opt. |",
             "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for a in alloc:
        c_heap = a.get("c_heap_growth_bytes")
        heap_cell = "–" if c_heap is None else f"{c_heap:,} ({a['c_heap_calls']:,})"
        lines.append(f"| {a['scenario']} | `{a['method']}` | {a['calls']:,} | "
                     f"{a['traced_bytes_baseline']:,} | {a['traced_bytes_end']:,} | "
                     f"{a['growth_bytes']:,} | {a['growth_outside_harness_bytes']:,} | "
                     f"{a.get('growth_after_first_checkpoint_bytes', '–')} | "
                     f"{fmt(a['slope_bytes_per_1e4_calls'])} | "
                     f"{heap_cell} | "
                     f"{a['traced_peak']:,} | {a['non_optimal_steps']} |")
    for a in alloc:
        top = "; ".join(f"{t['where']} {t['size_diff']:+,} B ({t['count_diff']:+} blocks)"
                        for t in a["top_growth"][:3])
        lines.append(f"\nLargest traced differences, {a['scenario']} `{a['method']}`: "
                     f"{top or 'none'}.")
    return lines


def scaling_table(records: list[dict[str, Any]], cross: dict[str, Any]) -> list[str]:
    """p50 / p99 per (axis, size, backend), OSQP against the best dense, the solver share."""
    backends = list(dict.fromkeys(r["backend"] for r in records))
    head = " | ".join(f"{b} p50 / p99 µs" for b in backends)
    lines = [f"| axis | size | rows × n_z | {head} | native C step p50 µs | OSQP / best dense "
             "(call p50) | OSQP / best dense (solver p50) | solver share of p50 (native, "
             "daqp) | non-optimal steps |",
             "|---|--:|---|" + "--:|" * len(backends) + "--:|--:|--:|---|---|"]
    for axis in dict.fromkeys(r["axis"] for r in records):
        ratio = {q["size"]: q for q in cross["p50_us"][axis]["per_size"]}
        solver = {q["size"]: q for q in cross["solver_p50_us"][axis]["per_size"]}
        for size in sorted({r["size"] for r in records if r["axis"] == axis}):
            at = {r["backend"]: r for r in records if r["axis"] == axis and r["size"] == size}
            ok = {b: r for b, r in at.items() if "p50_us" in r}
            any_r = next(iter(ok.values()), next(iter(at.values())))
            cells = " | ".join(f"{fmt(ok[b]['p50_us'])} / {fmt(ok[b]['p99_us'])}" if b in ok
                               else ("not built" if b in at else "–") for b in backends)
            share = ", ".join(f"{100 * ok[b]['solver_p50_us'] / ok[b]['p50_us']:.0f} %"
                              for b in ("native", "daqp") if b in ok) or "–"
            mark = " (ext.)" if any_r.get("extended") else ""
            bad = ", ".join(f"{b} {ok[b]['non_optimal']}" for b in backends
                            if b in ok and ok[b]["non_optimal"]) or "0"
            q, qs = ratio.get(size), solver.get(size)
            shape = f"{any_r['rows']} × {any_r['n_z']}" if "rows" in any_r else "–"
            lines.append(
                f"| {axis} | {size}{mark} | {shape} | {cells} | "
                f"{fmt(ok['native'].get('c_step_p50_us')) if 'native' in ok else '–'} | "
                f"{fmt(q['osqp_over_best_dense']) + ' (' + q['best_dense'] + ')' if q else '–'}"
                f" | {fmt(qs['osqp_over_best_dense']) if qs else '–'} | {share} | {bad} |")
    return lines


def marginal_lines(marg: dict[str, Any]) -> list[str]:
    """The marginal cost per barrier piece of every backend, one bullet each."""
    out = []
    for b, m in marg.get("per_backend", {}).items():
        c = f"; C step {fmt(m['c_step_average'])}" if "c_step_average" in m else ""
        out.append(f"- marginal cost per piece, `{b}`: {fmt(m['average'])} µs on average from "
                   f"{m['sizes'][0]} to {m['largest']} pieces (least-squares slope "
                   f"{fmt(m['fit'])}, between the two largest sizes {fmt(m['last'])}{c})")
    return out


def compile_table(comp: dict[str, Any]) -> list[str]:
    """First filter of a new model and a cached one, per model [s]."""
    builtin = ""
    if comp.get("call_builtin_s") is not None:
        err = comp.get("call_builtin_error")
        builtin = (f" The call's builtin (once per interpreter): "
                   f"{comp['call_builtin_s']:.2f} s" + (f" ({err})." if err else "."))
    lines = [f"Runtime build (once per pcbf_rt build and compiler, shared by every model): "
             f"{comp['runtime_build_s']:.2f} s (compiled: {comp['runtime_compiled']})."
             + builtin, "",
             "| model | rows × n_z | first: constructor s | first: native engine s | first: "
             "model build s | cached: constructor s | cached: native engine s | Python "
             "engine constructor s | model object kB | error |",
             "|---|---|--:|--:|--:|--:|--:|--:|--:|---|"]
    for m in comp["models"]:
        nb = m.get("model_object_bytes")
        size = "–" if nb is None else f"{nb / 1e3:.0f}"
        shape = "–" if m.get("rows") is None else f"{m['rows']} × {m['n_z']}"
        lines.append(f"| {m['model']} | {shape} | {fmt(m['first_constructor_s'])} | "
                     f"{fmt(m['first_native_s'])} | {fmt(m['first_model_build_s'])} | "
                     f"{fmt(m['cached_constructor_s'])} | {fmt(m['cached_native_s'])} | "
                     f"{fmt(m['python_constructor_s'])} | {size} | {m.get('error') or ''} |")
    return lines


def summary_table(results: list[dict[str, Any]]) -> list[str]:
    """Methods × scenarios, each cell p50 / p99 in µs."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in results))
    methods = list(dict.fromkeys(r["method"] for r in results))
    cell = {(r["scenario"], r["method"]): r for r in results}
    lines = ["| method | " + " | ".join(scenarios) + " |",
             "|---|" + "--:|" * len(scenarios)]
    for m in methods:
        cells = [f"{fmt(cell[(s, m)]['p50_us'])} / {fmt(cell[(s, m)]['p99_us'])}"
                 if (s, m) in cell else "–" for s in scenarios]
        lines.append(f"| `{m}` | " + " | ".join(cells) + " |")
    return lines
