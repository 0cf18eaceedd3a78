"""Design files (schema 2): round trip, generated README and JSON Schema, every error named."""

from __future__ import annotations

import copy
import json
import re
import tomllib

import jsonschema
import pytest
from pipeline_toys import DESIGN_FILES, DESIGNS
from pydantic import ValidationError

from workbench.errors import SpecError
from workbench.pipeline import (
    DesignErrors,
    design_hash,
    design_to_toml,
    load_design,
    parse_design,
    with_changes,
    with_seed,
)
from workbench.pipeline._export import readme_text, schema_text

GOOD = {
    "schema_version": 2,
    "name": "t",
    "vehicle": {"preset": "bebop2", "overrides": {"mass": 0.45}},
    "model": {"kind": "rotor_failure", "failed_rotor": 4},
    "controllers": {
        "hinf": {
            "kind": "hinf_loopsyn",
            "synthesis": {"method": "loopsyn", "target": {"kind": "integrator", "crossover": 12.0}},
        }
    },
    "scenarios": {"recovery": {"duration": 2.0}},
    "requirements": [{"metric": "max_abs_roll_pitch", "max": 0.05, "after": 1}],
}

HOVER = {
    "schema_version": 2,
    "name": "h",
    "vehicle": {"preset": "crazyflie21"},
    "model": {"kind": "hover"},
    "controllers": {"pd": {"kind": "cascaded_pd"}},
    "scenarios": {"hold": {"duration": 2.0}},
}


def good(**changes):
    raw = copy.deepcopy(GOOD)
    raw.update(changes)
    return raw


def _errors(raw, file="bad.toml") -> list[SpecError]:
    with pytest.raises(DesignErrors) as info:
        parse_design(raw, file=file)
    errs = info.value.errors
    assert errs and all(e.file == file for e in errs), errs
    return errs


def _by_key(raw) -> dict:
    return {e.path: e.msg for e in _errors(raw)}


def test_the_four_designs_exist():
    names = {p.name for p in DESIGN_FILES}
    assert {
        "flagship.toml",
        "crazyflie_rotor_failure.toml",
        "crazyflie_rotor_failure_paper.toml",
        "crazyflie_wind_pd.toml",
    } <= names


# ------------------------------------------------------------------ round trip


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.name)
def test_round_trip_of_every_design(path, tmp_path):
    d = load_design(path)
    assert d.schema_version == 2 and d.name == path.stem
    text = design_to_toml(d)
    out = tmp_path / path.name
    out.write_text(text, encoding="utf-8")
    d2 = load_design(out)
    assert d2 == d
    assert design_hash(d2) == design_hash(d) == d.hash and len(d.hash) == 64
    assert design_to_toml(d2) == text  # the resolved TOML is a fixed point
    # the resolved TOML is plain TOML with every default written out
    assert tomllib.loads(text) == d.to_dict()


def test_defaults_are_filled_and_the_name_comes_from_the_file(tmp_path):
    raw = good()
    del raw["name"]
    p = tmp_path / "my_design.toml"
    p.write_text(design_to_toml(parse_design({**raw, "name": "x"})).replace('name = "x"\n', ""))
    d = load_design(p)
    assert d.name == "my_design"
    assert d.simulation.physics_hz == 2000.0 and d.simulation.fidelity == ("ideal", "realistic")
    assert d.requirements[0].fidelity == ("ideal", "realistic")
    assert d.requirements[0].variants == () and d.requirements[0].scenarios == ()
    assert d.vehicle.overrides == {"mass": 0.45}
    assert d.controllers["hinf"].rate_hz == 500.0
    assert d.controllers["hinf"].reduction.method == "certified"
    assert d.scenarios["recovery"].reference.kind == "hold"
    assert d.scenarios["recovery"].initial_states.count == 100
    assert d.report.formats == ("html",)


