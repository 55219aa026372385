"""Key paths into a config (pcbf_rt/sweep/keypath.py): parsing, reading, writing, removing."""

from __future__ import annotations

import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep.keypath import KeyPath, assign, get, parse, remove


def test_parse_splits_keys_and_indices() -> None:
    p = parse("signals.obs[1][0].x_2")
    assert p.steps == ("signals", "obs", 1, 0, "x_2") and p.root == "signals"
    assert p.text == "signals.obs[1][0].x_2"
    assert parse("vars").steps == ("vars",)


@pytest.mark.parametrize("text", ["", "model..mu", "model.2mu", "x[a]", "x[-1]", "x[0]y",
                                  ".mu", "model.mu."])
def test_parse_rejects_what_is_not_a_key_path(text: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse(text)
    assert str(err.value).startswith(f"key path {text!r}: ")


def test_parse_rejects_non_strings() -> None:
    with pytest.raises(ConfigError, match="key path 3: expected dotted keys"):
        parse(3)  # type: ignore[arg-type]


def test_child_and_under() -> None:
    p = parse("initial.x")
    c = p.child(1)
    assert c == KeyPath("initial.x[1]", ("initial", "x", 1))
    assert p.child("y").text == "initial.x.y"
    assert c.under(p) and p.under(p) and not p.under(c)
    assert not parse("initial.xx").under(p)


def test_get_names_the_missing_prefix() -> None:
    tree = {"model": {"mu": 0.5}, "initial": {"x": [1.0, 2.0]}}
    assert get(tree, parse("initial.x[1]")) == 2.0 and get(tree, parse("model")) == {"mu": 0.5}
    for text, missing in (("initial.x[2]", "initial.x[2]"), ("model.gain.k", "model.gain"),
                          ("model.mu[0]", "model.mu[0]"), ("filter.dt", "filter")):
        with pytest.raises(KeyError) as err:
            get(tree, parse(text))
        assert err.value.args[0] == missing


def test_assign_and_remove() -> None:
    tree: dict = {"initial": {"x": [1.0, [0.0, 0.0]]}}
    assign(tree, parse("initial.x[1][0]"), 5.0)
    assert tree["initial"]["x"] == [1.0, [5.0, 0.0]]
    assign(tree, parse("a.b.c"), 1)
    assert tree["a"] == {"b": {"c": 1}}
    with pytest.raises(ConfigError, match=r"^a\.b\.c\.d: a\.b\.c is not a table, so it has no "
                                          r"key 'd'$"):
        assign(tree, parse("a.b.c.d"), 2)
    with pytest.raises(ConfigError, match=r"^n\.v\[0\]: n\.v is not in the base config; set the "
                                          r"whole array \(n\.v = \[\.\.\.\]\)$"):
        assign(tree, parse("n.v[0]"), 2)
    with pytest.raises(ConfigError, match=r"initial\.x\[0\] is not an array, so it has no "
                                          r"entry \[1\]"):
        assign(tree, parse("initial.x[0][1]"), 2)
    remove(tree, parse("a.b.c"))
    assert tree["a"] == {"b": {}}
    remove(tree, parse("a.zz.c"))  # absent: nothing to do
    remove(tree, parse("initial.x[0]"))  # indices are not removed
    assert tree["initial"]["x"][0] == 1.0
    remove(tree, parse("a"))
    assert "a" not in tree
