"""The runner: exit codes, the run folder, the finalize hook, interrupted runs, determinism."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pipeline_toys import ROOT, STANDIN_IDS, TOY_TILT_FAIL, Toy, real, standin_stages, toy, toy_file

from workbench.errors import ModelError, NumericalError
from workbench.pipeline import (
    Stage,
    design_stages,
    design_to_toml,
    load_design,
    run,
    run_stages,
    with_seed,
)
from workbench.runs import RESULTS_SCHEMA, load_run

FOLDER = "toy-seed3"  # <name>-seed<seed> of the toy design


def _entries(folder):
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------ exit codes


@pytest.mark.parametrize(
    "kw,code",
    [
        ({}, 0),
        ({"feasible": False}, 1),  # infeasible trim: a failed check
        ({"certificate": False}, 1),  # a certificate failed
        ({"requirement": False}, 1),  # a requirement failed
        ({"fail": "pd/gains"}, 3),  # a numerical failure
        ({"fail": "model", "error": ModelError("rotor 7: the vehicle has 4")}, 2),  # bad input
        ({"fail": "pd/gains", "feasible": False}, 3),  # a failure outranks a failed check
    ],
    ids=[
        "ok",
        "infeasible",
        "certificate",
        "requirement",
        "numerical",
        "model error",
        "failure and failed check",
    ],
)
def test_exit_codes(kw, code):
    records, checks, exit_code = run_stages(toy(), standin_stages(**kw))
    assert exit_code == code
    assert [r.name for r in records] == list(STANDIN_IDS)
    failed = [c for c in checks if not c.verdict]
    assert bool(failed) == (code == 1 or "feasible" in kw)
    if code == 1:
        assert all(r.status == "ok" for r in records)


def test_a_failed_stage_skips_what_needs_it_and_names_the_stage():
    records, checks, code = run_stages(toy(), standin_stages(fail="model"))
    status = {r.name: r.status for r in records}
    assert status == {
        "vehicle": "ok",
        "model": "failed",
        "pd/gains": "skipped",
        "verification": "skipped",
    }
    err = records[1].error
    assert err["exit_code"] == 3 and err["type"] == "NumericalError"
    assert err["message"].startswith("stage model (stand-in model): ")
    assert "residual 1e3" in err["message"]
    assert records[2].error["message"] == "not run: needs model"
    assert records[3].error["message"] == "not run: needs model, pd/gains"
    assert checks == [] and code == 3


def test_an_unexpected_exception_in_a_stage_is_a_numerical_failure():
    stages = standin_stages(fail="pd/gains", error=np.linalg.LinAlgError("Singular matrix"))
    records, _, code = run_stages(toy(), stages)
    assert code == 3
    (err,) = [r.error for r in records if r.status == "failed"]
    assert err["type"] == "LinAlgError" and err["exit_code"] == 3
    assert "Singular matrix" in err["message"] and "stage pd/gains" in err["message"]
    assert "LinAlgError" in err["traceback"]


def test_results_given_in_advance_are_not_rerun():
    stages = standin_stages(fail="vehicle", error=AssertionError("given in advance"))
    given = {"vehicle": Toy("vehicle", 1.0, np.zeros(1)), "model": Toy("model", 2.0, np.zeros(1))}
    records, checks, code = run_stages(toy(), stages[2:], inputs=given)
    assert [r.name for r in records] == ["pd/gains", "verification"] and code == 0
    assert len(checks) == 3


def test_the_stages_run_with_the_objects_made_before_them_frozen_and_nothing_is_kept():
    import gc
    import weakref

    class Node:  # a cycle: only the collector frees it
        def __init__(self):
            self.me = self

    seen, refs = [], []

    def stage_a():
        seen.append(gc.get_freeze_count())
        n = Node()
        refs.append(weakref.ref(n))  # left as cyclic garbage by this stage
        return Toy("a", 1.0, np.array([Node() for _ in range(1000)], dtype=object))

    def stage_b(a):
        seen.append(gc.get_freeze_count())
        return Toy("b", a.value, a.data[:1])

    stages = [Stage("a", stage_a, (), "a"), Stage("b", stage_b, ("a",), "b")]
    assert gc.get_freeze_count() == 0
    records, _, code = run_stages(toy(), stages)
    assert code == 0 and [r.status for r in records] == ["ok", "ok"]
    # each stage ran with what existed before it frozen, the second with the first's result
    assert seen[0] > 0 and seen[1] > seen[0] + 1000
    assert gc.get_freeze_count() == 0  # unfrozen at the end
    gc.collect()
    assert refs[0]() is None  # the first stage's cyclic garbage was not kept for ever


def test_a_callers_own_freeze_is_left_as_it_was():
    import gc

    seen = []

    def stage_a():
        seen.append(gc.get_freeze_count())
        return Toy("a", 1.0, np.zeros(1))

    gc.freeze()
    try:
        before = gc.get_freeze_count()
        young = [{"i": i} for i in range(5000)]  # made after the caller's freeze
        run_stages(toy(), [Stage("a", stage_a, (), "a")])
        # not frozen by the runner (they would count), and the caller's freeze still there
        assert abs(seen[0] - before) < 500 and abs(gc.get_freeze_count() - before) < 500
        assert len(young) == 5000
    finally:
        gc.unfreeze()


def test_a_real_design_flies_the_variants_whose_stages_succeeded():
    d = toy()
    stages = design_stages(d)

    def broken(**kw):
        raise NumericalError("gains: no gains today")

    stages = [
        Stage(s.name, broken, s.needs, s.title, s.args) if s.name == "pd/gains" else s
        for s in stages
    ]
    records, checks, code = run_stages(d, stages)
    status = {r.name: r.status for r in records}
    assert status == {
        "vehicle": "ok",
        "model": "ok",
        "pd/gains": "failed",
        "pid/gains": "ok",
        "verification": "ok",
    }
    assert code == 3
    ver = records[-1].result
    assert set(ver.results) == {("pid", "hold", "ideal"), ("pid", "hold", "realistic")}
    assert {c.variant for c in checks if c.kind == "requirement"} == {"pid"}
    # no variant left: verification fails and says so
    stages = [
        Stage(s.name, broken, s.needs, s.title, s.args) if s.name.endswith("/gains") else s
        for s in stages
    ]
    records, _, code = run_stages(d, stages)
    assert records[-1].status == "failed" and code == 3
    assert "no controller variant has a result to fly" in records[-1].error["message"]


def test_design_stages_of_the_designs():
    ids = [s.name for s in design_stages(real("flagship"))]
    assert ids == [
        "vehicle",
        "model",
        "hinf/synthesis",
        "hinf/reduction",
        "hinf/certificates",
        "verification",
    ]
    st = {s.name: s for s in design_stages(real("flagship"))}
    assert set(st["hinf/certificates"].needs) == {
        "vehicle",
        "model",
        "hinf/synthesis",
        "hinf/reduction",
    }
    assert st["hinf/synthesis"].title == "hinf: H∞ loop-shaping synthesis"
    ids = [s.name for s in design_stages(real("crazyflie_wind_pd"))]
    assert ids == ["vehicle", "model", "pd/gains", "adaptive/gains", "verification"]


# ------------------------------------------------------------------ the run folder


def test_all_checks_pass_gives_exit_0_and_a_complete_folder(tmp_path):
    d = toy()
    res = run(d, out=tmp_path, stages=standin_stages())
    assert res.exit_code == 0 and res.summary == "every check passed (4 checks)"
    assert res.run_dir == tmp_path / FOLDER and res.reports == ()
    assert _entries(res.run_dir) == ["arrays.npz", "design.toml", "results.json"]
    assert _entries(tmp_path) == [FOLDER]  # no temporary folder is left behind
    saved = load_run(res.run_dir)
    r = saved.results
    assert r["schema"] == RESULTS_SCHEMA == 2 and r["exit_code"] == 0
    assert r["stage_order"] == list(STANDIN_IDS) and set(r["stages"]) == set(STANDIN_IDS)
    assert r["stages"]["pd/gains"] == {
        "title": "stand-in pd/gains",
        "status": "ok",
        "seconds": r["stages"]["pd/gains"]["seconds"],
        "cpu_seconds": r["stages"]["pd/gains"]["cpu_seconds"],
        "result": {"stage": "pd/gains", "value": 3.0},
    }
    assert len(r["checks"]) == 4
    for c in r["checks"]:
        assert set(c) >= {
            "name",
            "kind",
            "verdict",
            "value",
            "limit",
            "unit",
            "relation",
            "fidelity",
            "variant",
            "scenario",
            "explanation",
        }
        assert not {"passed", "detail"} & set(c)  # the schema-1 names are gone
    assert {(c["kind"], c["variant"], c["scenario"]) for c in r["checks"]} == {
        ("feasibility", "", ""),
        ("certificate", "pd", ""),
        ("requirement", "pd", "hold"),
    }
    # the resolved design written is the design run
    assert load_design(res.run_dir / "design.toml") == d
    assert saved.design_toml == design_to_toml(d)
    # arrays round-trip under their stage prefix (complex ones too)
    np.testing.assert_array_equal(saved.arrays["model/data"], [-1.0 + 2.0j, -1.0 - 2.0j])
    np.testing.assert_array_equal(saved.stage_arrays("pd/gains")["data"], np.eye(2))
    assert saved.stage("pd/gains") == {"stage": "pd/gains", "value": 3.0}
    assert res["pd/gains"].value == 3.0


def test_provenance_has_versions_seed_hash_and_stage_times(tmp_path):
    d = toy()
    res = run(d, out=tmp_path, stages=standin_stages())
    prov = json.loads((res.run_dir / "results.json").read_text())["provenance"]
    assert prov["design_hash"] == d.hash and len(d.hash) == 64 and prov["design_name"] == "toy"
    assert prov["seed"] == d.simulation.seed == 3
    assert prov["packages"]["numpy"] == np.__version__
    assert set(prov["stage_seconds"]) == set(STANDIN_IDS)
    assert prov["pipeline_seconds"] >= 0 and prov["created"].endswith("+00:00")


def test_a_failed_stage_is_written_with_its_error(tmp_path):
    res = run(toy(), out=tmp_path, stages=standin_stages(fail="pd/gains"))
    assert res.exit_code == 3
    saved = load_run(res.run_dir)
    assert saved.results["exit_code"] == 3
    assert saved.results["stages"]["pd/gains"]["status"] == "failed"
    assert "stand-in failure (residual 1e3)" in saved.results["summary"]
    assert saved.stage("pd/gains") is None and saved.stage("verification") is None
    with pytest.raises(KeyError):
        res["verification"]


def test_a_real_run_folder_has_every_flight_under_verification(tmp_path):
    d = toy()
    res = run(d, out=tmp_path)
    assert res.exit_code == 0, [c for c in res.checks if not c.verdict]
    saved = load_run(res.run_dir)
    r = saved.results
    assert r["stage_order"] == [s.name for s in design_stages(d)]
    assert all(r["stages"][s]["status"] == "ok" for s in r["stage_order"])
    flights = {tuple(k.split("/")[1:4]) for k in saved.arrays if k.startswith("verification/")}
    assert flights == {(v, "hold", f) for v in ("pd", "pid") for f in ("ideal", "realistic")}
    for v, s, f in flights:
        pre = f"verification/{v}/{s}/{f}"
        for name in (
            "t",
            "ref_position",
            "env/tilt",
            "metric/max_abs_roll_pitch",
            "metric/diverged_fraction",
            "worst/euler",
            "outcome",
        ):
            assert f"{pre}/{name}" in saved.arrays, f"{pre}/{name}"
        # the saved metric is the saved check's value
        (c,) = [
            c
            for c in r["checks"]
            if (c["variant"], c["scenario"], c["fidelity"]) == (v, s, f)
            and c["name"] == "max_abs_roll_pitch"
        ]
        assert c["value"] == pytest.approx(saved.arrays[f"{pre}/metric/max_abs_roll_pitch"].max())
        assert c["metric"] == "max_abs_roll_pitch" and c["after"] == 0.0
    ver = r["stages"]["verification"]["result"]
    assert len(ver["flights"]) == 4 and set(ver["variants"]) == {"pd", "pid"}
    assert r["stages"]["pd/gains"]["result"]["kind"] == "cascaded_pd"
    assert r["stages"]["pid/gains"]["result"]["kind"] == "pid"


# ------------------------------------------------------------------ finalize


def test_finalize_runs_in_the_temporary_folder_before_it_is_moved(tmp_path):
    final = tmp_path / FOLDER
    seen = {}

    def finalize(tmp):
        seen["tmp"] = tmp
        seen["entries"] = _entries(tmp)
        seen["final_exists"] = final.exists()
        seen["results"] = json.loads((tmp / "results.json").read_text())["exit_code"]
        (tmp / "report.txt").write_text("rendered")
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.svg").write_text("<svg/>")
        return [tmp / "report.txt"]

    res = run(toy(), out=tmp_path, stages=standin_stages(), finalize=finalize)
    assert seen["tmp"] != final and seen["tmp"].parent == tmp_path
    assert seen["entries"] == ["arrays.npz", "design.toml", "results.json"]
    assert seen["final_exists"] is False and seen["results"] == 0
    assert not seen["tmp"].exists()
    assert (final / "report.txt").read_text() == "rendered"
    assert (final / "figures" / "a.svg").exists()
    assert res.reports == (final / "report.txt",)


def test_reports_in_a_subfolder_are_listed_where_they_are(tmp_path):
    def finalize(tmp):
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.svg").write_text("<svg/>")
        return [tmp / "figures" / "a.svg"]

    res = run(toy(), out=tmp_path, stages=standin_stages(), finalize=finalize)
    assert res.reports == (res.run_dir / "figures" / "a.svg",)
    assert all(p.exists() for p in res.reports)


def _old_folder(out):
    first = run(toy(), out=out, stages=standin_stages())
    return first.run_dir, (first.run_dir / "results.json").read_text()


def _assert_untouched(out, old, before):
    assert _entries(out) == [FOLDER]  # no partial or hidden folder
    assert (old / "results.json").read_text() == before
    assert _entries(old) == ["arrays.npz", "design.toml", "results.json"]


@pytest.mark.parametrize(
    "exc", [RuntimeError("report broke"), KeyboardInterrupt()], ids=["exception", "interrupt"]
)
def test_a_failing_finalize_leaves_no_folder_and_the_old_one_intact(tmp_path, exc):
    def finalize(tmp):
        (tmp / "report.html").write_text("half")
        raise exc

    with pytest.raises(type(exc)):
        run(toy(), out=tmp_path / "a", stages=standin_stages(), finalize=finalize)
    assert _entries(tmp_path / "a") == []
    old, before = _old_folder(tmp_path / "b")
    with pytest.raises(type(exc)):
        run(toy(), out=tmp_path / "b", stages=standin_stages(requirement=False), finalize=finalize)
    _assert_untouched(tmp_path / "b", old, before)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit], ids=["interrupt", "exit"])
def test_an_interrupt_in_a_stage_leaves_no_folder_and_the_old_one_intact(tmp_path, exc):
    stages = standin_stages()

    def stop(**kw):
        raise exc

    stages[-1] = Stage("verification", stop, stages[-1].needs, "stop", stages[-1].args)
    with pytest.raises(exc):
        run(toy(), out=tmp_path / "a", stages=stages)
    assert not (tmp_path / "a").exists() or _entries(tmp_path / "a") == []
    old, before = _old_folder(tmp_path / "b")
    with pytest.raises(exc):
        run(toy(), out=tmp_path / "b", stages=stages)
    _assert_untouched(tmp_path / "b", old, before)


def test_an_interrupt_while_moving_into_place_keeps_the_old_folder(tmp_path, monkeypatch):
    """The old folder is set aside before the new one moves in; an interrupt in between
    must put it back (the run folder is either the old one or the new one, never gone)."""
    import workbench.runs as runs

    old, before = _old_folder(tmp_path)
    moves = []
    real_replace = os.replace

    def replace(src, dst):
        moves.append((Path(src).name, Path(dst).name))
        if len(moves) == 2:  # the new folder into place
            raise KeyboardInterrupt
        return real_replace(src, dst)

    monkeypatch.setattr(runs.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        run(toy(), out=tmp_path, stages=standin_stages(requirement=False))
    monkeypatch.undo()
    assert moves[0][0] == FOLDER  # the old folder was set aside first
    _assert_untouched(tmp_path, old, before)


def test_a_rerun_replaces_the_folder(tmp_path):
    def finalize(tmp):
        (tmp / "stale.txt").write_text("from the first run")
        return []

    run(toy(), out=tmp_path, stages=standin_stages(), finalize=finalize)
    res = run(toy(), out=tmp_path, stages=standin_stages(requirement=False))
    assert res.exit_code == 1
    assert load_run(res.run_dir).results["exit_code"] == 1
    assert _entries(tmp_path) == [FOLDER]
    assert _entries(res.run_dir) == ["arrays.npz", "design.toml", "results.json"]


# ------------------------------------------------------------------ a real process

SLOW_REPORT = """
import sys, time
import workbench.report as report
real = report.write_reports
def slow(run_dir, formats=("html",)):
    out = real(run_dir, formats)
    print("rendered", flush=True)
    time.sleep(120)
    return out