def test_sections_are_frozen():
    d = parse_design(good())
    with pytest.raises(ValidationError):
        d.scenarios["recovery"].duration = 3.0
    with pytest.raises(ValidationError):
        d.simulation.seed = 3
    with pytest.raises(ValidationError):
        d.controllers["hinf"].synthesis.gamma_factor = 2.0
    with pytest.raises(ValidationError):
        d.name = "other"
    assert isinstance(d.requirements, tuple) and isinstance(d.simulation.fidelity, tuple)


def test_frozen_all_the_way_down_no_table_changes_in_place():
    """A design is frozen: its tables of named things cannot be changed behind its hash."""
    d = parse_design(good())
    before = d.hash
    for table, key, value in (
        (d.vehicle.overrides, "mass", 1.0),
        (d.controllers, "other", d.controllers["hinf"]),
        (d.scenarios, "other", d.scenarios["recovery"]),
    ):
        with pytest.raises(TypeError):
            table[key] = value
    assert d.hash == before


def test_hash_changes_with_any_value_and_the_seed():
    d = parse_design(good())
    assert design_hash(d) != design_hash(with_seed(d, 7))
    raw = good()
    raw["controllers"]["hinf"]["synthesis"]["target"]["crossover"] = 12.5
    assert design_hash(parse_design(raw)) != design_hash(d)
    assert with_seed(d, 7).simulation.seed == 7 == with_seed(d, 7).seed
    assert d.simulation.seed == 0  # the original is unchanged
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(SpecError) as info:
            with_seed(d, bad)
        assert info.value.path == "simulation.seed"


def test_load_design_seed_overrides_the_file(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(design_to_toml(parse_design(good())))
    assert load_design(p, seed=11).simulation.seed == 11
    assert load_design(p).simulation.seed == 0


def test_with_changes_replaces_by_dotted_key_and_checks_like_a_file():
    d = parse_design(good())
    e = with_changes(
        d,
        {
            "scenarios.recovery.duration": 4.0,
            "controllers.hinf.reduction.method": "none",
            "simulation.fidelity": ("ideal",),
            "requirements": [{"metric": "diverged_fraction", "max": 0.0, "fidelity": ["ideal"]}],
        },
    )
    assert e.scenarios["recovery"].duration == 4.0
    assert e.controllers["hinf"].reduction.method == "none"
    assert e.simulation.fidelity == ("ideal",)
    assert [r.metric for r in e.requirements] == ["diverged_fraction"]
    assert d.scenarios["recovery"].duration == 2.0 and d.simulation.fidelity == (
        "ideal",
        "realistic",
    )
    with pytest.raises(DesignErrors) as info:
        with_changes(d, {"scenarios.recovery.duration": -1.0})
    assert [x.path for x in info.value.errors] == ["scenarios.recovery.duration"]
    with pytest.raises(DesignErrors) as info:  # cross-field rules too
        with_changes(d, {"scenarios.recovery.duration": 0.5})
    assert [x.path for x in info.value.errors] == ["requirements[0].after"]
    with pytest.raises(DesignErrors):
        with_changes(d, {"name.sub": 1})  # not a table


@pytest.mark.parametrize(
    "change,key",
    [
        ({"vehicle.preset": "bebop"}, "vehicle.preset"),
        ({"vehicle.overrides": {"omega_mx": 1000.0}}, "vehicle.overrides.omega_mx"),
        ({"model.failed_rotor": 7}, "model.failed_rotor"),
    ],
    ids=["preset", "override", "rotor"],
)
def test_with_changes_checks_the_vehicle_like_a_file(change, key):
    """``with_changes`` is "checked like a file": the vehicle rules too."""
    d = parse_design(good())
    with pytest.raises(DesignErrors) as info:
        with_changes(d, change)
    assert key in [e.path for e in info.value.errors]


# ------------------------------------------------------------------ generated files


def test_readme_is_generated_and_current():
    text = (DESIGNS / "README.md").read_text(encoding="utf-8")
    assert text == readme_text(), "designs/README.md is stale: run make schema"


def test_schema_json_is_generated_and_current():
    text = (DESIGNS / "schema.json").read_text(encoding="utf-8")
    assert text == schema_text(), "designs/schema.json is stale: run make schema"


def test_make_schema_regenerates_both_files(tmp_path):
    """``make schema``, which the README and the stale-file messages name, exists and writes them."""
    from pipeline_toys import ROOT

    from workbench.pipeline import _export

    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    rule = re.search(r"^schema:.*\n((?:\t.*\n?)+)", makefile, re.M)
    assert rule is not None, "Makefile has no schema target"
    assert "workbench.pipeline._export" in rule.group(1)
    written = _export.write(tmp_path)
    assert [p.name for p in written] == ["README.md", "schema.json"]
    assert (tmp_path / "README.md").read_text(encoding="utf-8") == readme_text()
    assert (tmp_path / "schema.json").read_text(encoding="utf-8") == schema_text()


PROFILE_KINDS = ("force", "torque")
PROFILE = "'force' or 'torque'"


def _walk(t, pre=""):
    """Every key a design file writes, in the README's notation."""
    for k, v in t.items():
        key = f"{pre}.{k}" if pre else k
        if pre in ("controllers", "scenarios"):
            key = f"{pre}.<name>"
        if isinstance(v, dict) and key != "vehicle.overrides":
            if key.endswith(".reference"):
                key += f" (kind = {v.get('kind', 'hold')!r})"
            yield from _walk(v, key)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                k2 = key + "[]"
                if "kind" in item:  # one table documents both profile kinds
                    tag = repr(item["kind"])
                    k2 += f" (kind = {PROFILE if item['kind'] in PROFILE_KINDS else tag})"
                yield from _walk(item, k2)
        else:
            yield key


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.name)
def test_readme_documents_every_key_the_designs_use(path):
    readme = readme_text()
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    for key in _walk(raw):
        assert f"`{key}`" in readme, key


