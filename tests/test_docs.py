"""Every code block in README.md and docs/*.md is executed, and the site builds.

* ``python`` blocks run in a fresh namespace from the repository root (they assert their own
  claims);
* ``toml`` blocks parse, and a scenario config passes ``pcbf-rt check``;
* ``sh`` blocks run line by line with bash from a scratch folder that links the
  repository's configs, examples and benchmarks. Lines that install or build the
  environment (``python3 -m venv``, ``pip install``) are what ``.ci/run`` itself runs, so they
  are left to it, as is README's test command (it is the command running this suite). A
  block preceded by ``<!-- docs-test: long -->`` (minutes: benchmark runs, sweeps, C exports)
  runs in the ``long`` suite; one preceded by ``<!-- docs-test: manual -->`` is not run and
  must be in :data:`MANUAL` with the reason (the full benchmark run: 40 minutes, its results
  are the committed files the results tests check);
* the site itself (``mkdocs build --strict``) is built by ``.ci/run`` with the docs extra;
* ``text``, ``c`` and untagged blocks are output shown to the reader, not programs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(<!-- docs-test: (\w+) -->\s*)?^```(\w*)\n(.*?)\n```", re.S | re.M)
SETUP = ("python3 -m venv", "pip install", ". .venv/bin/activate")
MANUAL = {
    "python -m pcbf_rt.bench --all --out benchmarks/results":
        "the full benchmark run (≈ 40 min); its output is benchmarks/results/, whose files "
        "tests/test_results.py checks",
}
"""Commands shown but not run by the tests, and why."""


def _blocks(lang: str, long: bool = False) -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for i, m in enumerate(BLOCK.finditer(page.read_text(encoding="utf-8"))):
            if m.group(3) != lang or m.group(2) == "manual" or (m.group(2) == "long") != long:
                continue
            if lang == "sh" and "python -m pytest" in m.group(4):
                continue  # the test command: this suite is its run
            out.append((f"{page.relative_to(ROOT)}#{i}", m.group(4)))
    return out


def _ids(blocks: list[tuple[str, str]]) -> list[str]:
    return [name for name, _ in blocks]


def _commands(body: str) -> list[str]:
    """The block's command lines, continuation lines joined, setup commands dropped."""
    lines = body.replace("\\\n", " ").splitlines()
    out = []
    for line in lines:
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split("&&")]
        parts = [p for p in parts if not p.startswith(SETUP)]
        if parts:
            out.append(" && ".join(parts))
    return out


def _run_sh(body: str, tmp: Path, timeout: float) -> None:
    for name in ("configs", "examples", "pcbf_rt"):
        (tmp / name).symlink_to(ROOT / name)
    # a copy: the scripts write their results under benchmarks/results by default
    shutil.copytree(ROOT / "benchmarks", tmp / "benchmarks",
                    ignore=shutil.ignore_patterns("results", "__pycache__"))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "MPLBACKEND": "Agg"}
    for cmd in _commands(body):
        done = subprocess.run(["bash", "-c", cmd], cwd=tmp, env=env, capture_output=True,
                              text=True, timeout=timeout)
        assert done.returncode == 0, (cmd, done.stdout[-2000:], done.stderr[-2000:])


PYTHON = _blocks("python")


@pytest.mark.parametrize(("name", "body"), PYTHON, ids=_ids(PYTHON))
def test_python_blocks_run(name: str, body: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    exec(compile(body, name, "exec"), {"__name__": "__docs__"})


TOML = _blocks("toml")


@pytest.mark.parametrize(("name", "body"), TOML, ids=_ids(TOML))
def test_toml_blocks_parse_and_scenarios_pass_check(name: str, body: str,
                                                   tmp_path: Path) -> None:
    data = tomllib.loads(body)
    if "scenario" in data:
        path = tmp_path / "block.toml"
        path.write_text(body, encoding="utf-8")
        done = subprocess.run([sys.executable, "-m", "pcbf_rt.cli", "check", str(path)],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr


SH = _blocks("sh")


@pytest.mark.parametrize(("name", "body"), SH, ids=_ids(SH))
def test_shell_blocks_run(name: str, body: str, tmp_path: Path) -> None:
    _run_sh(body, tmp_path, timeout=300)


SH_LONG = _blocks("sh", long=True)


@pytest.mark.long
@pytest.mark.parametrize(("name", "body"), SH_LONG, ids=_ids(SH_LONG))
def test_long_shell_blocks_run(name: str, body: str, tmp_path: Path) -> None:
    _run_sh(body, tmp_path, timeout=3600)


def test_manual_blocks_are_the_listed_ones() -> None:
    """Every block not run is one of MANUAL's commands (and each of those is still shown)."""
    shown = [cmd for page in PAGES for m in BLOCK.finditer(page.read_text("utf-8"))
             if m.group(2) == "manual" for cmd in _commands(m.group(4))]
    assert shown and {c.split("#")[0].strip() for c in shown} == set(MANUAL), shown


def test_every_block_is_of_a_known_kind() -> None:
    """A new kind of block must get a rule above, not silently go untested."""
    kinds = {m.group(3) for page in PAGES for m in BLOCK.finditer(page.read_text("utf-8"))}
    assert kinds <= {"python", "toml", "sh", "text", "c", ""}, kinds


def test_the_changelog_starts_at_the_package_version() -> None:
    """The newest CHANGELOG entry is the version pyproject.toml and pcbf_rt.__version__ say."""
    import pcbf_rt

    project = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    first = re.search(r"^## \[(\d+\.\d+\.\d+)\] - \d{4}-\d{2}-\d{2}$",
                      (ROOT / "CHANGELOG.md").read_text("utf-8"), re.M)
    assert first is not None
    assert first.group(1) == project["version"] == pcbf_rt.__version__
