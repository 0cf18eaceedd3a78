"""Each fidelity switch does what it says (docs/interfaces.md, "Fidelity levels")."""

import math

import numpy as np
import pytest

from workbench.dynamics import Mixer, Model, quat_multiply
from workbench.errors import SpecError
from workbench.sim import Fidelity, Sensors, simulate
from workbench.vehicles import load

from .conftest import OpenLoop


def test_presets():
    i, r = Fidelity.ideal(), Fidelity.realistic()
    assert (
        i.controller_rates,
        i.motor_lag,
        i.saturation,
        i.sensor_noise,
        i.sensor_rates,
        i.asymmetric_geometry,
        i.controller_delay,
    ) == (False,) * 7
    assert (
        r.controller_rates,
        r.motor_lag,
        r.saturation,
        r.sensor_noise,
        r.sensor_rates,
        r.asymmetric_geometry,
    ) == (True,) * 6
    assert (
        r.controller_delay is False and Fidelity.realistic(controller_delay=True).controller_delay
    )
    assert Fidelity.resolve("ideal") == i
    with pytest.raises(SpecError) as e:
        Fidelity(clipping="priority")
    assert e.value.path == "fidelity.clipping"


def step_command(w0, w1, t_step):
    return lambda t, n: np.full((n, 4), w1 if t >= t_step - 1e-12 else w0)


def test_motor_lag_is_first_order_with_the_rotor_time_constant(cf, cf_model):
    w0 = cf_model.hover_speeds()[0]
    tau = cf.rotors[0].tau_m
    ctrl = OpenLoop(step_command(w0, w0 + 100.0, 0.1))
    r = simulate(
        cf_model, ctrl, cf_model.hover_state(1), 0.2, fidelity=Fidelity.ideal(motor_lag=True)
    )
    t = r.t[r.t >= 0.1]
    expected = w0 + 100.0 * (1 - np.exp(-(t - 0.1) / tau))
    np.testing.assert_allclose(r.x[0, r.t >= 0.1, 13], expected, rtol=0, atol=1e-3)
    # instantaneous motors: the speed is the command from the next step on
    r0 = simulate(cf_model, ctrl, cf_model.hover_state(1), 0.2, fidelity=Fidelity.ideal())
    np.testing.assert_allclose(r0.x[0, r0.t > 0.1 + 1e-9, 13], w0 + 100.0, rtol=0, atol=1e-9)


def test_saturation_clips_speed_commands(cf, cf_model):
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), 3000.0))
    on = simulate(
        cf_model, ctrl, cf_model.hover_state(1), 0.1, fidelity=Fidelity.ideal(saturation=True)
    )
    off = simulate(cf_model, ctrl, cf_model.hover_state(1), 0.1, fidelity=Fidelity.ideal())
    assert np.all(on.u[0, :, :4] == 2500.0) and np.all(on.x[0, 1:, 13:] == 2500.0)
    assert np.all(off.u[0, :, :4] == 3000.0) and np.all(off.x[0, 1:, 13:] == 3000.0)
    # climb: z(t) = a t² / 2 with the clipped thrust
    a = (4 * cf.rotors[0].k_f * 2500.0**2 - cf.mass * cf.g) / cf.mass
    np.testing.assert_allclose(on.x[0, -1, 2], 0.5 * a * 0.1**2, rtol=1e-9)
    assert on.saturated_fraction()[0] == 1.0 and off.saturated_fraction()[0] == 1.0


def test_compensate_clipping_keeps_the_torques(cf, cf_model):
    cmd = np.array([2600.0, 2400.0, 2450.0, 2300.0])
    ctrl = OpenLoop(lambda t, n: np.tile(cmd, (n, 1)))
    mix = Mixer(cf)
    naive = simulate(
        cf_model, ctrl, cf_model.hover_state(1), 0.01, fidelity=Fidelity.ideal(saturation=True)
    )
    comp = simulate(
        cf_model,
        ctrl,
        cf_model.hover_state(1),
        0.01,
        fidelity=Fidelity.ideal(saturation=True, clipping="compensate"),
    )
    np.testing.assert_array_equal(naive.u[0, 0], [2500.0, 2400.0, 2450.0, 2300.0])
    # Algorithm 1 (docs/studies/bebop2_sil.md, clipping compensation): Ω² shifted by 2500² − 2600², torques exactly kept
    np.testing.assert_allclose(comp.u[0, 0], np.sqrt(cmd**2 + 2500.0**2 - 2600.0**2), rtol=1e-12)
    w_cmd, w_comp = mix.wrench(cmd[None]), mix.wrench(comp.u[0, :1])
    np.testing.assert_allclose(w_comp[0, 1:], w_cmd[0, 1:], rtol=1e-9, atol=1e-15)
    assert w_comp[0, 0] < w_cmd[0, 0]
    # same as the dynamics mixer's "compensate" allocation of that wrench
    np.testing.assert_allclose(comp.u[0, 0], mix.allocate(w_cmd, "compensate")[0], rtol=1e-9)