def test_readme_rows_of_kinds_name_real_kinds():
    """Rows of tables with a ``kind`` say which kind they belong to, by its tag."""
    readme = readme_text()
    assert "Undefined" not in readme
    tags = re.findall(r"\(kind = ([^)]*)\)", readme)
    assert tags
    for inside in tags:
        names = re.findall(r"'([a-z_]+)'", inside)
        assert names, inside
    for kind in ("force", "torque", "gusts", "partial", "rotor_loss", "inertia", "min_jerk"):
        assert any(f"'{kind}'" in inside for inside in tags), kind


def test_readme_lists_every_metric_and_kind():
    from workbench.pipeline import METRICS, all_kinds

    readme = readme_text()
    for m in METRICS:
        assert f"`{m}`" in readme
    for k in all_kinds():
        assert f"with kind = `{k}`" in readme


# ------------------------------------------------------------------ the JSON Schema


@pytest.fixture(scope="module")
def validator():
    schema = json.loads((DESIGNS / "schema.json").read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.name)
def test_schema_accepts_every_design_file(validator, path):
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    errors = [e.message for e in validator.iter_errors(raw)]
    assert errors == []


def _set(raw, key, value):
    *parts, last = key.split(".")
    node = raw
    for p in parts:
        node = node[p]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value


_DELETE = object()
MUTATIONS = {
    "unknown top-level key": ("simulation.bogus", 1.0),
    "unknown key in a variant": ("controllers.hinf.synthesis.gamma_factr", 1.2),
    "a string where a number goes": ("scenarios.recovery.duration", "5"),
    "a boolean where a number goes": ("simulation.physics_hz", True),
    "an unknown controller kind": ("controllers.hinf.kind", "lqr"),
    "a missing required key": ("vehicle", _DELETE),
    "a missing required key of a variant": ("controllers.hinf.synthesis", _DELETE),
    "a name that is a path": ("name", "../escape"),
}


@pytest.mark.parametrize("what", sorted(MUTATIONS))
def test_schema_rejects_a_mutated_design(validator, what):
    raw = tomllib.loads((DESIGNS / "flagship.toml").read_text(encoding="utf-8"))
    _set(raw, *MUTATIONS[what])
    assert list(validator.iter_errors(raw)), what


