"""An exported filter's data (pcbf_rt/native/export_data.py): exact C double literals, the
native step's buffers relocated into ``mem``/``imem`` with their contents, every pointer
named, and ``pcbf_filter.c`` carrying those values back unchanged.

The filter is the ACC model on the native engine (its shared object comes from the cache);
nothing is compiled here (tests/test_export.py builds and runs whole exports). One test injects
a fault, and says so: a pointer of the table replaced by a foreign address.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pcbf_rt import SafetyFilter
from pcbf_rt.models import acc
from pcbf_rt.native import export_data as X
from pcbf_rt.native.codegen import MODEL_FUNCTIONS, runtime_dir
from pcbf_rt.native.engine import _DAQP_FUNCTIONS

EXPORT = runtime_dir() / "export"


def _filter(**kw: object) -> SafetyFilter:
    flt = SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader), dt=0.01, **kw)
    return flt


@pytest.fixture(scope="module")
def stepped() -> tuple[SafetyFilter, X.Image]:
    """A native ACC filter after three steps (so its buffers hold a live state), its image."""
    flt = _filter(engine="native")
    x = np.zeros(2)
    for i in range(3):
        flt(x, np.array([1.0]), i * 0.01)
        x = flt.predicted_state()
    return flt, X.Image(flt)


@pytest.mark.parametrize("v", [0.0, 1.0, -2.5, 0.1, 1.0 / 3.0, math.pi * 1e300, 5e-324,
                               -1.7976931348623157e308, 2.0**-1074 * 3, 123456789.0])
def test_a_finite_double_is_written_as_a_hex_literal_that_reads_back_exactly(v: float) -> None:
    text = X.c_double(v)
    assert re.fullmatch(r"-?0x[01]\.[0-9a-f]+p[+-]\d+", text), text
    assert float.fromhex(text) == v


def test_signed_zero_infinities_and_nan_have_their_c_spellings() -> None:
    assert X.c_double(-0.0) == "-0x0.0p+0"
    assert math.copysign(1.0, float.fromhex(X.c_double(-0.0))) == -1.0
    assert X.c_double(math.inf) == "INFINITY"
    assert X.c_double(-math.inf) == "(-INFINITY)"  # parenthesised: safe after a minus
    assert X.c_double(math.nan) == "NAN"
    assert X.c_double(np.float64(0.25)) == "0x1.0000000000000p-2"
    assert X.c_double(3) == "0x1.8000000000000p+1"  # an integer is written as a double


def test_a_c_array_has_six_items_a_line_and_an_empty_one_a_placeholder() -> None:
    text = X._array("int", "a", list(range(8)), str)
    assert text == "static const int a[8] = {\n    0, 1, 2, 3, 4, 5,\n    6, 7\n};\n"
    assert X._array("double", "e", []) == "static const double e[1] = {\n    0\n};\n"
    assert X._array("double", "m", np.eye(2)).count("0x1.0000000000000p+0") == 2  # raveled


def test_views_of_one_buffer_merge_into_one_region_and_others_stay_apart() -> None:
    base = np.zeros(10)
    other = np.zeros(4, dtype=np.int32)
    regions = X._regions((base[5:], base[:6], other, np.zeros(0), base[2:3]))
    by_start = {r.start: r for r in regions}
    merged = by_start[base.ctypes.data]
    assert (merged.nbytes, merged.dtype) == (80, np.float64)
    assert by_start[other.ctypes.data].nbytes == 16
    assert len(regions) == 2  # the empty array is no region
    assert [r.start for r in regions] == sorted(r.start for r in regions)
    touching = X._regions((base[:5], base[5:]))  # adjacent, not overlapping: two runs
    assert [(r.nbytes) for r in touching] == [40, 40]


def test_buffers_of_two_types_sharing_memory_are_refused() -> None:
    raw = np.zeros(4)
    with pytest.raises(X.ImageError, match="two buffers of different types share memory"):
        X._regions((raw, raw.view(np.int32)[2:4]))


def test_a_filter_on_the_python_engine_has_no_image() -> None:
    with pytest.raises(X.ImageError, match="the filter runs on the Python engine"):
        X.Image(_filter(engine="python"))


def test_every_buffer_is_relocated_with_its_contents_at_export_time(
        stepped: tuple[SafetyFilter, X.Image]) -> None:
    flt, image = stepped
    nat = flt._native
    assert nat is not None
    assert image.cfg == list(nat._cfg) and image.params == list(nat._params)
    qp, out = flt.qp, flt._outputs
    for arr in (flt._snap, qp.A, qp.lo, qp.hi, qp.q, qp.P, out.rec, out.x_next, nat.out,
                nat._w_bounds):
        at = image.offset(arr)
        np.testing.assert_array_equal(image.mem[at:at + arr.size], arr.ravel())
    assert image.imem.dtype == np.int32
    np.testing.assert_array_equal(image.imem[:nat._owner.size], nat._owner)
    before = image.mem.copy()
    flt(flt.predicted_state(), np.array([1.0]), 0.03)
    np.testing.assert_array_equal(image.mem, before)  # a copy, not a view of live buffers


def test_every_pointer_is_named_a_buffer_offset_a_known_function_or_null(
        stepped: tuple[SafetyFilter, X.Image]) -> None:
    flt, image = stepped
    nat = flt._native
    assert nat is not None
    assert len(image.slots) == len(nat._ptrs)
    functions = {f"(void *){name}" for name in X.DAQP_SYMBOLS.values()}
    functions |= {f"(void *){name}" for name in X.BLAS_SYMBOLS}
    functions |= {f"(void *){X.MODEL_PREFIX}{k}{s}" for k in MODEL_FUNCTIONS
                  for s in ("", "_work")}
    for slot, ptr in zip(image.slots, nat._ptrs, strict=True):
        m = re.fullmatch(r"(i?mem) \+ (\d+)", slot)
        if m:
            size = image.mem.size if m.group(1) == "mem" else image.imem.size
            assert int(m.group(2)) < size, slot
        else:
            assert slot in functions | {"NULL", "mem"}, slot
            assert (slot == "NULL") == (not ptr)
    assert image.slots[0] == f"mem + {image.offset(flt._snap)}"
    assert image.slots.count("(void *)daqp_solve") == 1
    assert sum(s.startswith(f"(void *){X.MODEL_PREFIX}") for s in image.slots) == 6


def test_offset_is_refused_for_an_array_the_step_does_not_hold(
        stepped: tuple[SafetyFilter, X.Image]) -> None:
    flt, image = stepped
    with pytest.raises(X.ImageError, match="not one of the native step's"):
        image.offset(np.zeros(3))
    assert flt._native is not None
    with pytest.raises(X.ImageError, match="not one of the native step's"):
        image.offset(flt._native._owner)  # an int32 buffer is in imem, not mem
    assert image.offset(np.zeros(0)) == 0  # an empty buffer: never read
    assert image.offset(flt._snap[2:]) == image.offset(flt._snap) + 2


def test_a_pointer_to_foreign_memory_is_refused_naming_its_slot() -> None:
    """Fault injection: one slot of a throwaway filter's table (the clock's, NULL here and
    read only at init) is made to point at an array the step does not hold."""
    flt = _filter(engine="native")
    nat = flt._native
    assert nat is not None
    foreign = np.zeros(4)
    table = re.search(r"enum \{\s*(P_INP[^}]*)\}", (runtime_dir() / "step.c").read_text())
    assert table is not None
    clock = [n.split("=")[0].strip() for n in table.group(1).split(",")].index("P_CLOCK")
    assert nat._ptrs[clock] is None
    nat._ptrs[clock] = foreign.ctypes.data
    try:
        with pytest.raises(X.ImageError, match=f"pointer {clock} of the native step is neither"):
            X.Image(flt)
    finally:
        nat._ptrs[clock] = None


def test_every_function_the_engine_passes_has_its_export_counterpart() -> None:
    """DAQP's functions map to DAQP's own or workspace.c's; NumPy's BLAS to blas.c's."""
    assert set(X.DAQP_SYMBOLS) == set(_DAQP_FUNCTIONS)
    workspace = (EXPORT / "workspace.c").read_text(encoding="utf-8")
    for name in X.DAQP_SYMBOLS.values():
        assert name.startswith("daqp_") or re.search(rf"\b{name}\(", workspace), name
    blas = (EXPORT / "blas.c").read_text(encoding="utf-8")
    for name in X.BLAS_SYMBOLS:
        assert re.search(rf"\b{name}\(", blas), name


