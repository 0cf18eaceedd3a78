"""The ``workbench`` command: every exit code, check, run, report, list, help."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))
from pipeline_toys import DESIGN_FILES, TOY_TILT_FAIL, shortened, toy_file  # noqa: E402

import workbench.pipeline._runner as runner_module  # noqa: E402
from workbench.cli import main  # noqa: E402
from workbench.pipeline import Stage, design_to_toml  # noqa: E402

WORKBENCH = [sys.executable, "-m", "workbench.cli"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


# ------------------------------------------------------------------ check


def test_check_every_design_exits_0(capsys):
    designs = [str(p) for p in DESIGN_FILES]
    assert len(designs) >= 4
    assert main(["check", *designs]) == 0
    out = capsys.readouterr().out
    assert all(f"{d}: ok" in out for d in designs)


BASE = """schema_version = 2
[vehicle]
preset = 'bebop2'
[model]
kind = 'rotor_failure'
failed_rotor = {rotor}
[controllers.hinf]
kind = 'hinf_loopsyn'
[controllers.hinf.synthesis]
method = 'loopsyn'
[controllers.hinf.synthesis.target]
crossover = {crossover}
"""
SCENARIO = "[scenarios.recovery]\n{key} = 5.0\n"

BAD = {
    "misspelt.toml": (
        BASE.format(rotor=4, crossover=10.0) + SCENARIO.format(key="durraton"),
        [
            "scenarios.recovery.durraton: unknown key; did you mean 'duration'?",
            "scenarios.recovery.duration: missing",
        ],
    ),
    "wrong_type.toml": (
        BASE.format(rotor="'four'", crossover=10.0) + SCENARIO.format(key="duration"),
        ["model.failed_rotor: got 'four'"],
    ),
    "out_of_range.toml": (
        BASE.format(rotor=4, crossover=-15.0) + SCENARIO.format(key="duration"),
        ["controllers.hinf.synthesis.target.crossover: got -15.0"],
    ),
    "missing_section.toml": (BASE.format(rotor=4, crossover=10.0), ["scenarios: missing"]),
    "version_1.toml": (
        "schema_version = 1\n[synthesis]\nmethod = 'loopsyn'\n",
        ["schema_version: got 1; expected 2"],
    ),
}


def _write_bad(folder: Path, name: str) -> Path:
    p = folder / name
    p.write_text(BAD[name][0])
    return p


@pytest.mark.parametrize("name", sorted(BAD))
def test_check_bad_design_exit_2_one_line_per_error(tmp_path, name, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _write_bad(tmp_path, name)
    before = sorted(os.listdir(tmp_path))
    assert main(["check", name]) == 2
    out, err = capsys.readouterr()
    expected = BAD[name][1]
    lines = err.strip().splitlines()
    assert len(lines) == len(expected), lines
    for exp in expected:
        (line,) = [x for x in lines if exp in x] or [None]
        assert line is not None, (exp, lines)
        assert line.startswith(f"{name}: "), line
    assert out == ""
    assert sorted(os.listdir(tmp_path)) == before  # nothing written


def test_check_bad_designs_in_a_real_process_no_traceback(tmp_path):
    names = sorted(BAD)
    for n in names:
        _write_bad(tmp_path, n)
    good = tmp_path / "good.toml"
    good.write_text(BASE.format(rotor=4, crossover=10.0) + SCENARIO.format(key="duration"))
    before = sorted(os.listdir(tmp_path))
    proc = subprocess.run(
        [*WORKBENCH, "check", *names, "good.toml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env=ENV,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == sum(len(BAD[n][1]) for n in names)
    assert all(any(line.startswith(f"{n}: ") for n in names) for line in lines)
    assert "good.toml: ok" in proc.stdout  # the good one is still checked
    assert sorted(os.listdir(tmp_path)) == before


# ------------------------------------------------------------------ run


def test_real_flagship_exits_0_at_both_fidelities(tmp_path, capsys):
    p = tmp_path / "flagship.toml"
    full = shortened("flagship")
    # the requirement windows are times in the recovery (not scaled with the flight); the
    # trend metrics need the full flight's last third
    reqs = [r.to_plain() for r in full.requirements if not r.metric.endswith("_trend")]
    short = shortened("flagship", count=4, duration=3.5, requirements=reqs)
    p.write_text(design_to_toml(short))
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "[hinf/recovery/ideal]" in out and "[hinf/recovery/realistic]" in out
    assert "pass certificate: " in out and "pass feasibility: " in out
    assert "FAIL" not in out and "every check passed" in out
    run_dir = tmp_path / "out" / "flagship-seed1"
    assert f"run folder: {run_dir}" in out
    assert f"report: {run_dir / 'report.html'}" in out
    assert (run_dir / "report.html").exists()


def test_real_crazyflie_reports_the_infeasible_trim_and_exits_1(tmp_path, capsys):
    p = tmp_path / "cf.toml"
    p.write_text(design_to_toml(shortened("crazyflie_rotor_failure", count=3, duration=1.5)))
    assert main(["run", str(p), "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("FAIL feasibility"))
    assert "rotors 1 and 3 need 2529 rad/s" in line and "limit 2500 rad/s" in line
    html = (tmp_path / "crazyflie_rotor_failure-seed1" / "report.html").read_text()
    assert "2529 rad/s" in html and "2500 rad/s" in html


def test_run_exit_1_when_a_requirement_fails(tmp_path, capsys):
    assert main(["run", str(toy_file(tmp_path, TOY_TILT_FAIL)), "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "FAIL requirement: max_abs_roll_pitch [pd/hold/ideal]" in out
    assert "FAIL requirement: max_abs_roll_pitch [pid/hold/realistic]" in out
    assert "(exit code 1)" in out


def test_run_exit_2_on_a_bad_design_writes_nothing(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("schema_version = 2\n")
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert lines and all(line.startswith(f"{p}: ") for line in lines)
    assert any(f"{p}: vehicle: missing" in line for line in lines)
    assert not (tmp_path / "out").exists()
    assert main(["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_run_exit_3_on_a_numerical_failure(tmp_path, capsys, monkeypatch):
    real_stages = runner_module.design_stages

    def broken(**kw):
        raise ZeroDivisionError("gains: division by zero")

    def stages(design):
        return [
            Stage(s.name, broken, s.needs, s.title, s.args) if s.name == "pd/gains" else s
            for s in real_stages(design)
        ]

    monkeypatch.setattr(runner_module, "design_stages", stages)
    assert main(["run", str(toy_file(tmp_path)), "--out", str(tmp_path)]) == 3
    out = capsys.readouterr().out
    assert (
        "FAILED stage pd/gains (pd: gains and linear predictions): gains: division by zero" in out
    )
    assert "(exit code 3)" in out
    # the run folder and its report are written all the same, the failure in them
    results = json.loads((tmp_path / "toy-seed3" / "results.json").read_text())
    assert results["exit_code"] == 3 and results["stages"]["pd/gains"]["status"] == "failed"
    assert results["stages"]["verification"]["status"] == "ok"  # the PID still flew
    assert (tmp_path / "toy-seed3" / "report.html").exists()


def test_run_exit_4_when_pdf_is_asked_without_weasyprint(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "weasyprint", None)  # its import fails
    code = main(["run", str(toy_file(tmp_path)), "--out", str(tmp_path / "out"), "--format", "pdf"])
    assert code == 4
    err = capsys.readouterr().err
    assert "weasyprint" in err and "pip install" in err
    assert not (tmp_path / "out").exists()  # checked before any stage runs


def test_run_json_and_seed(tmp_path, capsys):
    code = main(["run", str(toy_file(tmp_path)), "--out", str(tmp_path), "--json", "--seed", "5"])
    out, err = capsys.readouterr()
    data = json.loads(out)  # stdout is the JSON summary alone
    assert code == 0 and data["exit_code"] == 0 and data["design"] == "toy"
    assert data["run_dir"] == str(tmp_path / "toy-seed5")
    assert data["reports"] == [str(tmp_path / "toy-seed5" / "report.html")]
    assert data["failed_stages"] == []
    # the feasibility check and two requirements per variant and fidelity
    assert len(data["checks"]) == 1 + 2 * 2 * 2 and all(c["verdict"] for c in data["checks"])
    assert {c["variant"] for c in data["checks"]} == {"", "pd", "pid"}
    saved = json.loads((tmp_path / "toy-seed5" / "results.json").read_text())
    assert saved["provenance"]["seed"] == 5 and saved["design"]["simulation"]["seed"] == 5
    assert "\r" not in err  # no progress bars
    assert (
        main(["run", str(toy_file(tmp_path)), "--out", str(tmp_path / "neg"), "--seed", "-1"]) == 2
    )
    assert "simulation.seed" in capsys.readouterr().err
    assert not (tmp_path / "neg").exists()


def test_report_re_renders_and_prints_the_saved_verdict(tmp_path, capsys):
    assert main(["run", str(toy_file(tmp_path, TOY_TILT_FAIL)), "--out", str(tmp_path)]) == 1
    run_dir = tmp_path / "toy-seed3"
    html = (run_dir / "report.html").read_text()
    (run_dir / "report.html").unlink()
    capsys.readouterr()
    # the exit code is about the re-render; the run's own verdict is printed
    assert main(["report", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert f"report: {run_dir / 'report.html'}" in out
    assert "the run's verdict:" in out and "(exit code 1)" in out
    assert (run_dir / "report.html").read_text() == html
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "RUN_DIR" in capsys.readouterr().err
    old = tmp_path / "old"
    old.mkdir()
    (old / "results.json").write_text(json.dumps({"schema": 1}))
    assert main(["report", str(old)]) == 2
    assert "expected 2" in capsys.readouterr().err


# ------------------------------------------------------------------ list and help


def test_list_shows_designs_kinds_and_vehicles(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for p in DESIGN_FILES:
        assert f"designs/{p.name}" in out
    lines = out.splitlines()
    kinds = lines[lines.index("controller kinds:") + 1 : lines.index("vehicles:")]
    text = "\n".join(kinds)
    for kind in ("hinf_loopsyn", "cascaded_pd", "pid"):
        assert any(line.split()[:1] == [kind] for line in kinds), kind
    assert "stages per variant: synthesis, reduction, certificates" in text
    assert "stages per variant: gains" in text
    from workbench.pipeline import all_kinds

    assert text.count("needs: ") == len(all_kinds()) >= 3
    assert "plant models: rotor_failure, hover" in text
    vehicles = [x.strip() for x in lines[lines.index("vehicles:") + 1 :]]
    assert {"bebop2", "crazyflie21"} <= set(vehicles)


@pytest.mark.parametrize("args", [["--help"], ["run", "--help"]])
def test_help_documents_the_exit_codes(args):
    proc = subprocess.run([*WORKBENCH, *args], capture_output=True, text=True, timeout=60, env=ENV)
    assert proc.returncode == 0
    for code in (*range(6), 130, 141):
        assert f"  {code}  " in proc.stdout


def test_an_output_pipe_closed_early_is_exit_141_not_an_internal_error():
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line (`workbench list | head -0`)
    try:
        proc = subprocess.run(
            [*WORKBENCH, "list"], stdout=w, stderr=subprocess.PIPE, text=True, timeout=60, env=ENV
        )
    finally:
        os.close(w)
    assert proc.returncode == 141, proc.stderr
    assert "internal error" not in proc.stderr and "Traceback" not in proc.stderr


def test_the_command_ends_with_the_exit_code_and_everything_it_printed():
    # console() ends the process with os._exit after main(): the code and the buffered
    # output (a pipe, so block-buffered) must both survive it
    proc = subprocess.run(
        [
            *WORKBENCH,
            "check",
            str(Path(__file__).parents[1] / "designs" / "flagship.toml"),
            "/nonexistent/x.toml",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=60,
        env=ENV,
    )
    assert proc.returncode == 2
    assert proc.stdout.endswith("\n") and "design 'flagship', sha256" in proc.stdout
    assert "/nonexistent/x.toml" in proc.stderr


def test_run_help_names_the_design_keys_it_overrides():
    proc = subprocess.run(
        [*WORKBENCH, "run", "--help"], capture_output=True, text=True, timeout=60, env=ENV
    )
    text = " ".join(proc.stdout.split())
    assert "simulation.seed" in text  # --seed overrides simulation.seed
    assert "verification.seed" not in text  # a key of schema 1


# ------------------------------------------------------------------ campaigns


def test_run_flights_adds_a_campaign_on_a_process_pool(tmp_path, capsys):
    # the toy's initial tilt is within ±0.05 rad: a limit of 0.03 rad fails some flights
    toy = toy_file(tmp_path, 0.03)
    code = main(
        ["run", str(toy), "--out", str(tmp_path), "--json", "--flights", "30", "--workers", "2"]
    )
    data = json.loads(capsys.readouterr().out)
    assert code == 1 and data["failed_stages"] == []
    saved = json.loads((tmp_path / "toy-seed3" / "results.json").read_text())
    camp = saved["stages"]["campaign"]["result"]
    assert saved["design"]["campaign"]["flights"] == 30 and camp["chunks"] == 1
    assert camp["executor"] == "ProcessPoolExecutor(2)"
    for s in camp["summaries"]:  # both variants at realistic fidelity
        tilt = s["requirements"][0]
        assert s["fidelity"] == "realistic" and tilt["n"] == 30 and 0 < tilt["failed"] < 30
        lo, hi = tilt["clopper_pearson"]
        assert lo < tilt["fraction"] < hi
    html = (tmp_path / "toy-seed3" / "report.html").read_text()
    assert 'id="campaign"' in html and "Clopper–Pearson 95 %" in html
    assert not (tmp_path / ".toy-seed3.chunks").exists()  # removed once the run is in place
    # the cost estimate counts the campaign's flights
    assert main(["check", str(toy)]) == 0
    assert main(["run", str(toy), "--out", str(tmp_path / "x"), "--workers", "2", "--json"]) == 2
    assert "has no [campaign]; add one or pass --flights N" in capsys.readouterr().err


def test_run_threads_flies_the_campaign_of_the_process_pool(tmp_path, capsys):
    """--threads N gives --workers N's failure counts (chunks flown at once by threads are
    tested in tests/pipeline/test_campaign.py); --threads 0 is refused with exit code 2."""
    toy = toy_file(tmp_path, 0.03)
    common = ["--json", "--flights", "32", "--format", "html"]
    counts = {}
    for flag in ("--threads", "--workers"):
        out = tmp_path / flag.strip("-")
        code = main(["run", str(toy), "--out", str(out), *common, flag, "2"])
        capsys.readouterr()
        assert code == 1
        camp = json.loads((out / "toy-seed3" / "results.json").read_text())["stages"]["campaign"]
        counts[flag] = [
            [r["failed"] for r in s["requirements"]] for s in camp["result"]["summaries"]
        ]
    assert counts["--threads"] == counts["--workers"] and any(any(c) for c in counts["--threads"])
    assert main(["run", str(toy), "--out", str(tmp_path / "y"), "--threads", "0", "--json"]) == 2
    assert "--threads" in capsys.readouterr().err


def test_a_command_runs_without_numpy_huge_page_advice_and_restores_it(monkeypatch):
    from numpy._core.multiarray import _set_madvise_hugepage

    from workbench import cli

    seen = []

    def probe(args):
        before = _set_madvise_hugepage(False)
        _set_madvise_hugepage(before)
        seen.append(before)
        return 0

    monkeypatch.setattr(cli, "_cmd_list", probe)
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    old = _set_madvise_hugepage(True)
    try:
        assert cli.main(["list"]) == 0
        assert seen == [False]  # off while the command ran
        assert _set_madvise_hugepage(True) is True  # and on again after it
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")  # the user's setting stands
        assert cli.main(["list"]) == 0
        assert seen == [False, True]
    finally:
        _set_madvise_hugepage(old)