@pytest.mark.parametrize("what", sorted(MUTATIONS))
def test_the_loader_refuses_what_the_schema_refuses(what):
    """``designs/schema.json`` and ``load_design`` agree on what a design file is."""
    raw = tomllib.loads((DESIGNS / "flagship.toml").read_text(encoding="utf-8"))
    key, value = MUTATIONS[what]
    _set(raw, key, value)
    errs = _errors(raw, file="flagship.toml")
    assert any(e.path.split(".")[0] == key.split(".")[0] for e in errs), errs


# ------------------------------------------------------------------ errors


def test_every_error_is_collected_with_file_and_dotted_key():
    raw = good()
    raw["scenarios"]["recovery"]["initial_states"] = {"cuont": 5}  # misspelt key
    raw["simulation"] = {"seed": 1.5}  # wrong type
    raw["requirements"][0]["max"] = -0.05  # out of range
    del raw["model"]  # missing section
    errs = _errors(raw)
    by_key = {e.path: e for e in errs}
    assert set(by_key) == {
        "scenarios.recovery.initial_states.cuont",
        "simulation.seed",
        "requirements[0].max",
        "model",
    }
    assert "unknown key" in by_key["scenarios.recovery.initial_states.cuont"].msg
    assert "did you mean 'count'" in by_key["scenarios.recovery.initial_states.cuont"].msg
    assert "1.5" in by_key["simulation.seed"].msg and "integer" in by_key["simulation.seed"].msg
    msg = by_key["requirements[0].max"].msg
    assert "-0.05" in msg and "0" in msg.split("-0.05", 1)[1]
    assert "greater than or equal" in msg or ">=" in msg
    assert "missing" in by_key["model"].msg and "expected" in by_key["model"].msg
    # one line per error, each starting with the file and the key
    lines = str(DesignErrors(errs, "bad.toml")).splitlines()
    assert len(lines) == 4
    assert {line.split(": ")[1] for line in lines} == set(by_key)
    assert all(line.startswith("bad.toml: ") for line in lines)


def _misspelt(case):
    raw = good()
    sc = raw["scenarios"]["recovery"]
    hinf = raw["controllers"]["hinf"]
    if case == "variant":
        hinf["synthesis"]["tagret"] = hinf["synthesis"].pop("target")
        return raw, "controllers.hinf.synthesis.tagret", "target"
    if case == "variant top level":
        hinf["rate_hx"] = 500.0
        return raw, "controllers.hinf.rate_hx", "rate_hz"
    if case == "reference":
        sc["reference"] = {"kind": "step", "targt": [1.0, 0.0, 0.0]}
        return raw, "scenarios.recovery.reference.targt", "target"
    sc["faults"] = [{"kind": "partial", "rotor": 1, "efectiveness": 0.5}]
    return raw, "scenarios.recovery.faults[0].efectiveness", "effectiveness"


@pytest.mark.parametrize("case", ["variant", "variant top level", "reference", "fault"])
def test_a_misspelt_key_is_named_by_the_key_of_the_file(case):
    """The dotted key of an error is the key as written in the file (no union tags)."""
    raw, misspelt, meant = _misspelt(case)
    errs = _by_key(raw)
    assert misspelt in errs, errs
    assert f"did you mean {meant!r}" in errs[misspelt]


@pytest.mark.parametrize("scenario", ["hold", "step", "partial"])
def test_a_scenario_named_like_a_kind_keeps_its_name_in_error_keys(scenario):
    """The wind design's scenarios are called ``step`` and ``hold``, as reference kinds are."""
    raw = copy.deepcopy(HOVER)
    raw["scenarios"] = {scenario: {"durraton": 5.0}}
    errs = _by_key(raw)
    assert set(errs) == {f"scenarios.{scenario}.durraton", f"scenarios.{scenario}.duration"}
    assert "did you mean 'duration'" in errs[f"scenarios.{scenario}.durraton"]


