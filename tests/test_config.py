"""Scenario configs: the schema, defaults, the bad-config matrix, and the Scenario API.

``BAD_CONFIGS`` is also replayed through real subprocesses of the CLI in ``test_cli.py``.
"""

from __future__ import annotations

import inspect
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import config, config_schema
from pcbf_rt.errors import ConfigError
from pcbf_rt.models import acc, lmi, registry
from pcbf_rt.models.builtin import MODELS
from pcbf_rt.record import InfeasiblePolicy

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
SHIPPED = sorted(CONFIGS.glob("*.toml"))
PAPER = ("acc_stopped_leader", "acc_constant_speed_leader", "acc_sudden_stop",
         "lmi_double_integrator")


@dataclass(frozen=True)
class Bad:
    """A broken variant of a shipped config and what its one-line error must say."""

    id: str
    base: str
    edits: tuple[tuple[str, str], ...]
    expect: tuple[str, ...]
    text: str | None = None

    def write(self, folder: Path) -> Path:
        if self.text is not None:
            body = self.text
        else:
            body = (CONFIGS / f"{self.base}.toml").read_text(encoding="utf-8")
            for pattern, repl in self.edits:
                body, n = re.subn(pattern, repl, body, count=1, flags=re.M)
                assert n == 1, f"{self.id}: pattern {pattern!r} not found in {self.base}"
        path = folder / f"{self.id}.toml"
        path.write_text(body, encoding="utf-8")
        return path


SS, SIN, CS, LMI = ("acc_sudden_stop", "acc_sinusoid_leader", "acc_constant_speed_leader",
                    "lmi_double_integrator")
