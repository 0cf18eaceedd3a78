"""Tables I and II of the Crazyflie wind study as designs: small runs of each.

Oracles: the thrust a case needs against a closed form and an independent finite
difference of the reference; the analysed γ inside the stability interval of the
ideal-inner-loop closed form (s³ + K_d s² + K_p s + γ′, stable for γ′ < K_p K_d); the
paper's Table II γ outside it losing control; the PD's static offset F/(m k_p).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from pipeline_toys import DESIGNS

from workbench import pipeline
from workbench.pipeline import parse_design
from workbench.pipeline._scenarios import reference_function

M, G = 0.030, 9.81
F_MAX_TOTAL = 4 * 2.3e-8 * 2500.0**2  # 0.575 N


def _small(name: str, variants, scenarios, *, duration: float, count: int = 2):
    raw = tomllib.loads((DESIGNS / f"{name}.toml").read_text(encoding="utf-8"))
    raw["controllers"] = {k: v for k, v in raw["controllers"].items() if k in variants}
    raw["scenarios"] = {k: v for k, v in raw["scenarios"].items() if k in scenarios}
    for sc in raw["scenarios"].values():
        sc["duration"] = duration
        sc["initial_states"]["count"] = count
    raw["requirements"] = []
    return parse_design(raw)


def _fly(design):
    veh = pipeline.build_vehicle(design)
    model = pipeline.build_model(design, veh)
    variants = {}
    for name in design.controllers:
        ctx = pipeline.variant_context(design, name, veh, model)
        variants[name] = (ctx, pipeline.run_variant(ctx))
    ver = pipeline.verify(design, veh, model, variants)
    return variants, {(f.variant, f.scenario): f for f in ver.flights}


def _needed_by_finite_differences(scenario, h=1e-3):
    """max over t of ‖m (a + g e_z) − F‖, a from second differences of the positions."""
    f = reference_function(scenario, np.zeros(3))
    t = np.arange(h, scenario.duration - h, 0.005)
    p = np.array([[f(tt - h)[:3], f(tt)[:3], f(tt + h)[:3]] for tt in t])
    acc = (p[:, 2] - 2 * p[:, 1] + p[:, 0]) / h**2
    force = np.tile(np.asarray(scenario.wind.force, float), (t.size, 1))
    for d in scenario.disturbances:
        force += np.outer(np.sin(2 * np.pi * d.frequency * t), d.amplitude)
    return np.linalg.norm(M * (acc + [0, 0, G]) - force, axis=1).max()


@pytest.fixture(scope="module")
def table2():
    d = _small(
        "crazyflie_table2",
        ("pd", "paper_t1", "paper_t3", "auto_t"),
        ("case2", "case4"),
        duration=9.0,
    )
    return d, *_fly(d)


@pytest.fixture(scope="module")
def table1():
    d = _small("crazyflie_table1", ("pd", "auto_a"), ("case3",), duration=9.0)
    return d, *_fly(d)


def test_table2_case4_is_beyond_the_thrust_and_case2_is_not(table2):
    design, variants, _ = table2
    facts = {f["scenario"]: f for f in variants["pd"][1]["gains"].scenarios}
    # the wind alone, held still: m √(g² + (F/m)²) against 4 f_max
    for case, fx in (("case2", 0.08), ("case4", 0.5)):
        th = facts[case]["thrust"]
        closed = M * math.sqrt(G**2 + (fx / M) ** 2)
        assert th["wind_only"] == pytest.approx(closed, rel=1e-4)
        assert th["available"] == pytest.approx(F_MAX_TOTAL)
        assert th["needed"] == pytest.approx(
            _needed_by_finite_differences(design.scenarios[case]), rel=2e-3
        )
        a_max = 2.0 * 3.0  # generous bound on the circle's acceleration, m/s²
        assert th["wind_only"] - 1e-9 <= th["needed"] <= M * math.sqrt(G**2 + (fx / M + a_max) ** 2)
    assert facts["case4"]["thrust"]["wind_only"] / F_MAX_TOTAL == pytest.approx(1.009, abs=1e-3)
    assert not facts["case4"]["thrust"]["feasible"]
    assert facts["case2"]["thrust"]["feasible"]
    assert facts["case2"]["thrust"]["fraction"] < 0.6
    assert facts["case2"]["waypoint_times"] == [5.0, 12.0, 19.0, 26.0]


def test_analysed_gamma_inside_the_interval_and_the_papers_outside(table2):
    _, variants, _ = table2
    kp, kd, kp_att, Iyy = 4.0, 3.0, 625.0, 1.43e-5
    edge_ideal = kp * kd * Iyy * kp_att / G  # γ′ = γ g/(I k_p,att) < K_p K_d
    auto = variants["auto_t"][1]["gains"].adaptive["analysis"]
    paper = variants["paper_t1"][1]["gains"].adaptive["analysis"]
    for a in auto:
        assert a["stable"] and 0 < a["gamma"] < a["gamma_max"]
        assert a["gamma_max"] == pytest.approx(edge_ideal, rel=0.05)
        assert a["decay_rate"] > 0
    for a in paper:  # γ = 0.0157 > the edge (≈ 0.011)
        assert a["gamma"] == 0.0157 and a["gamma"] > edge_ideal and not a["stable"]
        assert a["decay_rate"] < 0


def test_papers_gamma_loses_control_the_analysed_one_does_not(table2):
    _, _, fl = table2
    # γ = 0.5 diverges within a second; γ = 0.0157 swings ever wider (it tips over at
    # 14 s in the 30 s flight), while the analysed γ holds the 15° the wind needs
    assert fl[("paper_t3", "case2")].outcomes == {"diverged": 2}
    assert fl[("auto_t", "case2")].outcomes == {"ok": 2}
    assert fl[("pd", "case2")].outcomes == {"ok": 2}
    tilt = {v: fl[(v, "case2")].metrics["max_abs_roll_pitch"] for v in ("pd", "paper_t1", "auto_t")}
    assert tilt["auto_t"] < math.radians(25) < math.radians(45) < tilt["paper_t1"], tilt


def test_table1_flies_to_the_goal_with_tiny_forces(table1):
    design, variants, fl = table1
    facts = variants["pd"][1]["gains"].scenarios[0]
    T = 2 * math.sqrt(math.sqrt(50.0))  # 1 m/s² over √50 m
    assert facts["waypoint_times"] == [pytest.approx(T)]
    # (0.00015, 0.00015) N: the thrust is m g plus the 1 m/s² of the trajectory
    assert facts["thrust"]["needed"] == pytest.approx(
        _needed_by_finite_differences(design.scenarios["case3"]), rel=2e-3
    )
    assert facts["thrust"]["needed"] <= M * math.sqrt(G**2 + (0.00015 * 2**0.5 / M + 1.0) ** 2)
    assert facts["thrust"]["fraction"] < 0.53
    for v in ("pd", "auto_a"):
        assert fl[(v, "case3")].outcomes == {"ok": 2}