def test_a_variant_named_like_a_kind_keeps_its_name_in_error_keys():
    raw = copy.deepcopy(HOVER)
    raw["controllers"] = {"pid": {"kind": "pid", "kp_pso": [1.0, 1.0, 1.0]}}
    errs = _by_key(raw)
    assert set(errs) == {"controllers.pid.kp_pso"}, errs
    assert "did you mean 'kp_pos'" in errs["controllers.pid.kp_pso"]


@pytest.mark.parametrize(
    "section,value,key",
    [
        (
            "controllers.hinf.synthesis.target",
            {"kind": "integrator", "crossover": -15.0},
            "controllers.hinf.synthesis.target.crossover",
        ),
        (
            "scenarios.recovery.faults",
            [{"kind": "partial", "rotor": 1, "effectiveness": 1.5}],
            "scenarios.recovery.faults[0].effectiveness",
        ),
        (
            "scenarios.recovery.reference",
            {"kind": "waypoints", "points": [[0, 0, 0], [1, 0, 0]], "durations": [1.0, 2.0]},
            "scenarios.recovery.reference.durations",
        ),
    ],
    ids=["variant", "fault", "reference"],
)
def test_an_out_of_range_value_is_named_by_the_key_of_the_file(section, value, key):
    raw = good()
    _set(raw, section, value)
    errs = _by_key(raw)
    assert list(errs) == [key], errs


def test_a_string_where_a_number_goes_is_refused():
    raw = good()
    raw["scenarios"]["recovery"]["duration"] = "5"
    errs = _by_key(raw)
    assert "scenarios.recovery.duration" in errs, errs
    msg = errs["scenarios.recovery.duration"]
    assert "'5'" in msg and "number" in msg


@pytest.mark.parametrize("key", ["vehicle.overrides.mass", "simulation.physics_hz"])
def test_a_boolean_for_a_float_is_refused(key):
    raw = good(simulation={"physics_hz": 2000.0})
    _set(raw, key, True)
    errs = _by_key(raw)
    assert key in errs, errs
    assert "got true" in errs[key]  # the value as TOML spells it


def test_a_wrong_type_names_the_value_and_what_was_expected():
    raw = good()
    raw["model"]["failed_rotor"] = "four"
    errs = _by_key(raw)
    assert list(errs) == ["model.failed_rotor"]
    assert "'four'" in errs["model.failed_rotor"] and "integer" in errs["model.failed_rotor"]


@pytest.mark.parametrize(
    "key,value,meant",
    [
        ("model.kind", "rotor_failur", "rotor_failure"),
        ("requirements[0].metric", "max_abs_rol_pitch", "max_abs_roll_pitch"),
        ("controllers.hinf.kind", "hinf_loopsin", "hinf_loopsyn"),
        ("scenarios.recovery.faults[0].kind", "partal", "partial"),
    ],
    ids=["model kind", "metric", "controller kind", "fault kind"],
)
def test_a_misspelt_choice_gets_a_did_you_mean(key, value, meant):
    raw = good()
    raw["scenarios"]["recovery"]["faults"] = [{"kind": "partial", "rotor": 1, "effectiveness": 0.5}]
    if key.startswith("requirements"):
        raw["requirements"][0]["metric"] = value
    elif key.startswith("scenarios"):
        raw["scenarios"]["recovery"]["faults"][0]["kind"] = value
    else:
        _set(raw, key, value)
    errs = _by_key(raw)
    assert key in errs, errs
    assert repr(value) in errs[key] and f"did you mean {meant!r}" in errs[key]


def test_a_missing_controller_kind_lists_the_kinds():
    raw = good()
    del raw["controllers"]["hinf"]["kind"]
    errs = _by_key(raw)
    assert "controllers.hinf.kind" in errs, errs
    for k in ("hinf_loopsyn", "cascaded_pd", "pid"):
        assert k in errs["controllers.hinf.kind"]


def test_missing_sections_name_what_they_hold():
    raw = good()
    del raw["scenarios"]
    del raw["controllers"]["hinf"]["synthesis"]
    errs = _by_key(raw)
    assert set(errs) == {"scenarios", "controllers.hinf.synthesis"}, errs
    assert all(m.startswith("missing") for m in errs.values())
    assert "scenarios" in errs["scenarios"]