LEADER_SECTION = r'^\[signals\.leader\]\nkind = "piecewise_linear"\n.*\n.*\n'
REF_KIND = r'^kind = "constant"\nvalue'
BAD_CONFIGS = [
    Bad("toml_syntax", SS, (), ("invalid TOML", "line 1"), text="[scenario\nmodel = 'acc'\n"),
    Bad("missing_dt", SS, ((r"^dt = .*\n", ""),), ("scenario.dt: missing required key",
                                                   "number > 0")),
    Bad("missing_model", SS, ((r"^model = .*\n", ""),), ("scenario.model: missing required",)),
    Bad("missing_initial_x", SS, ((r"^x = .*\n", ""),), ("initial.x: missing required key",
                                                         "2 numbers (p, v)")),
    Bad("missing_leader", SS, ((LEADER_SECTION, ""),), ("signals.leader: missing required key",)),
    Bad("missing_signal_key", SS, ((r"^positions = .*\n", ""),),
        ("signals.leader.positions: missing required key",)),
    Bad("missing_kind", SS, ((r'^kind = "piecewise_linear"\n', ""),),
        ("signals.leader.kind: missing required key", "piecewise_linear")),
    Bad("typo_top_level", SS, ((r"^\[filter\]", "[filtr]"), (r"^\[filter\.solver\]",
                                                             "[filtr.solver]")),
        ("filtr: unknown key", "did you mean 'filter'?")),
    Bad("typo_scenario_key", SS, ((r"^horizon = ", "horizn = "),),
        ("scenario.horizn: unknown key", "did you mean 'horizon'?")),
    Bad("typo_model_key", SS, ((r"^gamma_h = ", "gamm_h = "),),
        ("model.gamm_h: unknown key", "did you mean 'gamma_h'?", "allowed keys: mu, gamma_h")),
    Bad("typo_signal_key", SS, ((r"^positions = ", "postions = "),),
        ("signals.leader.postions: unknown key", "did you mean 'positions'?")),
    Bad("type_dt_string", SS, ((r"^dt = .*", 'dt = "0.01"'),),
        ('scenario.dt = "0.01"', "expected a number > 0, got string")),
    Bad("type_guard", SS, ((r"^guard = .*", 'guard = "yes"'),),
        ('filter.guard = "yes"', "expected a boolean")),
    Bad("type_x_scalar", SS, ((r"^x = .*", "x = 0.0"),), ("initial.x = 0.0",
                                                          "expected an array of 2 numbers")),
    Bad("type_bool_number", SS, ((r"^mu = .*", "mu = true"),), ("model.mu = true",
                                                                "got boolean")),
    Bad("type_list_number", SS, ((r"^value = .*", "value = [1.0]"),),
        ("signals.reference.value = [1.0]", "expected a number")),
    Bad("unknown_model", SS, ((r'^model = "acc"', 'model = "acc2"'),),
        ('scenario.model = "acc2"', "unknown model", 'did you mean "acc"?',
         "known: acc, acc_causal, lmi")),
    Bad("model_reference_no_module", SS, ((r'^model = "acc"', 'model = "no_such_pkg.mod:make"'),),
        ('scenario.model = "no_such_pkg.mod:make"', "cannot import 'no_such_pkg.mod'",
         "ModuleNotFoundError")),
    Bad("model_reference_no_function", SS, ((r'^model = "acc"', 'model = "math:no_such"'),),
        ('scenario.model = "math:no_such"', "module 'math' has no attribute 'no_such'")),
    Bad("model_reference_malformed", SS, ((r'^model = "acc"', 'model = "a b:c"'),),
        ('scenario.model = "a b:c"', "must be 'package.module:function'")),
    Bad("model_reference_not_a_model", SS, ((r'^model = "acc"', 'model = "math:pi"'),),
        ('scenario.model = "math:pi"', "not a ModelSpec or a function")),
    Bad("steps_too_many", SS, ((r"^horizon = .*", "horizon = 1e9"),),
        ("scenario.horizon = 1000000000.0", "100,000,000,000 steps",
         "more than scenario.max_steps = 10,000,000", "raise scenario.max_steps")),
    Bad("steps_tiny_dt", SS, ((r"^dt = .*", "dt = 1e-300"),),
        ("scenario.horizon = 15.0", "steps, more than scenario.max_steps")),
    Bad("unknown_backend", SS, ((r'^backend = .*', 'backend = "gurobi"'),),
        ('filter.backend = "gurobi"', "unknown backend", "daqp, osqp, proxsuite, piqp")),
    Bad("unknown_qpsolvers_solver", SS, ((r'^backend = .*', 'backend = "qpsolvers:nosuch"'),),
        ('filter.backend = "qpsolvers:nosuch"', "not available")),
    Bad("unknown_leader_kind", SS, ((r'^kind = "piecewise_linear"', 'kind = "ramp"'),),
        ('signals.leader.kind = "ramp"', "unknown leader signal kind",
         "allowed: constant, linear, piecewise_linear, sinusoid")),
    Bad("unknown_reference_kind", SS, ((REF_KIND, 'kind = "square"\nvalue'),),
        ('signals.reference.kind = "square"', "unknown reference signal kind",
         "constant, sinusoid, piecewise_constant")),
    Bad("unknown_policy", SS, ((r'^infeasible = .*', 'infeasible = "ignore"'),),
        ('filter.infeasible = "ignore"', "unknown policy",
         "allowed: " + ", ".join(p.value for p in InfeasiblePolicy))),
    Bad("dt_zero", SS, ((r"^dt = .*", "dt = 0.0"),), ("scenario.dt = 0.0", "must be > 0")),
    Bad("dt_negative", SS, ((r"^dt = .*", "dt = -0.01"),), ("scenario.dt = -0.01",
                                                            "must be > 0")),
    Bad("dt_nan", SS, ((r"^dt = .*", "dt = nan"),), ("scenario.dt = NaN", "must be finite")),
    Bad("horizon_zero", SS, ((r"^horizon = .*", "horizon = 0"),), ("scenario.horizon = 0",
                                                                   "must be > 0")),
    Bad("dt_above_horizon", SS, ((r"^horizon = .*", "horizon = 0.005"),),
        ("scenario.dt = 0.01", "must be ≤ horizon")),
    Bad("dt_above_model_step", SS, ((r"^dt = .*", "dt = 0.5"),),
        ("scenario.dt = 0.5", "must be ≤ 0.2")),
    Bad("gamma_h_below_one", SS, ((r"^gamma_h = .*", "gamma_h = 0.5"),),
        ("model.gamma_h = 0.5", "must be ≥ 1")),
    Bad("solver_max_iter_zero", SS, ((r"^max_iter = .*", "max_iter = 0"),),
        ("filter.solver.max_iter = 0", "must be ≥ 1")),
    Bad("x_wrong_dimension", SS, ((r"^x = .*", "x = [0.0, 0.0, 0.0]"),),
        ("initial.x = [0.0, 0.0, 0.0]", "has 3 entries", "2 numbers (p, v)")),
    Bad("k_wrong_dimension", SS, ((r"^k = .*", "k = [-0.25]"),),
        ("initial.k = [-0.25]", "has 1 entry;", "(p0, v0)")),
    Bad("knots_length_mismatch", SS, ((r"^positions = .*", "positions = [2.0, 10.0, 12.0]"),),
        ("signals.leader.positions = [2.0, 10.0, 12.0]", "as many entries as times")),
    Bad("knots_not_increasing", SS, ((r"^times = .*", "times = [8.0, 0.0]"),),
        ("signals.leader.times = [8.0, 0.0]", "must increase strictly")),
    Bad("start_h_negative", SS, ((r"^x = .*", "x = [1.0, 0.0]"),),
        ("initial = ", "outside the safe set", "h = -0.75 < 0", "h0")),
    Bad("start_rho_negative", SS, ((r"^k = .*", "k = [-0.25, 2.5]"),),
        ("initial.k = [-0.25, 2.5]", "outside the safe set", "rho1(k0, 0) = -0.875 < 0")),
    Bad("leader_backwards_knots", SS, ((r"^positions = .*", "positions = [10.0, 2.0]"),),
        ("signals.leader.positions = [10.0, 2.0]", "moves backwards", "ḋ ≥ 0")),
    Bad("leader_backwards_sinusoid", SIN, ((r"^speed = 1.5", "speed = 0.5"),),
        ("signals.leader.speed = 0.5", "moves backwards", "min ḋ = -0.5")),
    Bad("leader_backwards_linear", CS, ((r"^speed = 2.0", "speed = -1.0"),),
        ("signals.leader.speed = -1.0", "moves backwards")),
    Bad("reference_length_mismatch", SIN, ((r"^omegas = .*", "omegas = [1.5]"),),
        ("signals.reference.omegas = [1.5]", "as many entries as amplitudes")),
    Bad("bad_name", SS, ((r'^name = .*', 'name = "my run/1"'),),
        ('scenario.name = "my run/1"', "letters, digits")),
    Bad("limit_not_positive", SS, ((r"\Z", "\n[limits]\nv_max = 0.0\n"),),
        ("limits.v_max = 0.0", "must be > 0")),
    Bad("lmi_limit_of_other_model", LMI, ((r"\Z", "\n[limits]\nv_max = 1.0\n"),),
        ("limits.v_max: unknown key", "allowed keys: tol")),
    Bad("lmi_k_dimension", LMI, ((r"^x = .*", "x = [0.0, 0.0]\nk = [1e-6, 1.0, 0.0]"),),
        ("initial.k = [1e-06, 1.0, 0.0]", "has 3 entries", "(b, P11, P12, P22, K1, K2)")),
    Bad("lmi_lqr_shape", LMI, ((r"^lqr_Q = .*", "lqr_Q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]"),),
        ("model.lqr_Q", "expected a 2×2 matrix")),
    Bad("lmi_lqr_indefinite", LMI, ((r"^lqr_Q = .*", "lqr_Q = [[1.0, 2.0], [2.0, 1.0]]"),),
        ("model: lqr_Q = [[1.0, 2.0], [2.0, 1.0]]", "must be positive semidefinite with q11 > 0")),
    Bad("lmi_lqr_r_zero", LMI, ((r"^lqr_R = .*", "lqr_R = [[0.0]]"),),
        ("model: lqr_R = 0.0", "must be a finite number > 0")),
    Bad("lmi_n_refine_float", LMI, ((r"^n_refine = .*", "n_refine = 1.5"),),
        ("model.n_refine = 1.5", "expected an integer ≥ 0")),
    Bad("lmi_key_of_other_model", LMI, ((r"^b0 = .*", "b0 = 1e-6\nv_max = 4.0"),),
        ("model.v_max: unknown key", "allowed keys: mu, gamma_h, gamma_R")),
    Bad("lmi_leader_not_allowed", LMI,
        ((r"^\[signals\.reference\]", '[signals.leader]\nkind = "constant"\nposition = 1.0\n\n'
                                      "[signals.reference]"),),
        ("signals.leader: unknown key", "allowed keys: reference")),
    Bad("lmi_start_outside", LMI, ((r"^x = .*", "x = [1.0, 0.0]"),),
        ("initial = ", "outside the safe set", "h = -0.866")),
    Bad("lmi_start_lmi_negative", LMI,
        ((r"^x = .*", "x = [0.0, 0.0]\nk = [1e-6, 1.0, 0.0, -1.0, 1.0, 1.7]"),),
        ("initial.k = [1e-06, 1.0, 0.0, -1.0, 1.0, 1.7]", "outside the safe set", "λ_min",
         "⪰ 0")),
]


