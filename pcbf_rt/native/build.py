"""Compile a native step with the system C compiler, once per source, cached on disk.

The cache directory is ``$PCBF_RT_CACHE`` if set, else ``$XDG_CACHE_HOME/pcbf_rt`` (by default
``~/.cache/pcbf_rt``). An entry is named by the SHA-256 of the generated source, the runtime,
the compiler and its flags, and the versions of pcbf_rt, CasADi and DAQP; its shared object
exports ``<prefix>digest``, which must return that name, so a corrupt, truncated or foreign
file is never loaded (it is rebuilt). A build writes to a private temporary file and
renames it into place, so concurrent processes never see a partial entry.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from pcbf_rt.native.codegen import Source, runtime_dir

CFLAGS = ("-fPIC", "-shared", "-fvisibility=hidden", "-fno-math-errno", "-Wl,-Bsymbolic",
          "-std=c99", "-D_POSIX_C_SOURCE=199309L")
"""Flags of every build besides the optimisation level (no -ffast-math, and ISO C's
contraction off: the step must round as the Python engine does)."""
LARGE_SOURCE_LINES = 3000
"""Above this many lines a source is compiled with ``-Og`` instead of ``-O2``: the time of
GCC's partial redundancy elimination at -O2 grows faster than linearly with the size of one
function, and CasADi writes each model function as one (measurements: docs/native.md)."""


def flags(source: Source) -> tuple[str, ...]:
    """The compiler flags of ``source``'s build: its optimisation level, then :data:`CFLAGS`."""
    level = "-Og" if source.text.count("\n") > LARGE_SOURCE_LINES else "-O2"
    return (level, *CFLAGS)


class BuildError(RuntimeError):
    """The native step could not be built or loaded (the filter then runs in Python)."""


@dataclass(frozen=True)
class Built:
    """A loaded native step.

    Attributes:
        lib: The shared object.
        path: Its cache entry.
        prefix: Its symbols' prefix.
        compiled: Whether this call compiled it (False: from the cache).
        seconds: Wall time of generating, compiling (if needed) and loading [s].
    """

    lib: ctypes.CDLL
    path: Path
    prefix: str
    compiled: bool
    seconds: float


def cache_dir() -> Path:
    """Where compiled steps are kept (module doc)."""
    env = os.environ.get("PCBF_RT_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pcbf_rt"


def compiler() -> str | None:
    """The C compiler: ``$CC`` if set, else the first of cc, gcc, clang on PATH."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env) or None
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


@functools.cache
def _versions() -> str:
    """The versions that enter every entry's name (read once per process: 5 ms a read)."""
    out = []
    for pkg in ("pcbf_rt", "casadi", "daqp"):
        try:
            out.append(f"{pkg}={version(pkg)}")
        except PackageNotFoundError:
            out.append(f"{pkg}=?")
    return ";".join(out)


def entry_name(source: Source, cc: str) -> str:
    """The cache entry's name for ``source`` built by ``cc`` (module doc)."""
    h = hashlib.sha256(source.digest.encode())
    h.update(cc.encode())
    h.update(" ".join((*flags(source), *source.include)).encode())
    h.update(_versions().encode())
    return h.hexdigest()[:32]


def _digest_source(source: Source, name: str) -> str:
    """The source with its cache entry's name, which its ``<prefix>digest()`` returns."""
    return f'#define PCBF_DIGEST "{name}"\n' + source.text


def _valid(path: Path, source: Source, name: str) -> ctypes.CDLL | None:
    """The entry loaded if it is this source's build, else None.

    A file whose bytes lack the entry's name is never loaded: a process keeps the first object
    it loaded from a path, so a bad file loaded once would shadow its rebuilt replacement.
    """
    try:
        if name.encode() not in path.read_bytes():
            return None
        lib = ctypes.CDLL(str(path))
        fn = getattr(lib, f"{source.prefix}digest")
    except (OSError, AttributeError):
        return None
    fn.restype = ctypes.c_char_p
    return lib if fn() == name.encode() else None


def build(source: Source) -> Built:
    """Load ``source``'s step from the cache, compiling it first if needed.

    Raises:
        BuildError: No C compiler, a compiler error, or an entry that does not load.
    """
    import time

    t0 = time.perf_counter()
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC or install cc/gcc/clang)")
    name = entry_name(source, cc)
    root = cache_dir()
    path = root / f"{name}.so"
    if path.exists():
        lib = _valid(path, source, name)
        if lib is not None:
            return Built(lib, path, source.prefix, False, time.perf_counter() - t0)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BuildError(f"cache directory {root} is not writable: {exc}") from exc
    with tempfile.TemporaryDirectory(prefix="pcbf_rt_build_") as tmp:
        src = Path(tmp) / "model.c"
        src.write_text(_digest_source(source, name), encoding="utf-8")
        out = Path(tmp) / "model.so"
        include = [arg for d in (str(runtime_dir()), *source.include) for arg in ("-I", d)]
        cmd = [cc, *flags(source), *include, str(src), "-o", str(out), "-lm"]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise BuildError(f"{Path(cc).name} could not run: {exc}") from exc
        if run.returncode != 0:
            first = next((ln for ln in run.stderr.splitlines() if "error" in ln),
                         run.stderr.strip().splitlines()[-1] if run.stderr.strip() else "")
            raise BuildError(f"{Path(cc).name} failed: {first.strip()}")
        fd, part = tempfile.mkstemp(prefix=f".{name}.", suffix=".so", dir=root)
        os.close(fd)
        shutil.copyfile(out, part)
        os.replace(part, path)  # atomic: a concurrent reader sees the old file or the new
    lib = _valid(path, source, name)
    if lib is None:
        raise BuildError(f"the compiled step {path} does not load")
    return Built(lib, path, source.prefix, True, time.perf_counter() - t0)
