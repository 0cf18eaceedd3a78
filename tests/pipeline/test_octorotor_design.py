"""The octorotor study's design: fixed initial Euler angles, gust torques and sensor noise in a
scenario, the attitude metrics, the recording of a controller's ``log()`` along each flight and
the IT2-FNN kind's projection and Lyapunov checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.dynamics import euler_to_quat, quat_to_euler
from workbench.pipeline import (
    _scenarios as scen_mod,
    build_model,
    build_vehicle,
    load_design,
    run_variant,
    variant_context,
    verify,
    with_changes,
)
from workbench.pipeline._metrics import per_run_metric
from workbench.pipeline._spec import ScenarioSpec

DESIGNS = Path(__file__).resolve().parents[2] / "designs"
START = [-0.17453293, -0.52359878, -0.43633231]


def _design(mixer="coaxial"):
    name = "octorotor_nf_vs_pid" + ("" if mixer == "coaxial" else "_paper_pairs")
    return load_design(DESIGNS / f"{name}.toml")


def _small(d, **changes):
    """Only the stabilisation scenario, 1.5 s, realistic fidelity, no requirements."""
    keep = {"stabilise": d.scenarios["stabilise"].to_plain()}
    keep["stabilise"]["duration"] = 1.5
    ch = {
        "scenarios": keep,
        "requirements": [],
        "simulation.fidelity": ["realistic"],
        **changes,
    }
    return with_changes(d, ch)


def _verify(d):
    v = build_vehicle(d)
    m = build_model(d, v)
    variants = {}
    for name in d.controllers:
        ctx = variant_context(d, name, v, m)
        variants[name] = (ctx, run_variant(ctx))
    return verify(d, v, m, variants)


@pytest.mark.parametrize("mixer", ["coaxial", "paper_pairs"])
def test_both_design_files_load_with_their_mixer(mixer):
    d = _design(mixer)
    assert d.vehicle.overrides["mixer"] == mixer
    assert {c.kind for c in d.controllers.values()} == {"attitude_pid", "it2fnn"}
    assert all(c.rate_hz == 50.0 for c in d.controllers.values())
    np.testing.assert_allclose(d.scenarios["stabilise"].initial_states.euler, START)
    assert d.scenarios["scatter"].initial_states.count == 100


def test_fixed_euler_angles_add_to_the_drawn_ones_and_default_changes_nothing():
    base = {"duration": 1.0, "initial_states": {"count": 7, "attitude": 0.1}}
    trim = np.zeros(21)
    trim[6] = 1.0
    plain = scen_mod.initial_states(4, ScenarioSpec.model_validate(base), trim, 0.0)
    # the draws as before the option existed: uniform roll and pitch, yaw 0
    rng = np.random.default_rng(np.random.SeedSequence(4))
    att = rng.uniform(-0.1, 0.1, (7, 2))
    np.testing.assert_array_equal(
        plain[:, 6:10], euler_to_quat(np.column_stack([att, np.zeros(7)]))
    )
    fixed = ScenarioSpec.model_validate(
        {**base, "initial_states": {**base["initial_states"], "euler": START}}
    )
    x0 = scen_mod.initial_states(4, fixed, trim, 0.0)
    np.testing.assert_allclose(
        quat_to_euler(x0[:, 6:10]), np.column_stack([att, np.zeros(7)]) + START, atol=1e-12
    )


def test_gust_torques_and_sensor_noise_become_disturbances():
    sc = _design().scenarios["gusts"]
    ds = scen_mod.disturbances(sc)
    targets = [getattr(d, "target", None) for d in ds]
    assert targets == ["measurement", "wind_force", "ext_torque"]
    noise, force, torque = ds
    # a small rotation δ about each body axis moves the quaternion's vector part by δ/2
    np.testing.assert_allclose(noise.sigma[7:10], 0.5 * 0.0087)
    np.testing.assert_allclose(noise.sigma[10:13], 0.05)
    assert noise.sigma[:7].max() == 0.0 and noise.hold == pytest.approx(1 / 50)
    for d in (force, torque):
        d.reset(1, np.random.default_rng(0))
    # mid-burst the '1 − cos' profile peaks at the stated amplitude
    np.testing.assert_allclose(force.value(2.25, 1e-3)[0], [0.0, 0.0, 5.0])
    np.testing.assert_allclose(torque.value(4.25, 1e-3)[0], [0.3, 0.3, 0.05])
    assert torque.value(3.0, 1e-3)[0].tolist() == [0.0, 0.0, 0.0]


def _flight(phi):
    """One run whose roll follows phi(t), other angles 0; states (1, T, 21)."""
    t = np.linspace(0.0, 4.0, 401)
    x = np.zeros((1, t.size, 21))
    x[0, :, 6:10] = euler_to_quat(np.column_stack([phi(t), np.zeros((t.size, 2))]))
    u = np.full((1, t.size, 8), 450.0)
    u[0, 17, 3] = 777.0
    kw = dict(
        t=t,
        x=x,
        u_cmd=u,
        valid=np.ones((1, t.size), bool),
        ok=np.ones(1, bool),
        u_max=np.full(8, 800.0),
        r_trim=0.0,
        working=np.ones(8, bool),
    )
    return t, kw


def test_attitude_metrics_closed_forms():
    e0 = 0.5
    t, kw = _flight(lambda t: e0 * np.exp(-t))
    settle = per_run_metric("attitude_settling_time", **kw)[0]
    assert abs(settle - np.log(e0 / np.radians(2.0))) <= 0.01 + 1e-12  # one log step
    ise = per_run_metric("attitude_ise", **kw)[0]
    exact = e0**2 / 2 * (1 - np.exp(-8.0))
    assert ise == pytest.approx(exact, rel=0.02)  # rectangle rule at 10 ms
    assert per_run_metric("attitude_overshoot", **kw)[0] == pytest.approx(0.0, abs=1e-12)
    assert per_run_metric("max_rotor_command", **kw)[0] == 777.0
    # a roll that swings past zero to −0.2 rad: the overshoot is 0.2 rad
    t, kw = _flight(lambda t: 0.2 + 0.4 * np.cos(t))  # from 0.6 rad to −0.2 rad at t = π
    over = per_run_metric("attitude_overshoot", **kw)[0]
    assert over == pytest.approx(0.2, abs=1e-4)


def test_flights_record_the_weights_and_the_projection_check_needs_the_clamp():
    d = _small(_design())
    ver = _verify(d)
    pre = "nf/stabilise/realistic"
    w = ver.data[f"{pre}/first/log/w_theta"]
    t = ver.data[f"{pre}/t"]
    assert w.shape == (t.size, 6)
    assert "pid/stabilise/realistic/first/log/integral" in ver.data
    assert not any(k.startswith("pid/") and "/log/w_" in k for k in ver.data)
    # the weights start at the paper's initial values (× output_scale), on the ball
    from workbench.adaptive import paper_networks

    np.testing.assert_allclose(
        np.linalg.norm(paper_networks()["theta"].w0 * 0.02), np.linalg.norm(w[0]), rtol=1e-2
    )
    checks = {c.name.split(":")[0]: c for c in ver.check_list if c.variant == "nf"}
    proj = checks["projection"]
    assert proj.verdict and proj.value <= 1 + 1e-12
    assert "Lyapunov (28)" in checks and "rises" in checks["Lyapunov (28)"].explanation
    bad = _verify(_small(_design(), **{"controllers.nf.clamp": False}))
    proj = next(c for c in bad.check_list if c.name.startswith("projection"))
    assert not proj.verdict and proj.value > 1.0 + 1e-3


def test_n1_and_n100_give_the_same_vehicle_0():
    d = _design()
    sc = d.scenarios["scatter"].to_plain()
    one = dict(sc, duration=1.0, initial_states={**sc["initial_states"], "count": 1})
    many = dict(sc, duration=1.0, initial_states={**sc["initial_states"], "count": 100})
    d = with_changes(
        d,
        {
            "scenarios": {"one": one, "many": many},
            "requirements": [],
            "simulation.fidelity": ["realistic"],
        },
    )
    ver = _verify(d)
    for v in ("pid", "nf"):
        a = ver.results[(v, "one", "realistic")]
        b = ver.results[(v, "many", "realistic")]
        np.testing.assert_allclose(a.x[0], b.x[0], rtol=1e-12, atol=1e-12)
