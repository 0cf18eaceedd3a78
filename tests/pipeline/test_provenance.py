"""Provenance of a run: the code's git commit and dirty flag, the machine, wall and CPU per stage."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from pipeline_toys import toy

import workbench.pipeline._runner as runner
from workbench import pipeline
from workbench.pipeline import Stage, run_stages
from workbench.report import write_reports
from workbench.results import Result

ROOT = Path(__file__).resolve().parents[2]


def _git(cwd, *args):
    return subprocess.run(
        ["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


def test_not_a_git_checkout(tmp_path):
    g = runner._git_state(tmp_path)
    assert g == {"commit": None, "dirty": None, "text": "not a git checkout"}


def test_a_folder_inside_another_checkout_is_not_its_code(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "sub").mkdir()
    assert runner._git_state(tmp_path / "sub")["text"] == "not a git checkout"


def test_commit_and_dirty_flag(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "workbench").mkdir()
    (tmp_path / "workbench" / "x.py").write_text("a = 1\n")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "x")
    sha = _git(tmp_path, "rev-parse", "HEAD")
    g = runner._git_state(tmp_path)
    assert g["commit"] == sha and g["dirty"] is False and g["text"] == f"{sha} (clean)"
    (tmp_path / "notes.txt").write_text("outside the package: still clean\n")
    assert runner._git_state(tmp_path)["dirty"] is False
    (tmp_path / "workbench" / "x.py").write_text("a = 2\n")
    (tmp_path / "workbench" / "new.py").write_text("b = 1\n")
    g = runner._git_state(tmp_path)
    assert g["commit"] == sha and g["dirty"] is True
    assert "uncommitted changes to 2 file(s)" in g["text"]


def test_this_source_tree():
    g = runner._git_state()
    if (ROOT / ".git").exists():
        assert g["commit"] == _git(ROOT, "rev-parse", "HEAD")
        assert isinstance(g["dirty"], bool)
    else:
        assert g["text"] == "not a git checkout"


def test_machine():
    m = runner._machine()
    assert m["cores"] >= 1 and m["cpu"] and m["arch"]
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists() and "model name" in cpuinfo.read_text():
        assert m["cpu"] in cpuinfo.read_text()


@dataclass(frozen=True)
class _Nothing(Result):
    pass


def _burn(seconds):
    c0 = time.process_time()
    while time.process_time() - c0 < seconds:
        sum(i * i for i in range(1000))
    return _Nothing()


def _sleep(seconds):
    time.sleep(seconds)
    return _Nothing()


def _child(seconds):
    code = f"import time\nc=time.process_time()\nwhile time.process_time()-c<{seconds}: pass"
    subprocess.run([sys.executable, "-c", code], check=True)
    return _Nothing()


def test_cpu_time_per_stage():
    stages = [
        Stage("burn", lambda: _burn(0.3), (), "burn"),
        Stage("sleep", lambda: _sleep(0.3), (), "sleep"),
        Stage("child", lambda: _child(0.3), (), "child"),
    ]
    records, _, code = run_stages(toy(), stages)
    burn, sleep, child = records
    assert code == 0
    assert burn.cpu_seconds >= 0.3 and burn.cpu_seconds <= burn.seconds + 0.05
    assert sleep.seconds >= 0.3 and sleep.cpu_seconds < 0.1
    assert child.cpu_seconds >= 0.25  # a finished child process's CPU counts
    assert burn.to_dict()["cpu_seconds"] == round(burn.cpu_seconds, 3)


def test_progress_hook_sees_every_stage_start_and_end():
    seen = []
    stages = [
        Stage("a", lambda: _Nothing(), (), "first"),
        Stage("b", lambda: _Nothing(), ("missing",), "second"),
    ]
    run_stages(toy(), stages, progress=lambda i, n, t, rec: seen.append((i, n, t, rec)))
    assert [(i, n, t, r is None) for i, n, t, r in seen] == [
        (1, 2, "first", True),
        (1, 2, "first", False),
        (2, 2, "second", True),
        (2, 2, "second", False),
    ]
    assert seen[1][3].status == "ok" and seen[3][3].status == "skipped"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    design = toy()
    stages = pipeline.design_stages(design)[:2]
    res = pipeline.run(design, out=tmp_path_factory.mktemp("prov"), stages=stages)
    write_reports(res.run_dir, ("html",))
    return res


def test_run_records_and_report_shows_provenance(short_run):
    prov = short_run.provenance
    assert prov["git"] == runner._git_state()
    assert prov["machine"] == runner._machine()
    assert set(prov["stage_cpu_seconds"]) == set(prov["stage_seconds"]) == {"vehicle", "model"}
    html = (short_run.run_dir / "report.html").read_text(encoding="utf-8")
    assert "workbench code (git)" in html and prov["git"]["text"] in html
    assert prov["machine"]["cpu"] in html
    assert "CPU (s)" in html
    times = html.split("CPU (s)", 1)[1]
    # in the order the stages ran, not alphabetically
    assert 0 < times.index("<td>vehicle</td>") < times.index("<td>model</td>")