def test_sensor_noise_has_the_configured_standard_deviations(cf_model):
    s = Sensors(position_std=2e-3, velocity_std=0.02, attitude_std=0.01, rate_std=0.05)
    ctrl = OpenLoop(lambda t, n: cf_model.hover_input(n), rate_hz=1000.0)
    x0 = cf_model.hover_state(1)
    x0[0, 3] = 0.3  # moving, so that the state changes between samples
    r = simulate(
        cf_model, ctrl, x0, 2.0, fidelity=Fidelity.ideal(sensor_noise=True), sensors=s, decimate=1
    )
    y = np.array(ctrl.copy.ys)[:, 0]  # (2000, nx) measurements at t = k dt
    x = r.x[0, :-1]
    err = y - x
    for sl, std in ((slice(0, 3), 2e-3), (slice(3, 6), 0.02), (slice(10, 13), 0.05)):
        e = err[:, sl]
        assert abs(e.mean()) < 4 * std / math.sqrt(e.size)
        assert abs(e.std() / std - 1) < 0.05
    # attitude: a body-frame rotation of 0.01 rad per axis
    qerr = quat_multiply(x[:, 6:10] * [1, -1, -1, -1], y[:, 6:10])
    ang = 2 * qerr[:, 1:4] * np.sign(qerr[:, :1])
    assert abs(ang.std() / 0.01 - 1) < 0.05
    np.testing.assert_allclose(np.linalg.norm(y[:, 6:10], axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(err[:, 13:], 0.0)  # rotor speeds pass through


def test_sensor_rates_hold_samples_between_updates(cf_model):
    s = Sensors(position_hz=100.0, velocity_hz=250.0, attitude_hz=500.0, rate_hz=1000.0)
    ctrl = OpenLoop(lambda t, n: cf_model.hover_input(n) * 1.05, rate_hz=1000.0)  # climbing
    r = simulate(
        cf_model,
        ctrl,
        cf_model.hover_state(1),
        0.1,
        fidelity=Fidelity.ideal(sensor_rates=True),
        sensors=s,
    )
    y = np.array(ctrl.copy.ys)[:, 0]
    x = r.x[0, :-1]
    k = np.arange(100)
    np.testing.assert_array_equal(y[:, 2], x[(k // 10) * 10, 2])  # 100 Hz positions
    np.testing.assert_array_equal(y[:, 5], x[(k // 4) * 4, 5])  # 250 Hz velocities
    np.testing.assert_array_equal(y[:, 10:13], x[:, 10:13])  # 1 kHz gyro
    assert len(np.unique(y[:, 2])) == 10


def test_asymmetric_geometry_uses_the_sil_rotors():
    bebop = load("bebop2")
    assert bebop.sil_rotors is not None
    nominal = Model(bebop)
    u_hover = nominal.hover_input(1)
    ctrl = OpenLoop(lambda t, n: np.repeat(u_hover, n, 0), rate_hz=1000.0)
    base = Fidelity.ideal()
    a = simulate(bebop, ctrl, nominal.hover_state(1), 0.5, fidelity=base)
    b = simulate(
        bebop, ctrl, nominal.hover_state(1), 0.5, fidelity=Fidelity.ideal(asymmetric_geometry=True)
    )
    assert a.info["geometry"] == "nominal" and b.info["geometry"] == "sil"
    np.testing.assert_allclose(a.x[0, -1, :13], nominal.hover_state(1)[0, :13], atol=1e-12)
    # front rotors 0.08441 m ahead, back 0.06854 m behind: the nominal hover speeds give a
    # net pitch torque τ_y = −Σ x_i k_f Ω_i² ≠ 0 on the SIL geometry, and q follows its sign
    sil = Model(bebop, geometry="sil")
    tau_y = (sil.M @ (u_hover[0] ** 2))[2]
    assert tau_y < 0
    q = b.x[0, -1, 11]
    assert np.sign(q) == np.sign(tau_y) and abs(q) > 1e-3


def test_reversible_rotors_pull_only_when_asked(cf, cf_model):
    # a negative speed on every rotor: with reversible rotors the vehicle is pulled down at
    # a = -(4 k_f Ω² + m g)/m; without them (today's plant) the thrust is k_f Ω², upwards
    w = -2000.0
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), w))
    T = 0.1
    rev = simulate(
        cf_model, ctrl, cf_model.hover_state(1), T, fidelity=Fidelity.ideal(reversible_rotors=True)
    )
    off = simulate(cf_model, ctrl, cf_model.hover_state(1), T, fidelity=Fidelity.ideal())
    lift = 4 * cf.rotors[0].k_f * w**2
    np.testing.assert_allclose(
        rev.x[0, -1, 2], 0.5 * (-lift - cf.mass * cf.g) / cf.mass * T**2, rtol=1e-9
    )
    np.testing.assert_allclose(
        off.x[0, -1, 2], 0.5 * (lift - cf.mass * cf.g) / cf.mass * T**2, rtol=1e-9
    )
    # saturating, the speed limits become ±omega_max
    sat = simulate(
        cf_model,
        OpenLoop(lambda t, n: np.full((n, 4), -3000.0)),
        cf_model.hover_state(1),
        T,
        fidelity=Fidelity.ideal(reversible_rotors=True, saturation=True),
    )
    assert np.all(sat.u[0, :, :4] == -2500.0) and np.all(sat.x[0, 1:, 13:17] == -2500.0)
    # off is left out of the result's fidelity record (existing results unchanged)
    assert "reversible_rotors" not in Fidelity.ideal().to_dict()
    assert Fidelity.ideal(reversible_rotors=True).to_dict()["reversible_rotors"] is True
    with pytest.raises(SpecError):
        Fidelity(reversible_rotors="yes")
