"""The model registry (pcbf_rt/models/registry.py): what ``scenario.model`` may name.

Tested: built-in names resolve to their entries; an unknown name is one ConfigError line
with a close match when there is one and the known names; references
``package.module:attribute`` resolve to a ModelSpec as is or wrap a model function, and each
way they can fail (malformed, import error, missing attribute, not a model) is one line
naming the reference; entry points of an installed distribution are listed, resolved, and a
failing one is reported naming it.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.models import registry
from pcbf_rt.models.builtin import MODELS
from pcbf_rt.models.rover_spec import ROVER
from pcbf_rt.signals import Constant

MODULE = textwrap.dedent('''\
    """A model module of a user (written by the test)."""
    from pcbf_rt import Model


    def line_robot(gain: float = 2.0) -> Model:
        """A single integrator kept left of a wall."""
        m = Model("line_robot", mu=1.0, alpha=gain)
        x = m.state("p")
        u = m.input("v", lo=-1.0, hi=1.0)
        k = m.param("c", init=1.0)
        m.dynamics(u)
        m.barrier("wall", k[0] - x[0])
        m.rho("cap", 2.0 - k[0])
        return m


    NOT_A_MODEL = [1, 2]
    ''')


@pytest.fixture
def user_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder on sys.path with a model module and a distribution registering entry points."""
    (tmp_path / "reg_user_models.py").write_text(MODULE)
    info = tmp_path / "reg_user_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: reg-user-pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        f"[{registry.GROUP}]\nliner = reg_user_models:line_robot\n"
        "broken = reg_user_missing_module:thing\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_built_in_names_resolve_to_their_entries() -> None:
    for name, spec in MODELS.items():
        assert registry.get(name) is spec and spec.origin == "built-in"
    assert registry.builtin() is MODELS
    assert registry.names()[:len(MODELS)] == tuple(MODELS)


@pytest.mark.parametrize(("name", "hint"), [("acx", 'did you mean "acc"? '), ("zzzq", "")])
def test_an_unknown_name_lists_the_known_ones(name: str, hint: str) -> None:
    known = ", ".join(registry.names())
    with pytest.raises(ConfigError) as info:
        registry.get(name)
    assert str(info.value) == f"unknown model; {hint}known: {known}, or 'package.module:function'"


@pytest.mark.parametrize(("name", "message"), [
    ("a:b:c", "model reference 'a:b:c' must be 'package.module:function'"),
    ("pkg.mod:1x", "model reference 'pkg.mod:1x' must be 'package.module:function'"),
    ("reg_no_such_module:f", "model 'reg_no_such_module:f': cannot import "
                             "'reg_no_such_module': ModuleNotFoundError: No module named "
                             "'reg_no_such_module'"),
    ("math:nothing", "model 'math:nothing': module 'math' has no attribute 'nothing'"),
    ("math:pi", "'math:pi' (module math) is a float, not a ModelSpec or a function returning "
                "a pcbf_rt.Model"),
])
def test_a_bad_reference_is_one_line_naming_it(name: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        registry.get(name)
    assert str(info.value) == message


def test_a_reference_to_a_model_spec_is_that_spec() -> None:
    assert registry.get("pcbf_rt.models.rover_spec:ROVER") is ROVER


def test_a_reference_to_a_model_function_becomes_a_spec(user_dir: Path) -> None:
    spec = registry.get("reg_user_models:line_robot")
    assert spec.name == "reg_user_models:line_robot"
    assert spec.origin == "module reg_user_models"
    assert spec.summary == "A single integrator kept left of a wall."
    assert spec.params.validate({}, "model") == {"gain": 2.0}
    model = spec.build({"gain": 3.0}, {})
    assert model.name == "line_robot"
    with pytest.raises(ConfigError, match="is a list, not a ModelSpec"):
        registry.get("reg_user_models:NOT_A_MODEL")


def test_entry_points_are_listed_and_resolved(user_dir: Path) -> None:
    eps = registry.registered()
    assert {"liner", "broken"} <= set(eps)
    assert eps["liner"].value == "reg_user_models:line_robot"
    names = registry.names()
    assert names[:len(MODELS)] == tuple(MODELS) and {"liner", "broken"} <= set(names)
    spec = registry.get("liner")
    assert spec.origin == "entry point reg_user_models:line_robot"
    assert spec.params.validate({"gain": 1.5}, "model") == {"gain": 1.5}


def test_an_entry_point_that_fails_to_load_is_reported_naming_it(user_dir: Path) -> None:
    with pytest.raises(ConfigError) as info:
        registry.get("broken")
    assert str(info.value) == ("model 'broken' (entry point reg_user_missing_module:thing) "
                               "failed to load: ModuleNotFoundError: No module named "
                               "'reg_user_missing_module'")


def test_signal_of_returns_the_named_signal() -> None:
    sig = Constant(2.0)
    assert registry.signal_of({"reference": sig}, "reference") is sig
