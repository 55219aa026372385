"""Sweep expressions (pcbf_rt/sweep/expr.py): the accepted subset, evaluation and its errors.

Expressions are evaluated against a real config tree through :func:`keypath.get`; draws use
a seeded NumPy generator and must equal the same draws made directly on an equal generator
(exactly: the same calls in the same order).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.expr import Context, ExprError, compile_expression

TREE = {"model": {"mu": 0.5, "gain": 4}, "initial": {"x": [1.0, 2.0, 3.0]},
        "vars": {"gap": 2.0}}


def _ctx(seed: int = 1, index: int | None = None) -> Context:
    return Context(lambda p: keypath.get(TREE, p), np.random.default_rng(seed), index)


def _value(text: str, **kw):
    return compile_expression(text, "sweep.set[0]").evaluate(_ctx(**kw))


@pytest.mark.parametrize(("text", "value"), [
    ("1 + 2 * 3 ** 2", 19), ("7 // 2 + 7 % 2", 4), ("-model.mu", -0.5),
    ("not False", True), ("1 < model.gain <= 4", True), ("1 < model.gain < 4", False),
    ("initial.x[1] * vars.gap", 4.0), ("initial.x[model.gain - 2]", 3.0),
    ("sqrt(model.gain) + max(1, 2, 3)", 5.0), ("pi if model.mu > 0 else e", math.pi),
    ("len(initial.x)", 3), ("model.mu == 0.5 and vars.gap != 2.0", False), ("inf", math.inf),
])
def test_values(text: str, value) -> None:
    assert _value(text) == value


def test_i_is_the_repeat_index() -> None:
    assert _value("initial.x[i - 1]", index=2) == 2.0
    with pytest.raises(ExprError, match="'i' is only defined inside a repeat"):
        _value("i + 1")


def test_draws_come_from_the_entry_stream() -> None:
    e = compile_expression("uniform(1, 2) + log_uniform(0.1, 10)", "w")
    assert e.draws and not compile_expression("sqrt(2)", "w").draws
    rng = np.random.default_rng(7)
    expect = float(rng.uniform(1, 2)) + float(math.exp(rng.uniform(math.log(0.1),
                                                                   math.log(10))))
    assert e.evaluate(_ctx(seed=7)) == expect
    assert compile_expression("min(1, uniform(0, 1))", "w").draws  # a draw in an argument


@pytest.mark.parametrize(("text", "message"), [
    ("initial.x[5]", r"initial\.x\[5\] is not set \(neither in the base config nor drawn "
                     r"before this entry\)"),
    ("model.nope * 2", "model.nope is not set"),
    ("initial.x[0 - 1]", "index -1 is not an integer ≥ 0"),
    ("initial.x[0.5]", "index 0.5 is not an integer ≥ 0"),
    ("sqrt(-1)", "ValueError: math domain error"),
    ("1 / (model.mu - 0.5)", "ZeroDivisionError: float division by zero"),
    ("uniform(2, 1)", r"uniform\(2.0, 1.0\): needs finite low ≤ high"),
    ("log_uniform(0, 1)", r"log_uniform\(0.0, 1.0\): needs finite 0 < low ≤ high"),
    ("uniform(1)", r"uniform\(\) takes \(low, high\), got 1 arguments"),
])
def test_evaluation_errors_say_what_failed(text: str, message: str) -> None:
    with pytest.raises(ExprError, match=message):
        _value(text)


@pytest.mark.parametrize(("text", "what"), [
    ("__import__('os')", "the function '__import__'"),
    ("model.mu.real()", "this call"),
    ("min(1, key=2)", "this call"),
    ("x + 1", "the name 'x'"),
    ("os.path", "a key path not starting with"),
    ("'a' * 2", "the constant 'a'"),
    ("[1, 2]", "List"),
    ("lambda: 1", "Lambda"),
    ("1 @ 2", "the operator MatMult"),
    ("1 in model", "this comparison"),
    ("~1", "the operator Invert"),
])
def test_constructs_outside_the_subset_are_refused_when_read(text: str, what: str) -> None:
    with pytest.raises(ConfigError) as err:
        compile_expression(text, "sweep.set[2].value")
    msg = str(err.value)
    assert msg.startswith(f"sweep.set[2].value: expr {text!r}: ") and what in msg
    assert msg.endswith("is not allowed; allowed: numbers, key paths, arithmetic, "
                        "comparisons, 'if/else', and calls of min, max, abs, round, len, sum, "
                        "sqrt, exp, log, log10, sin, cos, tan, floor, ceil, uniform, "
                        "log_uniform")


def test_syntax_errors_and_non_strings_name_where() -> None:
    with pytest.raises(ConfigError, match=r"^w: expr '1 \+': invalid syntax"):
        compile_expression("1 +", "w")
    with pytest.raises(ConfigError, match=r"^w: expr must be a string, got 3$"):
        compile_expression(3, "w")


@pytest.mark.parametrize(("text", "want"), [
    ("0 or 5", 5), ("2 and 3", 3), ("0 and 1 / 0", 0), ("1 or 1 / 0", 1),
    ("model.mu > 1 and 1 / 0", False),
])
def test_and_or_short_circuit_and_return_the_deciding_operand(text: str, want: object) -> None:
    """As in Python: the operand that decides, and the ones after it are not evaluated."""
    assert compile_expression(text, "w").evaluate(_ctx()) == want


def test_a_skipped_operand_draws_nothing() -> None:
    """A draw in an operand that is not evaluated leaves the random stream where it was."""
    a, b = _ctx(seed=3), _ctx(seed=3)
    compile_expression("1 or uniform(0, 1)", "w").evaluate(a)
    assert a.rng.random() == b.rng.random()
