"""The Markdown report of a results document and the short table of a run."""

from __future__ import annotations

from typing import Any

from pcbf_rt.bench.tables import (
    alloc_table,
    compile_table,
    fmt,
    gap_table,
    marginal_lines,
    results_table,
    scaling_table,
    summary_table,
    targets_table,
)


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
                lines.append(f"  {r['method']:<24} p50 {fmt(r['p50_us']):>7} µs  p99 "
                             f"{fmt(r['p99_us']):>7} µs  p50/floor "
                             f"{'–' if ratio is None else f'{ratio:.2f}':>5}{bad}")
        lines += [f"  {u['method']}: not measured: {u['reason']}"
                  for u in doc.get("unavailable", []) if u["scenario"] == sc]
    if doc.get("crossover"):
        cross = ", ".join(f"{axis} {cr['crossover_size'] or 'none'}"
                          for axis, cr in doc["crossover"]["p50_us"].items())
        lines.append(f"scaling: {len(doc['scaling'])} (axis, size, backend) records; OSQP "
                     f"fastest from size: {cross}")
    tg = doc.get("targets", [])
    missed = [t for t in tg if t["met"] is False]
    if tg:
        text = "; ".join(f"{t['target']} {t['scenario']} {fmt(t['value'])}" for t in missed[:4])
        more = f" (+{len(missed) - 4} more)" if len(missed) > 4 else ""
        lines.append(f"targets: {sum(t['met'] is True for t in tg)} met, {len(missed)} missed"
                     f"{': ' + text + more if missed else ''}")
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
             "## Targets", "",
             "Speed targets are ratios of p50s measured side by side in the same worker "
             "processes (interleaved replays); *per repeat* is the ratio within each "
             "repetition.", "", *targets_table(doc["targets"]), ""]
    if doc.get("gap"):
        lines += ["## The native call, its step inside C and DAQP alone (µs)", "",
                  "*C step*: the step's own time measured inside C (`OUT_STEP_NS`); *C solve "
                  "loop*: its solves, rounds and verification; *DAQP alone*: DAQP's update + "
                  "solve on the same replay's QPs, timed inside C, summed per step — the "
                  "physical limit of a step that solves with DAQP.", "",
                  *gap_table(doc["gap"]), ""]
    for sc in dict.fromkeys(r["scenario"] for r in doc["results"]):
        lines += [f"## {sc}", "", *results_table(doc["results"], sc), ""]
        lines += [*(f"- `{u['method']}`: not measured: {u['reason']}"
                    for u in doc.get("unavailable", []) if u["scenario"] == sc)]
        if lines[-1] != "":
            lines.append("")
    if doc.get("alloc"):
        lines += ["## Allocation (tracemalloc)", "", *alloc_table(doc["alloc"]), ""]
    if doc.get("scaling"):
        lines += ["## Scaling: the engines and the dense backends against OSQP", "",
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
        lines += [*marginal_lines(doc.get("marginal") or {}), ""]
    if doc.get("compile"):
        lines += ["## Compile time of the native engine", "", *compile_table(doc["compile"]),
                  ""]
    lines += ["## Notes", "", *doc.get("notes", []), ""]
    return "\n".join(lines)
