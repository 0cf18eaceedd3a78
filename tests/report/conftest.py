"""Synthetic v2 run folders with their reports, shared by the report tests."""

from __future__ import annotations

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