def test_the_rows_outputs_are_those_the_runtime_binds() -> None:
    state = (runtime_dir() / "state.c").read_text(encoding="utf-8")
    bound = {m.group(2): int(m.group(1))
             for m in re.finditer(r"res_rows\[(\d+)\] = (st->rec|\(double \*\)p\[P_LMI\]|"
                                  r"st->stats);", state)}
    assert bound == {"st->rec": X.ROWS_OUTPUTS["REC"],
                     "(double *)p[P_LMI]": X.ROWS_OUTPUTS["LMI"],
                     "st->stats": X.ROWS_OUTPUTS["STATS"]}


def _c_array(text: str, name: str) -> list[str]:
    m = re.search(rf"static const \w+ {name}\[(\d+)\] = \{{\n(.*?)\n\}};", text, flags=re.S)
    assert m is not None, name
    items = [v.strip() for v in m.group(2).split(",")]
    assert len(items) == int(m.group(1))
    return items


def test_the_filter_source_carries_the_image_unchanged(
        stepped: tuple[SafetyFilter, X.Image]) -> None:
    flt, image = stepped
    text = X.filter_source(flt, image, "0123abcd", "The filter of a test.")
    assert text.startswith("/* The filter of a test. */\n")
    assert '#define PCBF_DIGEST "0123abcd"' in text
    mem = _c_array(text, "pcbf_x_mem0")
    assert np.array_equal(np.array([float.fromhex(v) if v.startswith(("0x", "-0x"))
                                    else {"INFINITY": math.inf, "(-INFINITY)": -math.inf}[v]
                                    for v in mem]), image.mem)
    assert [int(v) for v in _c_array(text, "pcbf_x_cfg")] == image.cfg
    assert [int(v) for v in _c_array(text, "pcbf_x_imem0")] == image.imem.tolist()
    assert [float.fromhex(v) for v in _c_array(text, "pcbf_x_params")] == image.params
    table = re.findall(r"^    p\[(\d+)\] = (.*);$", text, flags=re.M)
    assert [int(i) for i, _ in table] == list(range(len(image.slots)))
    assert [s for _, s in table] == image.slots
    defines = dict(re.findall(r"^#define PCBF_X_(\w+) (\S+)$", text, flags=re.M))
    qp = flt.qp
    assert int(defines["NSLOTS"]) == len(image.slots)
    assert int(defines["NMEM"]) == image.mem.size
    assert (int(defines["NZ"]), int(defines["NROWS"])) == (qp.n_z, qp.n_rows)
    assert int(defines["OFF_A"]) == image.offset(qp.A)
    assert int(defines["OFF_INP"]) == image.offset(flt._snap)
    assert int(defines["POLICY_RAISE"]) == 0 and defines["DEADLINE"] == "INFINITY"
    assert _c_array(text, "pcbf_x_big_r") == ["0"]  # no LMI larger than 2 x 2
    assert text.rstrip().endswith('#include "filter.c"')


def test_the_raise_policy_and_a_deadline_reach_the_source() -> None:
    flt = _filter(engine="native", infeasible="raise", deadline=2e-3)
    text = X.filter_source(flt, X.Image(flt), "d", "t")
    defines = dict(re.findall(r"^#define PCBF_X_(\w+) (\S+)$", text, flags=re.M))
    assert int(defines["POLICY_RAISE"]) == 1
    assert float.fromhex(defines["DEADLINE"]) == 2e-3
