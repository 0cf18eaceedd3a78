"""A design file that extends another: merge rules, chains, cycles, errors, the run folder."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

import workbench as wb
from workbench.pipeline import DesignErrors, load_design, parse_design

DESIGNS = Path(wb.__file__).parents[1] / "designs"

BASE = """\
schema_version = 2
name = "base"
description = "the base"

[vehicle]
preset = "crazyflie21"

[model]
kind = "hover"

[controllers.pd]
kind = "cascaded_pd"
rate_hz = 500.0

[simulation]
seed = 3
fidelity = ["ideal", "realistic"]

[scenarios.hold]
duration = 2.0

[scenarios.hold.wind]
mean = [1.0, 0.0, 0.0]
turbulence = 0.2

[scenarios.step]
duration = 1.0

[[requirements]]
metric = "max_abs_roll_pitch"
max = 0.1

[[requirements]]
metric = "diverged_fraction"
max = 0.0
"""


def _write(folder: Path, name: str, text: str) -> Path:
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def _hand_merge(base: dict, over: dict) -> dict:
    """The merge rules written out independently: tables key by key, the rest replaced."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _hand_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def test_tables_merge_key_by_key_and_arrays_replace(tmp_path):
    _write(tmp_path, "base.toml", BASE)
    child = """\
extends = "base.toml"
name = "child"

[simulation]
seed = 7

[scenarios.hold.wind]
turbulence = 0.0

[[requirements]]
metric = "max_altitude_error"
max = 0.5
"""
    d = load_design(_write(tmp_path, "child.toml", child))
    assert d.simulation.seed == 7
    assert d.simulation.fidelity == ("ideal", "realistic")  # kept from the base table
    assert d.scenarios["hold"].wind.turbulence == 0.0
    assert tuple(d.scenarios["hold"].wind.mean) == (1.0, 0.0, 0.0)
    assert d.scenarios["hold"].duration == 2.0
    assert list(d.scenarios) == ["hold", "step"]
    assert [r.metric for r in d.requirements] == ["max_altitude_error"]  # replaced whole
    raw = _hand_merge(
        tomllib.loads(BASE), {k: v for k, v in tomllib.loads(child).items() if k != "extends"}
    )
    assert d.hash == parse_design(raw).hash


def test_the_name_is_not_inherited(tmp_path):
    _write(tmp_path, "base.toml", BASE)
    d = load_design(_write(tmp_path, "variant_b.toml", 'extends = "base.toml"\n'))
    assert d.name == "variant_b"
    assert d.description == "the base"  # everything else is


