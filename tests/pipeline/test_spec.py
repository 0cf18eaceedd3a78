"""Design files: round trip, every error collected with file and dotted key, README in sync."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path

import pytest

from workbench.errors import SpecError
from workbench.pipeline import (DesignErrors, design_hash, design_to_toml, load_design,
                                parse_design, schema_markdown, with_seed)

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = sorted((ROOT / "designs").glob("*.toml"))

GOOD = {
    "schema_version": 1,
    "name": "t",
    "vehicle": {"preset": "bebop2", "overrides": {"mass": 0.45}},
    "model": {"kind": "rotor_failure", "failed_rotor": 4},
    "synthesis": {"method": "loopsyn", "target": {"kind": "integrator", "crossover": 12.0}},
    "verification": {"duration": 2.0,
                     "requirements": [{"metric": "max_abs_roll_pitch", "max": 0.05, "after": 1}]},
}


def test_the_three_designs_exist():
    names = {p.name for p in DESIGNS}
    assert {"flagship.toml", "crazyflie_rotor_failure.toml",
            "crazyflie_rotor_failure_paper.toml"} <= names


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.name)
def test_round_trip_of_every_design(path, tmp_path):
    d = load_design(path)
    text = design_to_toml(d)
    out = tmp_path / path.name
    out.write_text(text)
    d2 = load_design(out)
    assert d2 == d
    assert design_hash(d2) == design_hash(d)
    # the resolved TOML is a fixed point
    assert design_to_toml(d2) == text


def test_defaults_are_filled_and_name_comes_from_file(tmp_path):
    raw = copy.deepcopy(GOOD)
    del raw["name"]
    p = tmp_path / "my_design.toml"
    p.write_text(design_to_toml(parse_design({**raw, "name": "x"})).replace('name = "x"\n', ""))
    d = load_design(p)
    assert d.name == "my_design"
    assert d.verification.physics_hz == 2000.0
    assert d.verification.requirements[0].fidelity == ("ideal", "realistic")
    assert d.vehicle.overrides.as_dict() == {"mass": 0.45}
    # frozen all the way down
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.verification.duration = 3.0


def test_hash_changes_with_any_value_and_seed():
    d = parse_design(GOOD)
    assert design_hash(d) != design_hash(with_seed(d, 7))
    raw = copy.deepcopy(GOOD)
    raw["synthesis"]["target"]["crossover"] = 12.5
    assert design_hash(parse_design(raw)) != design_hash(d)
    assert with_seed(d, 7).verification.seed == 7
    with pytest.raises(SpecError):
        with_seed(d, -1)


def _errors(raw, file="bad.toml"):
    with pytest.raises(DesignErrors) as info:
        parse_design(raw, file=file)
    return info.value.errors


def test_every_error_is_collected_with_file_and_dotted_key():
    raw = copy.deepcopy(GOOD)
    raw["synthesis"]["tagret"] = raw["synthesis"].pop("target")       # misspelt key
    raw["verification"]["duration"] = "5"                              # wrong type
    raw["verification"]["initial_states"] = {"count": 0}               # out of range
    del raw["model"]                                                   # missing section
    errs = _errors(raw)
    by_key = {e.path: e for e in errs}
    assert set(by_key) == {"synthesis.tagret", "verification.duration",
                           "verification.initial_states.count", "model"}
    assert all(e.file == "bad.toml" for e in errs)
    assert "did you mean 'target'" in by_key["synthesis.tagret"].msg
    assert "'5'" in by_key["verification.duration"].msg and "number" in by_key["verification.duration"].msg
    assert "0" in by_key["verification.initial_states.count"].msg and ">= 1" in \
        by_key["verification.initial_states.count"].msg
    assert "missing required section" in by_key["model"].msg
    # one line per error, each starting with the file
    lines = str(DesignErrors(errs, "bad.toml")).splitlines()
    assert len(lines) == 4 and all(line.startswith("bad.toml: ") for line in lines)


def test_choice_errors_suggest_and_array_of_tables_are_indexed():
    raw = copy.deepcopy(GOOD)
    raw["model"]["kind"] = "rotor_failur"
    raw["verification"]["requirements"].append({"metric": "max_abs_rol_pitch", "max": 1.0})
    raw["verification"]["requirements"].append({"metric": "diverged_fraction", "max": -1.0})
    errs = {e.path: e.msg for e in _errors(raw)}
    assert "did you mean 'rotor_failure'" in errs["model.kind"]
    assert "did you mean 'max_abs_roll_pitch'" in errs["verification.requirements[1].metric"]
    assert ">= 0" in errs["verification.requirements[2].max"]


def test_cross_field_rules():
    raw = copy.deepcopy(GOOD)
    del raw["model"]["failed_rotor"]
    raw["reduction"] = {"method": "fixed"}
    raw["verification"]["controller_hz"] = 300.0   # not a divisor of 2000 Hz
    errs = {e.path: e.msg for e in _errors(raw)}
    assert set(errs) == {"model.failed_rotor", "reduction.order", "verification.controller_hz"}
    raw = copy.deepcopy(GOOD)
    raw["verification"]["fidelity"] = ["ideal"]           # the requirement asks for both
    raw["verification"]["requirements"].append({"metric": "diverged_fraction", "max": 0.0,
                                                "after": 2.0})   # not before the end
    errs = {e.path: e.msg for e in _errors(raw)}
    assert "realistic is not in verification.fidelity" in errs["verification.requirements[0].fidelity"]
    assert "expected less than duration = 2 s" in errs["verification.requirements[1].after"]
    assert len(errs) == 3  # and requirements[1].fidelity: every cross-field problem is named


def test_unknown_vehicle_preset_and_override_are_named():
    raw = copy.deepcopy(GOOD)
    raw["vehicle"] = {"preset": "bebop", "overrides": {}}
    errs = {e.path: e.msg for e in _errors(raw)}
    assert "did you mean 'bebop2'" in errs["vehicle.preset"]
    raw["vehicle"] = {"preset": "bebop2", "overrides": {"omega_mx": 1000.0}}
    errs = {e.path: e.msg for e in _errors(raw)}
    assert "did you mean 'omega_max'" in errs["vehicle.overrides.omega_mx"]
    raw["vehicle"] = {"preset": "bebop2", "overrides": {"mass": -0.5}}
    errs = {e.path: e.msg for e in _errors(raw)}
    assert "mass" in errs["vehicle.overrides"] and "-0.5" in errs["vehicle.overrides"]


def test_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("schema_version = 1\n[vehicle\n")
    with pytest.raises(DesignErrors) as info:
        load_design(p)
    assert str(info.value).startswith(f"{p}: <toml>: not valid TOML")
    with pytest.raises(DesignErrors) as info:
        load_design(tmp_path / "nope.toml")
    assert "cannot read" in str(info.value)


def test_readme_lists_every_key_with_type_unit_default():
    readme = (ROOT / "designs" / "README.md").read_text()
    assert schema_markdown() in readme, "designs/README.md is stale: regenerate its key table"
    for path in DESIGNS:  # every key any design uses is documented
        raw = tomllib.loads(path.read_text())

        def walk(t, pre):
            for k, v in t.items():
                key = f"{pre}.{k}" if pre else k
                if isinstance(v, dict) and key != "vehicle.overrides":
                    yield from walk(v, key)
                elif isinstance(v, list) and v and isinstance(v[0], dict):
                    for item in v:
                        yield from walk(item, key + "[]")
                else:
                    yield key

        for key in walk(raw, ""):
            assert f"`{key}`" in readme, key
