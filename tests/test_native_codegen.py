"""C sources of the native engine (pcbf_rt/native/codegen.py).

Tested: the runtime's source names its prefix from its digest, which is the SHA-256 of the
translation unit and every runtime file, so it changes with any of them and comes back when
the file does; a model's source carries its three functions under its prefix, the same
digest for the same model and another for another model; the layout array starts with the
filter's dimensions.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.filter import SafetyFilter
from pcbf_rt.models import acc, lmi
from pcbf_rt.native import codegen


def test_the_runtime_directory_holds_every_runtime_file() -> None:
    d = codegen.runtime_dir()
    for name in codegen.RUNTIME_FILES:
        assert (d / name).is_file(), name


def test_the_runtime_source_is_named_by_its_digest() -> None:
    src = codegen.runtime_source()
    h = hashlib.sha256(f"#define PCBF_PREFIX {codegen.PLACEHOLDER}\n#include \"runtime.c\"\n"
                       .encode())
    for name in codegen.RUNTIME_FILES:
        h.update((codegen.runtime_dir() / name).read_bytes())
    assert src.digest == h.hexdigest()
    assert src.prefix == f"pcbf_rt_{src.digest[:16]}_"
    assert src.text == f"#define PCBF_PREFIX {src.prefix}\n#include \"runtime.c\"\n"
    assert codegen.runtime_source() == src  # deterministic


def test_the_runtime_digest_changes_with_any_runtime_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    original = codegen.runtime_source()
    copy = tmp_path / "csrc"
    shutil.copytree(codegen.runtime_dir(), copy)
    monkeypatch.setattr(codegen, "runtime_dir", lambda: copy)
    assert codegen.runtime_source() == original  # the same bytes elsewhere: the same source
    seen = {original.digest}
    for name in ("pcbf.h", "guard.c", "state.c"):
        path = copy / name
        text = path.read_bytes()
        path.write_bytes(text + b"\n/* edited */\n")
        changed = codegen.runtime_source()
        assert changed.digest not in seen and changed.prefix != original.prefix, name
        seen.add(changed.digest)
        path.write_bytes(text)
        assert codegen.runtime_source() == original, name


def _filter() -> SafetyFilter:
    leader = acc.SCENARIOS["sudden_stop"].leader
    return SafetyFilter(acc.make_model(leader), dt=0.01, engine="python")


def test_a_model_source_carries_its_functions_under_its_prefix() -> None:
    flt = _filter()
    src = codegen.model_source(flt)
    assert re.fullmatch(r"pcbf_model_[0-9a-f]{16}_", src.prefix)
    assert src.digest.startswith(src.prefix[len("pcbf_model_"):-1])
    assert codegen.PLACEHOLDER not in src.text
    for kind in codegen.MODEL_FUNCTIONS:
        assert f"{src.prefix}{kind}(" in src.text and f"{src.prefix}{kind}_work(" in src.text
    assert f"{src.prefix}digest(void)" in src.text
    assert codegen.model_source(_filter()).digest == src.digest  # the same model again


def test_another_model_has_another_digest() -> None:
    a = codegen.model_source(_filter())
    b = codegen.model_source(SafetyFilter(lmi.make_model(), dt=0.01, engine="python"))
    assert a.digest != b.digest and a.prefix != b.prefix


def test_the_layout_array_starts_with_the_filters_dimensions() -> None:
    flt = _filter()
    cfg = codegen.config(flt)
    L, qp = flt.layout, flt.qp
    assert cfg[:9] == [L.n_x, L.n_u, L.n_k, L.n_kd, L.n_w, L.n_z, max(L.n_s, 1), L.n_main,
                       qp.n_rows]
    assert cfg[9] == L.n_in and all(isinstance(v, int) for v in cfg)
    assert qp.n_z == L.n_z and np.all(np.array(cfg) >= 0)
