"""What the benchmark ran on: CPU, cores, Python, NumPy/BLAS, every solver version, load."""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

PACKAGES = ("pcbf_rt", "numpy", "scipy", "casadi", "daqp", "osqp", "proxsuite", "piqp",
            "qpsolvers", "quadprog", "clarabel", "cvxpy", "scs", "highspy", "ecos", "cbfpy",
            "jax", "jaxlib")
"""Packages whose installed versions are recorded (``null`` when not installed)."""
ENV_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
            "MKL_NUM_THREADS", "OSQP_ALGEBRA_BACKEND", "PYTHONHASHSEED", "PCBF_RT_ENGINE",
            "PCBF_RT_CACHE", "CC")
"""Environment variables that change what is measured (recorded as found, ``null`` if unset)."""


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _cpu_flags() -> dict[str, Any]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    flags = next((ln.split(":", 1)[1].split() for ln in text.splitlines()
                  if ln.startswith("flags")), [])
    mhz = [float(ln.split(":", 1)[1]) for ln in text.splitlines() if ln.startswith("cpu MHz")]
    return {"hypervisor": "hypervisor" in flags, "avx2": "avx2" in flags,
            "avx512f": "avx512f" in flags, "mhz": mhz[0] if mhz else None}


def blas_info() -> dict[str, Any]:
    """NumPy's BLAS/LAPACK build configuration and, if threadpoolctl is installed, its pools."""
    import numpy as np

    out: dict[str, Any] = {"numpy": np.__version__}
    try:
        config = np.show_config(mode="dicts")
        deps = config.get("Build Dependencies", {}) if isinstance(config, dict) else {}
        out["blas"] = deps.get("blas")
        out["lapack"] = deps.get("lapack")
        simd = config.get("SIMD Extensions", {}) if isinstance(config, dict) else {}
        out["simd_found"] = simd.get("found")
    except (TypeError, ValueError, AttributeError):  # older NumPy: no mode="dicts"
        out["blas"] = None
    try:
        import threadpoolctl

        out["threadpools"] = threadpoolctl.threadpool_info()
    except ImportError:
        out["threadpools"] = "threadpoolctl not installed"
    return out


def _git() -> dict[str, Any]:
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def source_digest() -> str:
    """SHA-256 (first 16 hex digits) of the library's source as this process imports it.

    Hashes every ``.py`` file of the imported ``pcbf_rt`` package (the frozen copy in a
    worker) except the harness, by relative path, without importing them: the same files in
    every worker, whichever modules its methods load, and no solver imports at start-up. Each
    worker records it when it starts, so a results file shows whether every worker measured
    the same library code (the work tree may change during a run).
    """
    import hashlib

    import pcbf_rt

    root = Path(pcbf_rt.__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).as_posix()
        if rel.startswith("pcbf_rt/bench/") or "__pycache__" in rel:
            continue
        h.update(rel.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def versions() -> dict[str, str | None]:
    """Installed version of every package in :data:`PACKAGES`."""
    out: dict[str, str | None] = {}
    for pkg in PACKAGES:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (None where the OS has none)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def describe() -> dict[str, Any]:
    """The ``machine`` object of the results file, with the command that is running.

    ``command`` is the process's argv (``python -m`` modules shown by file), so every results
    file says how to reproduce it.
    """
    try:
        affinity = sorted(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "cpu_model": cpu_model(), "cores": os.cpu_count(), "affinity": affinity,
        **_cpu_flags(), "platform": platform.platform(), "machine": platform.machine(),
        "python": sys.version.split()[0], "python_implementation": platform.python_implementation(),
        "blas": blas_info(), "versions": versions(),
        "env": {k: os.environ.get(k) for k in ENV_VARS}, "git": _git(),
        "load_average_start": load_average(),
        "command": ["python", *sys.argv],
    }


def slug(machine: dict[str, Any]) -> str:
    """A short file-name part for the machine, e.g. ``intel-xeon-2c``."""
    model = str(machine.get("cpu_model", "cpu")).lower()
    model = re.sub(r"\((r|tm)\)|processor|cpu|@.*|\d+(\.\d+)?\s*ghz", " ", model)
    words = [w for w in re.split(r"[^a-z0-9]+", model) if w][:3]
    return "-".join([*words, f"{machine.get('cores', 0)}c"])
