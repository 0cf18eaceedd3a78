"""The ``workbench`` command: every exit code, check, report, list."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))
import standins  # noqa: E402

import workbench.pipeline._stages as stages_module  # noqa: E402
from workbench.cli import main  # noqa: E402
from workbench.pipeline import design_to_toml  # noqa: E402

WORKBENCH = [sys.executable, "-m", "workbench.cli"]


def _standin_file(tmp_path, **changes) -> Path:
    p = tmp_path / "standin.toml"
    p.write_text(design_to_toml(standins.design(**changes)))
    return p


@pytest.fixture
def standin_stages(monkeypatch):
    """Run the CLI on the stand-in stages (configured by calling the fixture)."""

    def use(**kw):
        monkeypatch.setattr(stages_module, "STAGES", tuple(standins.stages(**kw)))

    return use


def test_check_good_designs_exit_0(capsys):
    designs = sorted(str(p) for p in (ROOT / "designs").glob("*.toml"))
    assert main(["check", *designs]) == 0
    out = capsys.readouterr().out
    assert all(f"{d}: ok" in out for d in designs)


BAD = {
    "misspelt.toml": ("[vehicle]\npreset = 'bebop2'\n[model]\nkind = 'rotor_failure'\n"
                      "failed_rotor = 4\n[synthesis]\nmethod = 'loopsyn'\n[verification]\n"
                      "duraton = 5.0\n", ["verification.duraton: unknown key; did you mean "
                                          "'duration'?", "verification.duration: missing"]),
    "wrong_type.toml": ("[vehicle]\npreset = 'bebop2'\n[model]\nkind = 'rotor_failure'\n"
                        "failed_rotor = 'four'\n[synthesis]\nmethod = 'loopsyn'\n"
                        "[verification]\nduration = 5.0\n",
                        ["model.failed_rotor: got 'four' (string); expected an integer >= 1"]),
    "out_of_range.toml": ("[vehicle]\npreset = 'bebop2'\n[model]\nkind = 'rotor_failure'\n"
                          "failed_rotor = 4\n[synthesis]\nmethod = 'loopsyn'\n"
                          "[synthesis.target]\ncrossover = -15.0\n[verification]\n"
                          "duration = 5.0\n",
                          ["synthesis.target.crossover: got -15.0 (float); expected a number "
                           "> 0 (rad/s)"]),
    "missing_section.toml": ("[vehicle]\npreset = 'bebop2'\n[model]\nkind = 'rotor_failure'\n"
                             "failed_rotor = 4\n[verification]\nduration = 5.0\n",
                             ["synthesis: missing required section"]),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_check_bad_design_exit_2_one_line_per_error_no_traceback(tmp_path, name):
    text, expected = BAD[name]
    p = tmp_path / name
    p.write_text("schema_version = 1\n" + text)
    before = sorted(os.listdir(tmp_path))
    proc = subprocess.run([*WORKBENCH, "check", name], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == len(expected)
    for line, exp in zip(lines, expected):
        assert line.startswith(f"{name}: "), line
        assert exp in line, (exp, line)
    assert sorted(os.listdir(tmp_path)) == before  # nothing written


def test_run_exit_0_prints_where_the_report_is(tmp_path, standin_stages, capsys):
    standin_stages()
    code = main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 0
    assert f"report: {tmp_path / 'out' / 'standin-seed0' / 'report.html'}" in out
    assert (tmp_path / "out" / "standin-seed0" / "report.html").exists()


def test_real_flagship_exits_0_at_both_fidelities(tmp_path, capsys):
    p = tmp_path / "flagship_small.toml"
    p.write_text(design_to_toml(standins.small("flagship", duration=2.5, count=4)))
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "[ideal]" in out and "[realistic]" in out and "FAIL" not in out
    assert "every check passed" in out
    assert (tmp_path / "out" / "flagship-seed1" / "report.html").exists()


def test_real_crazyflie_reports_the_infeasible_trim_and_exits_1(tmp_path, capsys):
    p = tmp_path / "cf_small.toml"
    p.write_text(design_to_toml(standins.small("crazyflie_rotor_failure", duration=1.5,
                                               count=3)))
    assert main(["run", str(p), "--out", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("FAIL feasibility"))
    assert "rotors 1 and 3 need 2529 rad/s" in line and "limit 2500 rad/s" in line
    html = (tmp_path / "crazyflie_rotor_failure-seed1" / "report.html").read_text()
    assert "Infeasible trim." in html and "need 2529 rad/s" in html


def test_run_exit_1_when_a_requirement_fails(tmp_path, standin_stages, capsys):
    standin_stages(worst=0.3)
    assert main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path)]) == 1
    assert "FAIL requirement: max_abs_roll_pitch after 0.5 s [ideal]" in capsys.readouterr().out


def test_run_exit_2_on_a_bad_design_writes_nothing(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("schema_version = 2\n")
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{p}: schema_version: got 2" in err
    assert not (tmp_path / "out").exists()
    assert main(["run", str(tmp_path / "missing.toml")]) == 2


def test_run_exit_3_on_a_numerical_failure(tmp_path, standin_stages, capsys):
    standin_stages(fail="reduction")
    assert main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path)]) == 3
    out = capsys.readouterr().out
    assert "FAILED stage reduction (reduction): reduction: stand-in failure" in out


def test_run_exit_4_when_pdf_is_asked_without_weasyprint(tmp_path, standin_stages, monkeypatch,
                                                         capsys):
    standin_stages()
    monkeypatch.setitem(sys.modules, "weasyprint", None)  # import fails
    code = main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path / "out"),
                 "--format", "pdf"])
    assert code == 4
    assert "weasyprint" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # checked before any stage runs


def test_run_json_and_seed(tmp_path, standin_stages, capsys):
    standin_stages()
    code = main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path), "--json",
                 "--seed", "5"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["exit_code"] == 0
    assert data["run_dir"] == str(tmp_path / "standin-seed5")
    assert len(data["checks"]) == 4 and all(c["passed"] for c in data["checks"])


def test_report_re_renders_and_returns_the_saved_exit_code(tmp_path, standin_stages, capsys):
    standin_stages(worst=0.3)
    main(["run", str(_standin_file(tmp_path)), "--out", str(tmp_path)])
    run_dir = tmp_path / "standin-seed0"
    html = (run_dir / "report.html").read_text()
    (run_dir / "report.html").unlink()
    assert main(["report", str(run_dir)]) == 1
    assert (run_dir / "report.html").read_text() == html
    assert main(["report", str(tmp_path / "nowhere")]) == 2


def test_list_shows_designs_and_vehicles(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "designs/flagship.toml" in out and "bebop2" in out and "crazyflie21" in out


def test_help_documents_exit_codes():
    proc = subprocess.run([*WORKBENCH, "run", "--help"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0
    for code in range(5):
        assert f"  {code}  " in proc.stdout
