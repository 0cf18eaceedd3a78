"""Nothing bad gets through: malformed designs, run folders and arguments; kills and races.

Every case the reliability review listed is a test here with its outcome, plus a fuzz suite
(hypothesis over the design schema's own keys) and process-level tests: SIGKILL at random
points of a run, and several runs finishing together into one ``--out``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings, strategies as st

from workbench.cli import main
from workbench.errors import EXIT_BAD_INPUT, ModelError, SpecError
from workbench.pipeline import DesignErrors, design_to_toml, estimate_cost, parse_design
from workbench.runs import load_run

sys.path.insert(0, str(Path(__file__).parent / "pipeline"))
from pipeline_toys import toy_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WORKBENCH = [sys.executable, "-m", "workbench.cli"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}


def toy_raw() -> dict:
    return tomllib.loads(toy_text())


def check_file(tmp_path, raw_or_text, name="d.toml"):
    p = tmp_path / name
    text = raw_or_text if isinstance(raw_or_text, str) else tomli_w.dumps(raw_or_text)
    p.write_text(text, encoding="utf-8")
    return main(["check", str(p)]), p


def listing(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


# ------------------------------------------------------------------ the listed design cases

CASES = {
    # path traversal and unsafe names
    "name ../escape": ("name", "../escape"),
    "absolute name": ("name", "/tmp/elsewhere"),
    "NUL in the name": ("name", "a\x00b"),
    "300-character name": ("name", "a" * 300),
    # numbers that do not fit, or make no sense to simulate
    "integer too large for any rate": ("simulation.physics_hz", 2**63 - 1),
    "integer too large for a float": ("controllers.pd.rate_hz", 10**400),
    "a rate of 1e-308 Hz": ("controllers.pd.rate_hz", 1e-308),
    "duration of 1e-4 s": ("scenarios.hold.duration", 1e-4),
    "duration of 1e308 s": ("scenarios.hold.duration", 1e308),
    "2**63 runs": ("scenarios.hold.initial_states.count", 2**63 - 1),
    "10**7 runs": ("scenarios.hold.initial_states.count", 10**7),
    "physics at 1 MHz": ("simulation.physics_hz", 1e6),
    "not a whole number of steps": ("scenarios.hold.duration", 1.0005),
    # types
    "override name": ("vehicle.overrides.name", "x"),
    "inertia 'big'": ("vehicle.overrides.inertia", "big"),
    "mass = true": ("vehicle.overrides.mass", True),
    "mass of 1 mg": ("vehicle.overrides.mass", 1e-6),
    "no report format": ("report.formats", []),
    "a boolean rate": ("simulation.physics_hz", True),
}


def _set(raw, dotted, value):
    node = raw
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_listed_design_case_is_refused_with_its_key(tmp_path, case, capsys):
    key, value = CASES[case]
    raw = toy_raw()
    _set(raw, key, value)
    code, p = check_file(tmp_path, raw)
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, err
    assert "Traceback" not in err and str(p) in err
    top = key.split(".")[0]
    assert top in err or "vehicle" in err, err
    assert listing(tmp_path) == {"d.toml"}  # check writes nothing


def test_deep_nesting_and_huge_files_are_refused_before_parsing(tmp_path, capsys):
    deep = toy_text() + "\nextra = " + "[" * 5000 + "]" * 5000 + "\n"
    code, _ = check_file(tmp_path, deep)
    assert code == 2 and "nested 5000 deep" in capsys.readouterr().err
    inline = toy_text() + "\nextra = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"
    code, _ = check_file(tmp_path, inline)
    assert code == 2 and "nested" in capsys.readouterr().err
    big = toy_text() + "# " + "x" * (2 << 20) + "\n"
    code, _ = check_file(tmp_path, big)
    assert code == 2 and "expected at most 1048576" in capsys.readouterr().err


def test_out_naming_a_file_fails_at_once_and_writes_nothing(tmp_path, capsys, monkeypatch):
    design = tmp_path / "toy.toml"
    design.write_text(toy_text(), encoding="utf-8")
    out = tmp_path / "a_file"
    out.write_text("not a folder")
    import workbench.pipeline as pl

    def no_stage(*args, **kwargs):  # refused before any stage runs, not after the pipeline
        raise AssertionError("the pipeline ran")

    monkeypatch.setattr(pl, "run", no_stage)
    assert main(["run", str(design), "--out", str(out)]) == 2
    assert "--out" in capsys.readouterr().err
    assert listing(tmp_path) == {"toy.toml", "a_file"}


def test_a_run_above_the_cost_budget_needs_force(tmp_path, capsys):
    raw = toy_raw()
    _set(raw, "scenarios.hold.initial_states.count", 100000)
    _set(raw, "scenarios.hold.duration", 3600.0)
    d = parse_design(raw)
    assert estimate_cost(d)["over_budget"]
    p = tmp_path / "big.toml"
    p.write_text(tomli_w.dumps(raw), encoding="utf-8")
    assert main(["check", str(p)]) == 0
    assert "run` needs --force" in capsys.readouterr().out
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "above the budget" in err and "--force" in err
    assert not (tmp_path / "out").exists()


def test_api_arguments_raise_named_errors():
    import control as ct

    import workbench as wb

    G = ct.ss([[-1.0, 0], [0, -2.0]], np.eye(2), np.eye(2), 0)
    bad = ct.ss([[np.nan]], [[1.0]], [[1.0]], 0)
    with pytest.raises(ModelError, match="G: its A matrix has NaN"):
        wb.synthesis.ncfsyn(bad)
    with pytest.raises(ModelError, match="G: its A matrix has NaN"):
        wb.synthesis.balred(bad, 1)
    with pytest.raises(ModelError, match="W1: the weight is singular"):
        wb.synthesis.ncfsyn(G, W1=np.zeros((2, 2)))
    with pytest.raises(ModelError, match="W1: the weight is singular"):
        wb.synthesis.ncfsyn(G, W1=np.diag([1.0, 0.0]))
    with pytest.raises(ModelError, match="order"):
        wb.synthesis.balred(G, True)
    with pytest.raises(ModelError, match="mass: got 1e-06 kg"):
        wb.vehicles.load("crazyflie21", mass=1e-6)
    with pytest.raises(ModelError, match="mass"):
        wb.vehicles.load("crazyflie21", mass=True)


# ------------------------------------------------------------------ run folders


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("good")
    d = out / "toy.toml"
    d.write_text(toy_text(), encoding="utf-8")
    assert main(["run", str(d), "--out", str(out)]) == 0
    return out / "toy-seed3"


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _results(run: Path) -> dict:
    return json.loads((run / "results.json").read_text())


BROKEN = {
    "results.json is []": lambda r: (r / "results.json").write_text("[]"),
    "results.json is null": lambda r: (r / "results.json").write_text("null"),
    "design is 5": lambda r: (r / "results.json").write_text(
        json.dumps({**_results(r), "design": 5})
    ),
    "results.json is {}": lambda r: (r / "results.json").write_text("{}"),
    "not JSON": lambda r: (r / "results.json").write_text("{"),
    "a check without its number": lambda r: (r / "results.json").write_text(
        json.dumps({**_results(r), "checks": [{"name": "x", "kind": "requirement"}]})
    ),
    "exit 0 with a failed check": lambda r: (r / "results.json").write_text(
        json.dumps(
            {
                **_results(r),
                "checks": [{**_results(r)["checks"][0], "verdict": False}],
                "exit_code": 0,
            }
        )
    ),
    "arrays.npz missing": lambda r: (r / "arrays.npz").unlink(),
    "arrays.npz empty": lambda r: (r / "arrays.npz").write_bytes(b""),
    "arrays.npz truncated": lambda r: (r / "arrays.npz").write_bytes(
        (r / "arrays.npz").read_bytes()[:200]
    ),
    "a flight's time axis missing": lambda r: np.savez(
        r / "arrays.npz",
        **{k: v for k, v in np.load(r / "arrays.npz").items() if not k.endswith("/t")},
    ),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_report_refuses_a_broken_run_folder_and_names_what_is_wrong(
    good_run, tmp_path, case, capsys
):
    run = _copy(good_run, tmp_path / "run")
    BROKEN[case](run)
    with pytest.raises(SpecError):
        load_run(run)
    assert main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert "RUN_DIR" in err and "Traceback" not in err
    assert "every requirement met" not in capsys.readouterr().out


def test_report_of_a_good_folder_exits_0_and_prints_the_runs_verdict(good_run, capsys):
    assert main(["report", str(good_run)]) == 0
    assert "the run's verdict: every check passed" in capsys.readouterr().out


# ------------------------------------------------------------------ fuzz: the schema's own keys


def _leaves(d, prefix=""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _leaves(v, key + ".")
        else:
            yield key


BASE = toy_raw()
KEYS = sorted(_leaves(BASE)) + [
    "simulation.physics_hz",
    "simulation.log_hz",
    "scenarios.hold.reference",
    "scenarios.hold.wind.force",
    "controllers.pd.adaptive",
    "vehicle.overrides.mass",
]
VALUES = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-308, 1e308, 0.5, 2**53 + 1]),
    st.booleans(),
    st.text(max_size=300),
    st.sampled_from(["", "\x00", "../x", "auto", "hover", "hinf_loopsyn", "step"]),
    st.lists(st.floats(allow_nan=False, width=32), max_size=4),
    st.dictionaries(st.sampled_from(["kind", "x", "target", "at"]), st.integers(), max_size=3),
    st.recursive(st.integers(), lambda c: st.lists(c, max_size=2), max_leaves=40),
)
OUTCOMES: dict = {}


@settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(key=st.sampled_from(KEYS), value=VALUES, delete=st.booleans())
def test_fuzz_every_mutation_is_a_design_or_named_errors(key, value, delete):
    raw = json.loads(json.dumps(BASE))
    if delete:
        node = raw
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.get(p, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(parts[-1], None)
    else:
        _set(raw, key, value)
    try:
        d = parse_design(raw, file="fuzz.toml")
    except DesignErrors as exc:
        OUTCOMES["refused"] = OUTCOMES.get("refused", 0) + 1
        assert exc.errors and all(e.file == "fuzz.toml" and e.path for e in exc.errors)
        return
    OUTCOMES["accepted"] = OUTCOMES.get("accepted", 0) + 1
    # an accepted design is one the pipeline can take: finite cost, a TOML fixed point
    c = estimate_cost(d)
    assert np.isfinite(c["vehicle_steps"]) and c["vehicle_steps"] > 0
    text = design_to_toml(d)
    assert design_to_toml(parse_design(tomllib.loads(text))) == text


# ------------------------------------------------------------------ kills and races


def _spawn(design: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [*WORKBENCH, "run", str(design), "--out", str(out)],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_sigkill_at_random_points_leaves_nothing_the_next_run_does_not_tidy(tmp_path):
    design = tmp_path / "toy.toml"
    design.write_text(toy_text(), encoding="utf-8")
    out = tmp_path / "out"
    assert (
        subprocess.run([*WORKBENCH, "run", str(design), "--out", str(out)], env=ENV).returncode == 0
    )
    good = (out / "toy-seed3" / "results.json").read_text()
    rng = np.random.default_rng(16)
    for delay in rng.uniform(0.5, 6.0, 4):
        p = _spawn(design, out)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        # the previous good run is intact whatever the moment of the kill
        load_run(out / "toy-seed3")
        # (or replaced by a complete rerun that finished before the kill: same design and
        # seed, so the same checks; only the provenance times differ)
        now = json.loads((out / "toy-seed3" / "results.json").read_text())
        assert now["checks"] == json.loads(good)["checks"] and now["exit_code"] == 0
    # the next run tidies every leftover and writes a complete folder
    assert (
        subprocess.run([*WORKBENCH, "run", str(design), "--out", str(out)], env=ENV).returncode == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["toy-seed3"]
    assert json.loads((out / "toy-seed3" / "results.json").read_text())["exit_code"] == 0


def test_runs_finishing_together_into_one_out_lose_nothing(tmp_path):
    out = tmp_path / "out"
    designs = []
    for i in range(6):  # three designs, each run twice, all at once
        p = tmp_path / f"toy{i % 3}.toml"
        p.write_text(toy_text().replace('name = "toy"', f'name = "toy{i % 3}"'), encoding="utf-8")
        designs.append(p)
    procs = [_spawn(p, out) for p in designs]
    codes = [p.wait(timeout=300) for p in procs]
    errs = [p.stderr.read() for p in procs]
    assert codes == [0] * 6, errs
    assert sorted(p.name for p in out.iterdir()) == ["toy0-seed3", "toy1-seed3", "toy2-seed3"]
    for i in range(3):
        load_run(out / f"toy{i}-seed3")


def test_an_internal_error_says_so_and_writes_its_traceback_to_a_log(tmp_path, monkeypatch, capsys):
    import workbench.cli as cli

    def boom(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_cmd_check", boom)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    assert main(["check", "whatever.toml"]) == 5
    err = capsys.readouterr().err
    assert "internal error (RuntimeError: a bug)" in err and "Traceback" not in err
    (log,) = tmp_path.glob("workbench-internal-error-*.log")
    assert "Traceback" in log.read_text() and "RuntimeError: a bug" in log.read_text()