def test_chains_resolve_in_order_and_paths_are_relative_to_each_file(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _write(tmp_path / "a", "base.toml", BASE)
    _write(tmp_path / "b", "mid.toml", 'extends = "../a/base.toml"\n[simulation]\nseed = 11\n')
    top = _write(tmp_path, "top.toml", 'extends = "b/mid.toml"\n[scenarios.step]\nduration = 0.5\n')
    d = load_design(top)
    assert d.simulation.seed == 11
    assert d.scenarios["step"].duration == 0.5
    assert d.scenarios["hold"].duration == 2.0


def test_unset_deletes_keys_of_the_base(tmp_path):
    _write(tmp_path, "base.toml", BASE)
    child = 'extends = "base.toml"\nunset = ["scenarios.step", "scenarios.hold.wind"]\n'
    d = load_design(_write(tmp_path, "child.toml", child))
    assert list(d.scenarios) == ["hold"]
    assert d.scenarios["hold"].wind.turbulence == 0.0  # the default, not the base's 0.2
    bad = _write(tmp_path, "bad.toml", 'extends = "base.toml"\nunset = ["scenarios.nope"]\n')
    with pytest.raises(DesignErrors) as e:
        load_design(bad)
    (err,) = e.value.errors
    assert err.path == "unset" and err.file == str(bad)
    assert "scenarios.nope" in err.msg and str(tmp_path / "base.toml") in err.msg
    alone = _write(tmp_path, "alone.toml", 'unset = ["scenarios"]\n' + BASE)
    with pytest.raises(DesignErrors, match="without extends"):
        load_design(alone)


def test_a_cycle_is_refused(tmp_path):
    a = _write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path, "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(DesignErrors) as e:
        load_design(a)
    (err,) = e.value.errors
    assert err.path == "extends" and "cycle" in err.msg
    assert "a.toml -> " in err.msg and "b.toml" in err.msg
    selfref = _write(tmp_path, "self.toml", 'extends = "self.toml"\n')
    with pytest.raises(DesignErrors, match="cycle"):
        load_design(selfref)


def test_a_missing_base_names_both_files(tmp_path):
    child = _write(tmp_path, "child.toml", 'extends = "nowhere.toml"\n')
    with pytest.raises(DesignErrors) as e:
        load_design(child)
    (err,) = e.value.errors
    assert err.path == "extends" and err.file == str(child)
    assert str(tmp_path / "nowhere.toml") in err.msg
    assert str(child) in str(e.value)


def test_errors_name_the_file_the_bad_key_came_from(tmp_path):
    base = _write(tmp_path, "base.toml", BASE.replace("rate_hz = 500.0", "rate_hz = -5.0"))
    child = _write(tmp_path, "child.toml", 'extends = "base.toml"\n[simulation]\nseed = -1\n')
    with pytest.raises(DesignErrors) as e:
        load_design(child)
    where = {err.path: err.file for err in e.value.errors}
    assert where["controllers.pd.rate_hz"] == str(base)
    assert where["simulation.seed"] == str(child)
    # a bad TOML base is reported against the base
    _write(tmp_path, "broken.toml", "schema_version = \n")
    with pytest.raises(DesignErrors) as e:
        load_design(_write(tmp_path, "c2.toml", 'extends = "broken.toml"\n'))
    assert e.value.errors[0].file == str(tmp_path / "broken.toml")
    with pytest.raises(DesignErrors, match="expected the path of a design file"):
        load_design(_write(tmp_path, "c3.toml", "extends = 3\n"))


def test_the_flagship_campaign_is_the_flagship_plus_its_changes():
    flag = tomllib.loads((DESIGNS / "flagship.toml").read_text(encoding="utf-8"))
    over = tomllib.loads((DESIGNS / "flagship_campaign.toml").read_text(encoding="utf-8"))
    assert over.pop("extends") == "flagship.toml"
    assert set(over) == {
        "schema_version",
        "name",
        "description",
        "scenarios",
        "requirements",
        "report",
        "campaign",
    }
    d = load_design(DESIGNS / "flagship_campaign.toml")
    assert d.hash == parse_design(_hand_merge(flag, over)).hash
    assert d.scenarios["recovery"].duration == 5.0
    assert d.scenarios["recovery"].initial_states.count == 100  # the flagship's
    metrics = [r.metric for r in d.requirements]
    assert "yaw_rate_error_trend" not in metrics and "altitude_error_trend" not in metrics
    assert d.controllers.keys() == load_design(DESIGNS / "flagship.toml").controllers.keys()


def test_the_run_folder_records_the_resolved_design(tmp_path):
    from workbench import pipeline

    _write(tmp_path, "base.toml", BASE)
    child = _write(
        tmp_path, "child.toml", 'extends = "base.toml"\nname = "child"\n[simulation]\nseed = 5\n'
    )
    d = load_design(child)
    res = pipeline.run(d, out=tmp_path / "out", stages=pipeline.design_stages(d)[:2])
    text = (res.run_dir / "design.toml").read_text(encoding="utf-8")
    recorded = tomllib.loads(text)
    assert "extends" not in recorded
    merged = _hand_merge(tomllib.loads(BASE), {"name": "child", "simulation": {"seed": 5}})
    assert parse_design(recorded).hash == parse_design(merged).hash == d.hash
    # reproducible without the base file
    (tmp_path / "base.toml").unlink()
    assert load_design(res.run_dir / "design.toml").hash == d.hash


def test_a_table_that_extends_is_refused_outside_a_file():
    raw = tomllib.loads(BASE)
    with pytest.raises(DesignErrors, match="expected it in a design file") as e:
        parse_design({**raw, "extends": "base.toml"}, file="t.toml")
    assert e.value.errors[0].path == "extends" and e.value.errors[0].file == "t.toml"
