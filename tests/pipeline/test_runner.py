"""The runner on stand-in stages: exit codes, run folder, provenance, interrupted runs."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import standins
from workbench.pipeline import load_design, load_run, run, run_stages

HERE = Path(__file__).resolve().parent


def test_all_checks_pass_gives_exit_0_and_a_complete_folder(tmp_path):
    d = standins.design()
    res = run(d, out=tmp_path, stages=standins.stages())
    assert res.exit_code == 0
    assert res.run_dir == tmp_path / "standin-seed0"
    names = sorted(p.name for p in res.run_dir.iterdir())
    assert names == ["arrays.npz", "design.toml", "figures", "report.html", "results.json"]
    saved = load_run(res.run_dir)
    assert saved.results["exit_code"] == 0
    assert saved.results["stage_order"] == ["vehicle", "model", "synthesis", "reduction",
                                            "certificates", "verification"]
    # the resolved design written is the design run
    assert load_design(res.run_dir / "design.toml") == d
    # arrays round-trip under their stage prefix
    np.testing.assert_array_equal(saved.arrays["model/poles"],
                                  np.array([-1.0 + 2.0j, -1.0 - 2.0j, -0.5]))
    assert set(saved.stage_arrays("verification")) >= {"ideal/t", "realistic/env_tilt"}
    # no temporary folder is left behind
    assert [p.name for p in tmp_path.iterdir()] == ["standin-seed0"]


def test_provenance_has_versions_seed_hash_and_stage_times(tmp_path):
    d = standins.design()
    res = run(d, out=tmp_path, stages=standins.stages())
    prov = json.loads((res.run_dir / "results.json").read_text())["provenance"]
    assert prov["design_hash"] == d.hash and len(d.hash) == 64
    assert prov["seed"] == d.verification.seed
    assert prov["packages"]["numpy"] == np.__version__
    assert set(prov["stage_seconds"]) == {"vehicle", "model", "synthesis", "reduction",
                                          "certificates", "verification"}
    assert prov["pipeline_seconds"] >= 0


@pytest.mark.parametrize("kw,code", [
    ({"feasible": False}, 1),        # infeasible trim -> a failed check
    ({"certificate": False}, 1),     # a certificate failed
    ({"worst": 0.2}, 1),             # a requirement failed
    ({"fail": "synthesis"}, 3),      # numerical failure
])
def test_exit_codes(kw, code):
    records, checks, exit_code = run_stages(standins.design(), standins.stages(**kw))
    assert exit_code == code
    if code == 1:
        assert any(not c.passed for c in checks)


def test_a_failed_stage_skips_what_needs_it_and_names_the_stage(tmp_path):
    res = run(standins.design(), out=tmp_path, stages=standins.stages(fail="synthesis"))
    status = {r.name: r.status for r in res.records}
    assert status == {"vehicle": "ok", "model": "ok", "synthesis": "failed",
                      "reduction": "skipped", "certificates": "skipped", "verification": "skipped"}
    err = [r.error for r in res.records if r.status == "failed"][0]
    assert err["exit_code"] == 3 and "stage synthesis" in err["message"]
    assert "residual 1e3" in err["message"]
    html = (res.run_dir / "report.html").read_text()
    assert "stand-in failure (residual 1e3)" in html


def test_an_unexpected_exception_in_a_stage_is_a_numerical_failure():
    stages = standins.stages()

    def broken(d, model):
        raise np.linalg.LinAlgError("Singular matrix")

    stages[2] = type(stages[2])("synthesis", broken, ("model",), "synthesis")
    records, _, code = run_stages(standins.design(), stages)
    assert code == 3
    assert "LinAlgError" in [r.error for r in records if r.status == "failed"][0]["type"]


def test_interrupt_in_a_stage_leaves_no_folder(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        run(standins.design(), out=tmp_path, stages=standins.stages(interrupt="verification"))
    assert list(tmp_path.iterdir()) == []


def test_interrupt_while_writing_leaves_the_old_folder_intact(tmp_path, monkeypatch):
    first = run(standins.design(), out=tmp_path, stages=standins.stages())
    before = (first.run_dir / "results.json").read_text()
    import workbench.report as report

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_reports", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(standins.design(), out=tmp_path, stages=standins.stages(worst=0.3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["standin-seed0"]
    assert (first.run_dir / "results.json").read_text() == before


def test_a_rerun_replaces_the_folder(tmp_path):
    run(standins.design(), out=tmp_path, stages=standins.stages())
    res = run(standins.design(), out=tmp_path, stages=standins.stages(worst=0.3))
    assert res.exit_code == 1
    assert load_run(res.run_dir).results["exit_code"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["standin-seed0"]


def test_sigint_to_a_real_process_leaves_no_partial_folder(tmp_path):
    """A separate process is interrupted (SIGINT) inside a slow stage."""
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(HERE)!r})
        import standins
        from workbench.pipeline import Stage, run
        stages = standins.stages()
        def slow(d, vehicle, model, reduction):
            print("started", flush=True)
            time.sleep(60)
        stages[-1] = Stage("verification", slow, ("vehicle", "model", "reduction"), "slow")
        run(standins.design(), out={str(tmp_path)!r}, stages=stages)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "started"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []


def test_progress_goes_to_stderr_only(capsys):
    _, _, code = run_stages(standins.design(), standins.stages(), progress=True)
    out, err = capsys.readouterr()
    assert code == 0 and out == ""
    assert "verification" in err and "/6" in err
