"""The combined rotor-failure + wind design (Bebop 2, rotor 4 lost): kind
``rotor_failure_position`` through the real stages and short flights.

Oracles: the outer loop's γ inside its stability interval and the full linear loop's
eigenvalues; in flight, the closed forms F/(m k_p) (PD offset) and −F/m (adaptive estimate)
for the steady drag force of 2 m/s of wind, and the adaptive loop's smaller final error.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from workbench import pipeline as P

ROOT = Path(__file__).resolve().parents[2]
DESIGN = ROOT / "designs" / "bebop2_rotor_failure_wind.toml"


def test_design_has_the_three_variants():
    d = P.load_design(DESIGN)
    kinds = {k: v.kind for k, v in d.controllers.items()}
    assert kinds == {
        "flagship": "hinf_loopsyn",
        "pd": "rotor_failure_position",
        "adaptive": "rotor_failure_position",
    }
    assert d.controllers["pd"].position.adaptive is None
    assert d.controllers["adaptive"].position.adaptive.gamma == "auto"
    assert d.scenarios["wind"].initial_states.count == 100
    assert d.scenarios["wind"].duration == 30.0
    assert [s.name for s in P.get_kind("rotor_failure_position").stages] == [
        "synthesis",
        "reduction",
        "certificates",
        "outer_loop",
    ]


@pytest.fixture(scope="module")
def steady_run(tmp_path_factory):
    """PD and PD + adaptive, two realistic 20 s flights in steady 2 m/s wind (a run folder)."""
    raw = tomllib.loads(DESIGN.read_text())
    del raw["controllers"]["flagship"]
    del raw["scenarios"]["wind"]
    raw["scenarios"]["steady"]["initial_states"]["count"] = 2
    raw["scenarios"]["steady"]["duration"] = 20.0
    raw["simulation"]["fidelity"] = ["realistic"]
    raw["report"]["formats"] = ["html"]
    for r in raw["requirements"]:
        r["fidelity"] = ["realistic"]
    d = P.parse_design(raw)
    res = P.run(d, out=tmp_path_factory.mktemp("runs"))
    return d, {r.name: r for r in res.records}, list(res.checks), res.run_dir


def _check(checks, variant, name):
    (c,) = [c for c in checks if c.variant == variant and c.name.startswith(name)]
    return c


def test_outer_loop_stage(steady_run):
    d, recs, checks, _ = steady_run
    ad = recs["adaptive/outer_loop"].result
    pd = recs["pd/outer_loop"].result
    assert ad.adaptive and not pd.adaptive and pd.gamma == 0.0
    (lo, hi), *_ = ad.region
    assert lo < ad.gamma < hi and ad.decay_rate > 0
    assert ad.full_abscissa < 0 and pd.full_abscissa < 0
    assert _check(checks, "adaptive", "γ inside the stability interval").verdict
    for v in ("pd", "adaptive"):
        assert _check(checks, v, "full linear closed loop stable (eigenvalues)").verdict
        # and on the bare plant that ideal fidelity flies (instantaneous motors, no delay),
        # with a margin to the rotation that clipping of the one-sided rotor adds (the tilt
        # feedback widens it from +0.21 to +0.68 rad)
        ideal = _check(checks, v, "full linear closed loop stable without motor lag")
        assert ideal.verdict and ideal.value < 0
        ol = recs[f"{v}/outer_loop"].result
        assert ol.ideal_abscissa == ideal.value
        assert ol.ideal_rotation_margin[0] < -0.5 and ol.ideal_rotation_margin[1] > 0.5
        assert _check(checks, v, "tilt-command rotation of a one-sample delay").verdict
    # one 2 ms sample at r̄ = −48.89 rad/s (the as-built rotors) rotates the command by
    # −0.098 rad; the full loop takes several times that
    assert ad.delay_rotation == pytest.approx(-48.889 / 500.0, rel=1e-4)
    assert ad.rotation_margin[0] < 3 * ad.delay_rotation and ad.rotation_margin[1] > 0.3
    # the PD's offset per newton is 1/(m k_p); 2 m/s of wind is 0.244 N, a 2.85° tilt
    m, kp = 0.5, d.controllers["pd"].position.kp
    assert pd.static_offset_per_newton == pytest.approx(1 / (m * kp))
    (w,) = [w for w in pd.wind if w["scenario"] == "steady"]
    assert w["force"] == pytest.approx(0.12216 * 2.0) and w["feasible"]
    assert np.degrees(w["tilt_needed"]) == pytest.approx(2.852, abs=1e-3)


def test_flights_match_the_closed_forms(steady_run):
    d, recs, checks, _ = steady_run
    off = _check(checks, "pd", "PD static offset in x")
    est = _check(checks, "adaptive", "adaptive estimate A_x")
    kp = d.controllers["pd"].position.kp
    assert off.verdict and off.limit == pytest.approx(0.24432 / (0.5 * kp), rel=1e-3)
    assert est.verdict and est.limit == pytest.approx(-0.24432 / 0.5, rel=1e-3)
    flights = {f["variant"]: f["metrics"] for f in recs["verification"].result.to_dict()["flights"]}
    assert flights["adaptive"]["final_position_error"] < 0.1
    assert flights["pd"]["final_position_error"] > 2 * flights["adaptive"]["final_position_error"]
    assert all(f["diverged_fraction"] == 0 for f in flights.values())


def test_report_section_sets_the_variants_side_by_side(steady_run):
    from workbench.report._blocks import Figure, Table
    from workbench.report.kinds import section_for
    from workbench.runs import load_run

    run = load_run(steady_run[3])
    sec = section_for("rotor_failure_position")
    first, second = sec(run, "pd"), sec(run, "adaptive")
    tables = {b.cls: b for b in first if isinstance(b, Table)}
    assert {"outer-loop", "wind", "comparison"} <= set(tables)
    rows = tables["comparison"].rows
    assert [r[2] for r in rows] == [
        "(b) H∞ inner loop + PD position loop",
        "(c) H∞ inner loop + PD + adaptive position loop",
    ]
    assert not any(isinstance(b, Table) and b.cls == "comparison" for b in second)
    for b in first:
        if isinstance(b, Figure) and b.id.startswith(("rfp-", "pd-tilt")):
            assert b.draw().axes  # the arrays it needs are in the run folder