def test_a_version_1_file_is_told_what_changed(tmp_path):
    p = tmp_path / "old.toml"
    p.write_text(
        "schema_version = 1\n[synthesis]\nmethod = 'loopsyn'\n[verification]\nduration = 5.0\n"
    )
    with pytest.raises(DesignErrors) as info:
        load_design(p)
    (e,) = info.value.errors
    assert e.path == "schema_version" and e.file == str(p)
    for moved in (
        "[controllers.<name>]",
        "hinf_loopsyn",
        "[scenarios.<name>]",
        "[simulation]",
        "[[requirements]]",
        "rate_hz",
    ):
        assert moved in e.msg, moved
    errs = _by_key(good(schema_version=3))
    assert list(errs) == ["schema_version"] and "3" in errs["schema_version"]


@pytest.mark.parametrize("name", ["../escape", "a/b", ".hidden", "", "x" * 65])
def test_a_name_that_is_not_a_folder_name_is_refused(name):
    errs = _by_key(good(name=name))
    assert list(errs) == ["name"]


def test_a_variant_or_scenario_name_that_is_a_path_is_refused():
    raw = good()
    raw["controllers"] = {"../k": raw["controllers"]["hinf"]}
    errs = _errors(raw)
    assert len(errs) == 1 and errs[0].path.startswith("controllers")
    assert "'../k'" in errs[0].msg
    raw = good()
    raw["scenarios"] = {"a/b": raw["scenarios"]["recovery"]}
    raw["requirements"] = []
    errs = _errors(raw)
    assert len(errs) == 1 and errs[0].path.startswith("scenarios")


def test_the_file_name_is_a_checked_name(tmp_path):
    raw = good()
    del raw["name"]
    p = tmp_path / "has space.toml"
    p.write_text(design_to_toml(parse_design(good())).replace('name = "t"\n', ""))
    with pytest.raises(DesignErrors) as info:
        load_design(p)
    assert [e.path for e in info.value.errors] == ["name"]


# ------------------------------------------------------------------ cross-field rules


def test_requirements_must_name_known_variants_and_scenarios():
    raw = good()
    raw["requirements"][0]["variants"] = ["hnf"]
    raw["requirements"][0]["scenarios"] = ["recovry"]
    errs = _by_key(raw)
    assert set(errs) == {"requirements[0].variants", "requirements[0].scenarios"}
    assert "'hnf'" in errs["requirements[0].variants"]
    assert "did you mean 'hinf'" in errs["requirements[0].variants"]
    assert "did you mean 'recovery'" in errs["requirements[0].scenarios"]


def test_a_requirement_at_a_fidelity_not_simulated_is_refused():
    errs = _by_key(good(simulation={"fidelity": ["ideal"]}))
    assert list(errs) == ["requirements[0].fidelity"]
    assert "realistic is not in simulation.fidelity" in errs["requirements[0].fidelity"]


def test_after_must_be_before_the_end_of_every_scenario_it_applies_to():
    raw = good()
    raw["scenarios"]["long"] = {"duration": 10.0}
    raw["requirements"] = [
        {"metric": "diverged_fraction", "max": 0.0, "after": 3.0},
        {"metric": "diverged_fraction", "max": 0.0, "after": 3.0, "scenarios": ["long"]},
    ]
    errs = _by_key(raw)
    assert list(errs) == ["requirements[0].after"]  # [1] applies only to the 10 s scenario
    assert "scenarios.recovery.duration = 2 s" in errs["requirements[0].after"]
    assert "3" in errs["requirements[0].after"]


@pytest.mark.parametrize("rate,expect", [(300.0, "divisor"), (4000.0, "at most")])
def test_a_controller_rate_must_divide_the_physics_rate(rate, expect):
    raw = good()
    raw["controllers"]["hinf"]["rate_hz"] = rate
    errs = _by_key(raw)
    assert list(errs) == ["controllers.hinf.rate_hz"]
    assert expect in errs["controllers.hinf.rate_hz"] and "2000" in errs["controllers.hinf.rate_hz"]
    raw["simulation"] = {"physics_hz": 12 * rate}  # a whole multiple is fine
    parse_design(raw)


