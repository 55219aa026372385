"""The committed results (benchmarks/results/) are current, cited correctly and traceable.

Every JSON results file records the command that produced it, the machine, the commit and
whether the tree was clean; every results file the README or the docs cite exists, and the
commit it (or its JSON twin) names is an ancestor of HEAD — a result of code that is part of
this history, not of a branch or a lost tree.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), RESULTS / "README.md"]
CITED = re.compile(r"benchmarks/results/([\w.\-/]+\.(?:json|md|png|gif|csv))")
JSONS = sorted(RESULTS.rglob("*.json"))


def _find(data: Any, key: str) -> list[Any]:
    """Every value stored under ``key`` anywhere in ``data``."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            if k == key:
                out.append(v)
            out.extend(_find(v, key))
    elif isinstance(data, list):
        for v in data:
            out.extend(_find(v, key))
    return out


def _git(data: Any) -> dict[str, Any] | None:
    found = [g for g in _find(data, "git") if isinstance(g, dict) and g.get("commit")]
    return found[0] if found else None


@pytest.mark.parametrize("path", JSONS, ids=lambda p: str(p.relative_to(RESULTS)))
def test_every_json_result_records_command_machine_commit_and_clean_flag(path: Path) -> None:
    data = json.loads(path.read_text(encoding="utf-8"))
    assert _find(data, "command"), f"{path.name}: no command"
    machine = _find(data, "machine")
    assert machine and isinstance(machine[0], dict) and machine[0].get("cpu_model"), \
        f"{path.name}: no machine"
    git = _git(data)
    assert git is not None, f"{path.name}: no git commit"
    assert isinstance(git.get("dirty"), bool), f"{path.name}: no clean-tree flag"


def _cited() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        if page.exists():
            for name in CITED.findall(page.read_text(encoding="utf-8")):
                out.append((str(page.relative_to(ROOT)), name))
    return sorted(set(out))


def test_the_results_index_lists_every_file() -> None:
    index = (RESULTS / "README.md").read_text(encoding="utf-8")
    for path in sorted(RESULTS.rglob("*")):
        if path.is_file() and path.name != "README.md":
            assert str(path.relative_to(RESULTS)) in index, path.name


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                    reason="needs the repository's git history")
@pytest.mark.parametrize(("page", "name"), _cited())
def test_each_cited_result_exists_and_names_an_ancestor_commit(page: str, name: str) -> None:
    path = RESULTS / name
    assert path.exists(), f"{page} cites benchmarks/results/{name}, which does not exist"
    twin = path if path.suffix == ".json" else path.with_suffix(".json")
    if not twin.exists():  # a figure or table whose data lives in a differently named JSON
        twin = next((j for j in JSONS if j.stem in path.stem or path.stem in j.stem), twin)
    assert twin.exists(), f"{name}: no JSON recording its commit"
    git = _git(json.loads(twin.read_text(encoding="utf-8")))
    assert git is not None, f"{twin.name}: no commit"
    done = subprocess.run(["git", "merge-base", "--is-ancestor", git["commit"], "HEAD"],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, f"{twin.name}: commit {git['commit']} is not an ancestor " \
                                 f"of HEAD ({done.stderr.strip()})"
