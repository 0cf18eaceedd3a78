"""The report sections of the octorotor study's attitude kinds, from a real (short) run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from htmltree import parse

from workbench.pipeline import load_design, run, with_changes
from workbench.report import render_html
from workbench.report.kinds.octorotor_attitude import lyapunov_v
from workbench.runs import load_run

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "octorotor_nf_vs_pid.toml"


def _short_run(tmp_path):
    d = load_design(DESIGN)
    keep = {"stabilise": {**d.scenarios["stabilise"].to_plain(), "duration": 1.0}}
    d = with_changes(
        d, {"scenarios": keep, "requirements": [], "simulation.fidelity": ["realistic"]}
    )
    return run(d, out=tmp_path).run_dir


def test_it2fnn_section_shows_the_checks_and_the_weight_figure(tmp_path):
    run_dir = _short_run(tmp_path)
    html = parse(render_html(run_dir))
    nf = html.find("section", id="variant-nf")
    text = nf.text()
    assert "Projection and Lyapunov checks" in text
    assert "projection: max ‖w_i(t)‖/M_i" in text and "Lyapunov (28)" in text
    assert "Theorem 1" in text and "radial clamp on" in text
    assert "weight norms" in text
    pid = html.find("section", id="variant-pid")
    assert "attitude PID (16)–(17)" in pid.text()


def test_report_V_matches_the_kind_series(tmp_path):
    from workbench.pipeline.kinds.octorotor_attitude import lyapunov_series

    saved = load_run(_short_run(tmp_path))
    pre = "verification/nf/stabilise/realistic/first/log/"
    log = {k: saved.array(pre + k)[None] for k in ("e", "ebar", "w_phi", "w_theta", "w_psi")}
    res = saved.stage("nf/gains")
    V_kind = lyapunov_series(log, res["inertia"], res["k"], res["kd"])["V"][0]
    W = np.stack([log[f"w_{c}"][0] for c in ("phi", "theta", "psi")], axis=1)
    V_report = lyapunov_v(log["e"][0], log["ebar"][0], W, res["inertia"], res["k"])
    np.testing.assert_allclose(V_report, V_kind, rtol=1e-12)
    assert V_report[-1] <= V_report[0]  # the flight ends well below its start