@pytest.mark.parametrize("case", BAD_CONFIGS, ids=lambda c: c.id)
def test_bad_config_is_rejected_with_one_line(case: Bad, tmp_path: Path) -> None:
    path = case.write(tmp_path)
    with pytest.raises(ConfigError) as info:
        config.load(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: ")
    for part in case.expect:
        assert part in msg, msg


def test_matrix_covers_every_rejection_kind() -> None:
    ids = {c.id for c in BAD_CONFIGS}
    for prefix in ("missing_", "typo_", "type_", "unknown_model", "unknown_backend",
                   "unknown_leader_kind", "dt_zero", "horizon_zero", "x_wrong_dimension",
                   "start_h_negative", "start_rho_negative", "lmi_start_lmi_negative",
                   "leader_backwards_"):
        assert any(i.startswith(prefix) for i in ids), prefix


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_configs_load(path: Path) -> None:
    s = config.load(path)
    assert s.name == path.stem
    assert s.description
    assert s.model.name == tomllib.loads(path.read_text())["scenario"]["model"]
    assert s.steps == round(s.horizon / s.dt)


def test_paper_and_own_configs_are_shipped() -> None:
    names = {p.stem for p in SHIPPED}
    assert set(PAPER) <= names
    assert len(names - set(PAPER)) >= 2


def test_sudden_stop_config_is_the_paper_leader() -> None:
    s = config.load(CONFIGS / "acc_sudden_stop.toml")
    paper = acc.SCENARIOS["sudden_stop"].leader
    for t in np.linspace(0.0, 15.0, 301):
        assert s.signals["leader"].value(t) == pytest.approx(paper.value(t), abs=1e-12)


def test_minimal_acc_config_gets_the_paper_defaults() -> None:
    s = config.parse({"scenario": {"model": "acc", "horizon": 1.0, "dt": 0.01},
                      "initial": {"x": [0.0, 0.0]},
                      "signals": {"leader": {"kind": "constant", "position": 20.0}}},
                     default_name="minimal")
    assert s.name == "minimal"
    assert s.backend == "daqp"
    assert s.k0 == (-0.25, 1.0)
    assert dict(s.params) == {"mu": 0.1, "gamma_h": 5.0, "gamma_rho": 1.0, "v_max": 4.0,
                              "u_max": 1.0}
    assert s.reference()(3.0) == 1.0
    assert s.data["filter"]["solver"] == {"eps": 1e-9, "max_iter": 4000, "time_limit": 0.0}
    assert s.data["filter"]["infeasible"] == "slack"


def test_minimal_lmi_config_gets_lqr_start_and_paper_reference() -> None:
    s = config.parse({"scenario": {"model": "lmi", "horizon": 2.5, "dt": 0.01},
                      "initial": {"x": [0.0, 0.0]}}, default_name="m")
    np.testing.assert_allclose(s.k0, lmi.make_model().k0)
    for t in (0.0, 0.3, 1.1):
        assert s.reference()(t) == pytest.approx(lmi.reference().value(t))


@pytest.mark.parametrize(("name", "make", "own"), [("acc", acc.make_model, {"a_max"}),
                                                    ("acc_causal", acc.make_model, set()),
                                                    ("lmi", lmi.make_model, set())])
def test_model_table_defaults_match_make_model(name: str, make, own: set[str]) -> None:
    """Every builder option is a config key of its model, with the builder's default."""
    table = MODELS[name].params
    sig = inspect.signature(make).parameters
    for key in table.keys:
        assert key.name in sig, key.name
        assert key.default == sig[key.name].default, key.name
    keywords = {n for n, p in sig.items() if p.kind is p.KEYWORD_ONLY and n != "k0"}
    assert keywords - own == {k.name for k in table.keys}, "every option is a config key"


def test_registry_names_and_shipped_models() -> None:
    assert set(registry.names()) == set(MODELS)
    assert set(MODELS) >= {"acc", "acc_causal", "lmi", "hocbf_acc"}
    for path in SHIPPED:
        s = config.load(path)
        assert s.layout.state_names and s.layout.param_names
        assert s.model.name in MODELS
    s = config.load(CONFIGS / "lmi_double_integrator.toml")
    assert s.layout.param_names == lmi.PARAM_NAMES


def test_overrides_revalidate_and_name_the_override() -> None:
    s = config.load(CONFIGS / "acc_stopped_leader.toml")
    fast = s.with_overrides(dt=0.05, backend="osqp")
    assert (fast.dt, fast.backend, fast.steps) == (0.05, "osqp", 300)
    again = fast.with_overrides(backend="piqp")  # earlier overrides are kept
    assert (again.dt, again.backend, again.name) == (0.05, "piqp", "acc_stopped_leader")
    data = config.parse(tomllib.loads((CONFIGS / "acc_stopped_leader.toml").read_text().replace(
        'name = "acc_stopped_leader"\n', "")), default_name="from_data")
    assert data.with_overrides(dt=0.1).name == "from_data"
    with pytest.raises(ConfigError, match=r"scenario\.dt = 0\.5: must be ≤ 0\.2.*\(from the dt "
                                          r"override\)$"):
        s.with_overrides(dt=0.5)
    with pytest.raises(ConfigError, match=r"filter\.backend = \"nope\".*backend override\)$"):
        config.load(CONFIGS / "acc_stopped_leader.toml", backend="nope")


def test_run_equals_run_of_the_overridden_scenario() -> None:
    s = config.load(CONFIGS / "acc_sudden_stop.toml")
    a = s.run(dt=0.05)
    b = config.load(CONFIGS / "acc_sudden_stop.toml", dt=0.05).run()
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.k, b.k)
    assert a.steps == 300


