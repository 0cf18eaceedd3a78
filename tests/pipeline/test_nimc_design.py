"""Kind ``nimc`` on designs/bebop2_sil_study.toml: the runaway at realistic fidelity only,
the nested saturation holding at both, and the tuning stage on batched simulations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.pipeline import (
    build_model,
    build_vehicle,
    load_design,
    parse_design,
    run_variant,
    variant_context,
    verify,
)

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "bebop2_sil_study.toml"
MG = 0.5 * 9.81


def _small(variants, scenarios=("takeoff",), count=2, **tuning):
    raw = load_design(DESIGN).to_dict()
    raw["controllers"] = {k: v for k, v in raw["controllers"].items() if k in variants}
    raw["scenarios"] = {k: v for k, v in raw["scenarios"].items() if k in scenarios}
    for s in raw["scenarios"].values():
        s["initial_states"]["count"] = count
    for v in raw["controllers"].values():
        if "tuning" in v:
            v["tuning"].update(tuning)
    raw["report"] = {"formats": ["html"]}
    return parse_design(raw)


def _fly(design):
    v = build_vehicle(design)
    m = build_model(design, v)
    variants = {}
    for name in design.controllers:
        ctx = variant_context(design, name, v, m)
        variants[name] = (ctx, run_variant(ctx))
    return variants, verify(design, v, m, variants)


@pytest.fixture(scope="module")
def flown():
    return _fly(_small(("mil", "nested", "nested_alg1")))


def _claim(ver, variant, fidelity):
    (c,) = [
        c
        for c in ver.check_list
        if c.variant == variant and c.fidelity == fidelity and "runaway" in c.name
    ]
    return c


def test_a_missing_tuning_scenario_is_named():
    from workbench.pipeline import DesignErrors

    with pytest.raises(DesignErrors, match=r"controllers\.ise\.tuning\.scenario: no scenario"):
        _small(("ise",), scenarios=("takeoff",), scenario="hover")


def test_the_design_file_loads_with_its_variants():
    d = load_design(DESIGN)
    assert {c.kind for c in d.controllers.values()} == {"nimc"}
    assert d.controllers["mil"].mu[0] == 1.0  # not the printed 0.08
    assert d.scenarios["takeoff"].reference.start == (0.0, 0.0, 0.02)


def test_mil_gains_run_away_at_realistic_fidelity_only(flown):
    _, ver = flown
    ideal, real = _claim(ver, "mil", "ideal"), _claim(ver, "mil", "realistic")
    assert ideal.value > -MG and ideal.verdict  # the MIL flight never asks for u_z < −m g
    assert real.value < -2 * MG and real.verdict  # SIL: u_z < −2 m g, altitude lost
    assert "did not reach the end" in real.explanation
    res = ver.results[("mil", "takeoff", "realistic")]
    assert not res.ok.any()
    assert ver.results[("mil", "takeoff", "ideal")].ok.all()


def test_nested_saturation_holds_at_both_fidelities(flown):
    _, ver = flown
    for fid in ("ideal", "realistic"):
        c = _claim(ver, "nested", fid)
        # (12): u_z ≥ −m U_z = −2.33 N, so u_z + m g > 0 always
        assert c.value >= -0.5 * 4.667 - 1e-9 and c.verdict
        assert ver.results[("nested", "takeoff", fid)].ok.all()


def test_algorithm1_variant_keeps_the_torques_where_it_can(flown):
    _, ver = flown
    cs = [c for c in ver.check_list if c.variant == "nested_alg1" and "Algorithm 1" in c.name]
    assert len(cs) == 2 and all(c.verdict and c.value <= 1e-9 for c in cs)


def test_gains_stage_numbers(flown):
    variants, _ = flown
    g = variants["nested"][1]["gains"]
    (a, b, c) = g.constraints
    assert a["verdict"] and b["verdict"] and c["verdict"]
    assert round(c["lhs"], 2) == 7.29
    sp = {r["axis"]: r for r in g.spectral}
    assert round(sp["φ"]["rho"], 3) == 0.947 and round(sp["φ"]["rho_delay"], 3) == 1.050
    assert round(sp["ψ"]["rho"], 3) == 0.996 and round(sp["ψ"]["rho_delay"], 3) == 1.173
    assert g.position_hz == 100.0 and g.rate_hz == 200.0
    mil = variants["mil"][1]["gains"]
    assert [v["runaway"] for v in mil.vertical] == [False, False, True]
    assert not any(v["runaway"] for v in g.vertical)


def test_tuning_stage_batches_candidates_and_lowers_the_cost():
    d = _small(
        ("ise",),
        scenarios=("takeoff",),
        scenario="takeoff",
        iterations=2,
        population=1,
        duration=3.0,
    )
    v = build_vehicle(d)
    ctx = variant_context(d, "ise", v, build_model(d, v))
    res = run_variant(ctx)["tuning"]
    assert res.requested and res.cost == "ise" and len(res.tuned) == 12
    # one simulator call per generation plus the initial population, all candidates batched
    assert res.calls == 3 and res.candidates == 3 * 12
    assert res.cost_found <= res.cost_start
    assert len(res.history) == 2 and np.all(np.diff(res.history) <= 0)
    if res.cost_found < 1e3:  # the ρ ≥ 1 penalty adds at least 2000
        assert all(r["rho_delay"] < 1 for r in res.spectral)