def test_a_kind_that_cannot_fly_the_model_is_refused():
    raw = good()
    raw["controllers"]["pd"] = {"kind": "cascaded_pd"}
    raw["controllers"]["pi"] = {"kind": "pid"}
    errs = _by_key(raw)
    assert set(errs) == {"controllers.pd.kind", "controllers.pi.kind"}
    assert "'cascaded_pd'" in errs["controllers.pd.kind"]
    assert (
        "'rotor_failure'" in errs["controllers.pd.kind"] and "hover" in errs["controllers.pd.kind"]
    )
    parse_design(HOVER)  # and flies a hover model


def test_model_rotor_rules():
    raw = good()
    del raw["model"]["failed_rotor"]
    assert list(_by_key(raw)) == ["model.failed_rotor"]
    raw = copy.deepcopy(HOVER)
    raw["model"]["failed_rotor"] = 2
    assert list(_by_key(raw)) == ["model.failed_rotor"]
    raw = good()
    raw["model"]["failed_rotor"] = 5
    errs = _by_key(raw)
    assert list(errs) == ["model.failed_rotor"] and "1..4" in errs["model.failed_rotor"]
    raw = good()
    raw["scenarios"]["recovery"]["faults"] = [{"kind": "rotor_loss", "rotor": 7, "at": 1.0}]
    errs = _by_key(raw)
    assert list(errs) == ["scenarios.recovery.faults[0].rotor"]


def test_every_cross_field_problem_is_named_at_once():
    raw = good()
    raw["controllers"]["hinf"]["reduction"] = {"method": "fixed"}
    raw["controllers"]["hinf"]["rate_hz"] = 300.0
    raw["simulation"] = {"fidelity": ["ideal"]}
    raw["requirements"].append(
        {"metric": "diverged_fraction", "max": 0.0, "after": 2.0, "fidelity": ["ideal"]}
    )
    errs = _by_key(raw)
    assert set(errs) == {
        "controllers.hinf.reduction.order",
        "controllers.hinf.rate_hz",
        "requirements[0].fidelity",
        "requirements[1].after",
    }


def test_field_and_cross_field_problems_are_named_together():
    """All errors at once: a bad section does not hide the cross-field errors of the others."""
    raw = good()
    del raw["model"]["failed_rotor"]  # model section
    raw["controllers"]["hinf"]["reduction"] = {"method": "fixed"}  # cross-field (variant)
    raw["controllers"]["hinf"]["rate_hz"] = 300.0  # cross-field (simulation)
    errs = _by_key(raw)
    assert set(errs) == {
        "model.failed_rotor",
        "controllers.hinf.reduction.order",
        "controllers.hinf.rate_hz",
    }


def test_unknown_vehicle_preset_and_override_are_named():
    raw = good(vehicle={"preset": "bebop", "overrides": {}})
    errs = _by_key(raw)
    assert "did you mean 'bebop2'" in errs["vehicle.preset"]
    errs = _by_key(good(vehicle={"preset": "bebop2", "overrides": {"omega_mx": 1000.0}}))
    assert "did you mean 'omega_max'" in errs["vehicle.overrides.omega_mx"]
    errs = _by_key(good(vehicle={"preset": "bebop2", "overrides": {"mass": -0.5}}))
    (key,) = errs
    assert key.startswith("vehicle.overrides")
    assert "mass" in key + errs[key] and "-0.5" in errs[key]


def test_bad_toml_and_a_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("schema_version = 2\n[vehicle\n")
    with pytest.raises(DesignErrors) as info:
        load_design(p)
    assert str(info.value).startswith(f"{p}: <toml>: not valid TOML")
    with pytest.raises(DesignErrors) as info:
        load_design(tmp_path / "nope.toml")
    assert "cannot read" in str(info.value)