def test_scenario_run_matches_the_model_api() -> None:
    s = config.load(CONFIGS / "acc_constant_speed_leader.toml", dt=0.05)
    traj = s.run()
    from pcbf_rt import SafetyFilter, simulate

    sc = acc.SCENARIOS["constant_speed_leader"]
    ref = simulate(SafetyFilter(acc.make_model(sc.leader), "daqp", 0.05), sc.x0, sc.horizon,
                   lambda t: 1.0)
    np.testing.assert_allclose(traj.x, ref.x, atol=1e-12)
    np.testing.assert_allclose(traj.rho, ref.rho, atol=1e-12)
    assert s.violations(traj) == acc.violations(ref.t, ref.x, ref.u, sc.leader)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        config.load(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="is a directory"):
        config.load(tmp_path)
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"name = '\xe9'\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        config.load(bad)
    odd = tmp_path / "two words.toml"
    odd.write_text((CONFIGS / "acc_sudden_stop.toml").read_text().replace(
        'name = "acc_sudden_stop"\n', ""))
    with pytest.raises(ConfigError, match=r"scenario\.name = null: missing, and the file name"):
        config.load(odd)


def test_every_config_key_is_documented() -> None:
    doc = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    for model, rows in config.reference_rows().items():
        for key, _type, _default, _doc in rows:
            assert f"`{key}`" in doc, f"{model}: {key} missing from docs/cli.md"
    for kind_table in (config_schema.LEADER.variants, config_schema.REFERENCE.variants,
                       config_schema.SIGNAL.variants):
        for kind, table in kind_table.items():
            assert f'`"{kind}"`' in doc, kind
            for key in table.keys:
                assert f"`{key.name}`" in doc, (kind, key.name)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_documented_model_defaults_are_current(model: str) -> None:
    doc = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    section = doc.split(f"### Model `{model}`", 1)[1].split("\n### ", 1)[0]
    rows = {line.split("|")[1].strip(): line.split("|")[3].strip()
            for line in section.splitlines() if line.startswith("| `model.")}
    for key in MODELS[model].params.keys:
        default = rows[f"`model.{key.name}`"]
        if isinstance(key.default, bool):
            assert default == f"`{str(key.default).lower()}`", key.name
        elif isinstance(key.default, (int, float)):
            assert float(default.strip("`")) == key.default, key.name