report.write_reports = slow
from workbench.cli import main
sys.exit(main(["run", {design!r}, "--out", {out!r}]))
"""

SLOW_STAGE = """
import sys, time
import workbench.pipeline._stages as stages
def slow(*a, **k):
    print("flying", flush=True)
    time.sleep(120)
stages.verify = slow
from workbench.cli import main
sys.exit(main(["run", {design!r}, "--out", {out!r}]))
"""


@pytest.mark.parametrize(
    "script,started",
    [(SLOW_REPORT, "rendered"), (SLOW_STAGE, "flying")],
    ids=["while rendering", "in a stage"],
)
def test_sigint_to_a_real_workbench_run_leaves_no_partial_folder(tmp_path, script, started):
    design = toy_file(tmp_path)
    out = tmp_path / "out"
    old = out / FOLDER
    old.mkdir(parents=True)
    (old / "results.json").write_text("the old run")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    code = textwrap.dedent(script.format(design=str(design), out=str(out)))
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )
    watchdog = threading.Timer(180, proc.kill)  # a run that never starts must not hang the tests
    watchdog.start()
    try:
        line = proc.stdout.readline().strip()
        if line != started:  # say why, not just that
            proc.kill()
            pytest.fail(f"the run did not start: {line!r} {proc.stderr.read()[-2000:]}")
        if started == "rendered":  # the temporary folder exists, complete, beside the old one
            assert [p for p in _entries(out) if p.startswith(f".{FOLDER}.")]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        watchdog.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert _entries(out) == [FOLDER]  # no partial or hidden folder
    assert _entries(old) == ["results.json"] and (old / "results.json").read_text() == "the old run"


# ------------------------------------------------------------------ progress, determinism


def test_progress_goes_to_stderr_only(capsys):
    _, _, code = run_stages(toy(), standin_stages(), progress=True)
    out, err = capsys.readouterr()
    assert code == 0 and out == ""
    assert "stand-in" in err and "/4" in err


def _strip_timings(results: dict) -> dict:
    r = json.loads(json.dumps(results))
    prov = r["provenance"]
    prov.pop("created")
    for k in [k for k in prov if k.endswith("seconds")]:  # wall and CPU times
        prov.pop(k)
    for st in r["stages"].values():
        st.pop("seconds")
        st.pop("cpu_seconds")
        for f in (st.get("result") or {}).get("flights", []):
            f.pop("seconds")
    return r


def test_the_same_design_and_seed_give_the_same_results(tmp_path):
    """In-process and in another process (another hash seed): the same results.json."""
    d = toy()
    a = run(d, out=tmp_path / "a")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "12345"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "workbench.cli",
            "run",
            str(toy_file(tmp_path)),
            "--out",
            str(tmp_path / "b"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    b = SimpleNamespace(run_dir=tmp_path / "b" / FOLDER)
    ra, rb = (json.loads((x.run_dir / "results.json").read_text()) for x in (a, b))
    assert ra["provenance"]["created"] and ra["exit_code"] == 0
    assert _strip_timings(ra) == _strip_timings(rb)
    sa, sb = load_run(a.run_dir), load_run(b.run_dir)
    assert set(sa.arrays) == set(sb.arrays)
    for k in sa.arrays:
        np.testing.assert_array_equal(sa.arrays[k], sb.arrays[k], err_msg=k)
    # another seed: other initial states, another folder
    c = run(with_seed(d, 4), out=tmp_path / "a")
    assert c.run_dir.name == "toy-seed4"
    sc = load_run(c.run_dir)
    key = "verification/pd/hold/ideal/first/euler"
    assert not np.array_equal(sc.arrays[key], sa.arrays[key])


def test_a_failing_requirement_of_a_real_design(tmp_path):
    res = run(toy(TOY_TILT_FAIL), out=tmp_path)
    assert res.exit_code == 1
    failed = [c for c in res.checks if not c.verdict]
    assert {(c.variant, c.fidelity) for c in failed} == {
        (v, f) for v in ("pd", "pid") for f in ("ideal", "realistic")
    }
    assert all(c.name == "max_abs_roll_pitch" and c.value > TOY_TILT_FAIL for c in failed)
    assert res.summary == f"{len(failed)} of {len(res.checks)} checks failed"
