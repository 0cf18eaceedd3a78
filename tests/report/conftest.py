"""Synthetic v2 run folders with their reports, shared by the report tests."""

from __future__ import annotations

import fcntl
import json
import os
import sys
from pathlib import Path

import pagelayout
import pytest
import runfolders

from workbench.report import write_reports


def _reported(tmp_path_factory, name, **kw):
    path = runfolders.build_run(tmp_path_factory.mktemp("runs") / name, **kw)
    write_reports(path, ("html",))
    return path


@pytest.fixture(scope="session")
def two_run(tmp_path_factory):
    """Two variants (hinf_loopsyn, cascaded_pd), two scenarios, two fidelities."""
    return _reported(tmp_path_factory, "two-seed1")


@pytest.fixture(scope="session")
def one_run(tmp_path_factory):
    """One hinf_loopsyn variant, one scenario, one fidelity, hover model."""
    return _reported(
        tmp_path_factory,
        "one-seed1",
        controllers=(runfolders.HINF,),
        scenarios=runfolders.SCENARIOS[:1],
        fidelities=("ideal",),
        model_kind="hover",
    )


@pytest.fixture(scope="session")
def failed_run(tmp_path_factory):
    """The two-variant folder whose H∞ synthesis failed (reduction, certificates skipped)."""
    return _reported(tmp_path_factory, "failed-seed1", fail="hinf/synthesis")


# ------------------------------------------------------------------ reports of the shipped designs
#
# The browser and PDF-layout tests (test_browser.py, test_pdf_layout.py) look at the reports of
# every design in designs/, each run once per session with fewer Monte-Carlo runs.  The folders
# are shared by the pytest-xdist workers (a lock per design), so each design runs once in all.
# REPORT_RUN_DIRS (run folders separated by os.pathsep) checks those folders' own report.html
# and report.pdf instead, e.g. the reports of an earlier version of the package.

LAYOUT = "pdf_layout.json"
REPORT_RUNS = 2  # Monte-Carlo runs per scenario in the shipped designs' test reports
REPORT_SECONDS = (
    4.0  # and at most this long a flight: these tests look at the page, not the verdicts
)
_DESIGNS = Path(__file__).resolve().parents[2] / "designs"


def _report_run_ids() -> list[str]:
    given = os.environ.get("REPORT_RUN_DIRS")
    if given:
        return [p for p in given.split(os.pathsep) if p]
    return sorted(p.stem for p in _DESIGNS.glob("*.toml"))


def pytest_generate_tests(metafunc):
    if "shipped_report" in metafunc.fixturenames:
        ids = _report_run_ids()
        metafunc.parametrize(
            "shipped_report", ids, ids=[Path(i).name for i in ids], indirect=True, scope="session"
        )


def _build_shipped(name: str, root: Path) -> Path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipeline"))
    from pipeline_toys import shortened

    from workbench import pipeline

    res = pipeline.run(
        shortened(name, count=REPORT_RUNS, max_duration=REPORT_SECONDS), out=root / "runs"
    )
    run_dir = Path(res.run_dir)
    write_reports(run_dir, ("html",))
    # report.pdf as write_reports writes it, laid out once: the pages' boxes are kept for
    # test_pdf_layout.py
    pages = pagelayout.render(run_dir, write=True)
    (run_dir / LAYOUT).write_text(json.dumps(pages), encoding="utf-8")
    return run_dir


@pytest.fixture(scope="session")
def pdf_layout(shipped_report) -> list[dict]:
    """The laid-out PDF pages of ``shipped_report`` (:func:`pagelayout.layout`)."""
    saved = shipped_report / LAYOUT
    if saved.exists() and not os.environ.get("REPORT_RUN_DIRS"):
        return json.loads(saved.read_text(encoding="utf-8"))
    return pagelayout.render(shipped_report)


@pytest.fixture(scope="session")
def shipped_report(request, tmp_path_factory) -> Path:
    """The run folder (with report.html and report.pdf) of one shipped design."""
    name = request.param
    if os.environ.get("REPORT_RUN_DIRS"):
        return Path(name)
    base = tmp_path_factory.getbasetemp()  # per worker under xdist: their common parent
    root = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shipped-reports"
    root.mkdir(exist_ok=True)
    done = root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            done.write_text(str(_build_shipped(name, root)))
    return Path(done.read_text())
