"""Disturbances (wind, gusts, Dryden, sensor noise) and timed faults."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from workbench.dynamics import Env, Model
from workbench.dynamics.disturbances import (
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    SensorNoise,
    SinusoidalWind,
    apply_to_env,
    dryden_low_altitude,
    dryden_psd,
)
from workbench.dynamics.faults import FaultSchedule, InertiaChange, RotorEffectiveness, RotorLoss
from workbench.errors import ModelError
from workbench.vehicles import load

SIGMA = np.array([1.5, 1.2, 0.8])
LENGTH = np.array([20.0, 20.0, 10.0])
V = 10.0


def _run(d, dt, t_end, n, seed):
    d.reset(n, np.random.default_rng(seed))
    k = int(round(t_end / dt))
    out = np.empty((k, n, 3))
    for i in range(k):
        out[i] = d.value(i * dt, dt)
    return out


@pytest.mark.parametrize("dt,scale", [(1e-3, 1.0), (1e-2, 1.0), (5e-2, 0.05)])
def test_dryden_sigma_holds_at_any_step(dt, scale):
    # scale 0.05: L = 1 .. 0.5 m, T = L/V = 0.1 .. 0.05 s, a step as long as the correlation
    # time (an Euler-Maruyama discretisation would be 10-25 % off in variance there)
    d = DrydenTurbulence(SIGMA, LENGTH * scale, airspeed=V)
    y = _run(d, dt, 40.0 * min(1.0, 20 * scale), 48, seed=21)
    std = y.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(std, SIGMA, rtol=0.10)
    # the filters' stationary sigma is exact, and so is the sampled one (same step-independent law)
    np.testing.assert_allclose(d.stationary_std(), SIGMA, rtol=1e-12)
    Phi, Lq = d.discretisation(dt)
    P = d._P
    np.testing.assert_allclose(
        Phi @ P @ Phi.T + Lq @ Lq.T, P, rtol=1e-9, atol=1e-12 * np.abs(P).max()
    )


def test_dryden_psd_follows_the_forming_filters():
    dt = 1e-2
    d = DrydenTurbulence(SIGMA, LENGTH, airspeed=V)
    y = _run(d, dt, 400.0, 16, seed=5)
    fs = 1 / dt
    f, P = welch(y, fs=fs, nperseg=4096, axis=0)  # one-sided, per Hz
    P = P.mean(axis=1)  # average the vehicles
    edges = np.geomspace(0.03, 5.0, 9)
    for j, comp in enumerate("uvw"):
        spec = 2 * np.pi * dryden_psd(2 * np.pi * f, SIGMA[j], LENGTH[j], V, comp)  # per Hz
        for lo, hi in zip(edges[:-1], edges[1:]):
            band = (f >= lo) & (f < hi)
            ratio = P[band, j].mean() / spec[band].mean()
            assert 0.8 < ratio < 1.25, (comp, lo, hi, ratio)
    # the v/w spectra are not first order: at high frequency they fall as 1/omega^2 with 3/2
    # times the u level for equal sigma and L (3 L/(pi V) / (L omega/V)^2 vs 2 L/(pi V) / ...)
    w = 2 * np.pi * 50.0
    assert math.isclose(
        dryden_psd(w, 1, 20, V, "v") / dryden_psd(w, 1, 20, V, "u"), 1.5, rel_tol=1e-3
    )


def test_dryden_psd_integrates_to_sigma_squared():
    from scipy.integrate import quad

    for comp in "uvw":
        val, _ = quad(
            lambda w, comp=comp: dryden_psd(w, 1.3, 30.0, 12.0, comp), 0, np.inf, limit=200
        )
        assert math.isclose(val, 1.3**2, rel_tol=1e-8)


def test_dryden_is_seeded_and_batched():
    d = DrydenTurbulence(SIGMA, LENGTH, airspeed=V)
    a = _run(d, 1e-2, 1.0, 4, seed=3)
    b = _run(d, 1e-2, 1.0, 4, seed=3)
    c = _run(d, 1e-2, 1.0, 4, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert not np.allclose(a[:, 0], a[:, 1])  # the vehicles see independent turbulence


def test_dryden_per_vehicle_generators():
    """With one generator per vehicle, vehicle i's history does not depend on the batch size."""
    d = DrydenTurbulence(SIGMA, LENGTH, airspeed=V)
    seeds = np.random.SeedSequence(42).spawn(5)

    def run(n):
        d.reset(n, [np.random.default_rng(s) for s in seeds[:n]])
        return np.array([d.value(k * 1e-2, 1e-2) for k in range(300)])  # > one 256 block

    a, b = run(2), run(5)
    np.testing.assert_array_equal(a, b[:, :2])
    with pytest.raises(ModelError, match="sequence of 3"):
        d.reset(3, [np.random.default_rng(0)] * 2)
    s = SensorNoise(2, sigma=1.0)
    s.reset(2, [np.random.default_rng(x) for x in seeds[:2]])
    y2 = s.sample(0.0, 1e-3)
    s.reset(1, [np.random.default_rng(seeds[0])])
    np.testing.assert_array_equal(s.sample(0.0, 1e-3), y2[:1])


def test_dryden_heading_and_force_gain():
    d0 = DrydenTurbulence(SIGMA, LENGTH, airspeed=V)
    d1 = DrydenTurbulence(SIGMA, LENGTH, airspeed=V, heading=np.pi / 2, force_gain=0.2)
    a, b = _run(d0, 1e-2, 0.5, 2, 9), _run(d1, 1e-2, 0.5, 2, 9)
    np.testing.assert_allclose(b[..., 0], -0.2 * a[..., 1], atol=1e-12)
    np.testing.assert_allclose(b[..., 1], 0.2 * a[..., 0], atol=1e-12)
    assert d0.target == "wind_velocity" and d1.target == "wind_force"


def test_dryden_low_altitude_mil_f_8785c():
    # at h = 1000 ft the low-altitude model meets the medium-altitude one: L_u = L_v = 1000 ft
    sigma, L = dryden_low_altitude(304.8, w20=15 * 0.514444)
    np.testing.assert_allclose(L, [304.8, 304.8, 304.8], rtol=1e-3)
    np.testing.assert_allclose(sigma[:2], sigma[2], rtol=1e-3)
    assert math.isclose(sigma[2], 0.1 * 15 * 0.514444)


def test_dryden_validation():
    with pytest.raises(ModelError, match="length"):
        DrydenTurbulence(SIGMA, [1.0, 0.0, 1.0], airspeed=V)
    with pytest.raises(ModelError, match="airspeed"):
        DrydenTurbulence(SIGMA, LENGTH, airspeed=0.0)
    with pytest.raises(ModelError, match="reset"):
        DrydenTurbulence(SIGMA, LENGTH, airspeed=V).sample(0.0, 1e-3)


def test_wind_forces():
    c = ConstantWind([0.08, 0.08, 0.0])  # Crazyflie study, Table II case 3
    c.reset(3)
    np.testing.assert_array_equal(c.sample(1.0, 1e-3)["wind_force"], [[0.08, 0.08, 0.0]] * 3)
    s = SinusoidalWind([0.5, 0, 0], frequency=1 / (2 * np.pi))  # Table II case 4: 0.5 sin t
    s.reset(1)
    for t in (0.3, 1.7, 4.0):
        np.testing.assert_allclose(s.value(t, 1e-3)[0], [0.5 * math.sin(t), 0, 0], atol=1e-15)
    # spherical-UAV scenario 2 suggestion (docs/studies/spherical_uav_nndob.md): 0.005 + 0.005 sin(2 pi 0.5 t) N m on the torques
    s2 = SinusoidalWind([0.005] * 3, frequency=0.5, offset=[0.005] * 3, target="ext_torque")
    s2.reset(1)
    assert list(s2.sample(0.5, 1e-3)) == ["ext_torque"]
    np.testing.assert_allclose(s2.sample(0.5, 1e-3)["ext_torque"], [[0.01] * 3])


def test_every_disturbance_answers_value_as_its_sample():
    # the protocol: value(t, dt) is the (n, 3) array sample(t, dt) holds for its target
    # (ConstantWind's constructor argument used to shadow the method)
    rng = np.random.default_rng(3)
    for d in (
        ConstantWind([0.08, 0.08, 0.0]),
        SinusoidalWind([0.5, 0, 0], frequency=0.2),
        DiscreteGust([0.0, 0.0, 2.0], duration=0.4, times=[0.1]),
        DrydenTurbulence(SIGMA, LENGTH, airspeed=V),
    ):
        d.reset(2, rng)
        v = d.value(0.2, 1e-3)
        assert isinstance(v, np.ndarray) and v.shape == (2, 3), type(d).__name__
    c = ConstantWind([1.0, 2.0, 3.0])
    c.reset(2)
    np.testing.assert_array_equal(c.value(0.5, 1e-3), c.sample(0.5, 1e-3)["wind_force"])
    np.testing.assert_array_equal(c.vector, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        c.vector[0] = 0.0  # read-only


def test_discrete_gust_shapes():
    g = DiscreteGust([0.0, 0.0, 2.0], duration=0.4, times=[1.0, 3.0])
    g.reset(1)
    z = [g.value(t, 1e-3)[0, 2] for t in (0.99, 1.1, 1.2, 1.4, 2.0, 3.2)]
    np.testing.assert_allclose(z, [0.0, 1.0, 2.0, 0.0, 0.0, 2.0], atol=1e-12)
    r = DiscreteGust([1.0, 0.0, 0.0], duration=0.5, times=1.0, shape="ramp")
    r.reset(1)
    x = [r.value(t, 1e-3)[0, 0] for t in (0.5, 1.25, 1.5, 5.0)]
    np.testing.assert_allclose(x, [0.0, 0.5, 1.0, 1.0], atol=1e-12)


def test_sensor_noise_band_limited():
    n = SensorNoise(2, psd=[1e-4, 4e-4], bandwidth=25.0)
    np.testing.assert_allclose(n.sigma, np.sqrt(np.array([1e-4, 4e-4]) * 25.0))
    n.reset(200, np.random.default_rng(0))
    dt = 1e-3
    y = np.array([n.sample(k * dt, dt) for k in range(2000)])  # 2 s at 1 kHz
    # held for 1/(2B) = 20 ms: 20 equal samples, then a fresh independent draw
    assert np.all(y[1:20] == y[0]) and not np.any(y[20] == y[19])
    held = y[::20]
    np.testing.assert_allclose(held.reshape(-1, 2).std(axis=0), n.sigma, rtol=0.05)
    corr = np.corrcoef(held[:-1, :, 0].ravel(), held[1:, :, 0].ravel())[0, 1]
    assert abs(corr) < 0.05
    w = SensorNoise(3, sigma=0.1)
    w.reset(1000, np.random.default_rng(1))
    a, b = w.sample(0.0, dt), w.sample(dt, dt)
    assert not np.any(a == b)
    np.testing.assert_allclose(a.std(), 0.1, rtol=0.1)
    with pytest.raises(ModelError, match="bandwidth"):
        SensorNoise(1, psd=1e-3)


def test_apply_to_env_sums_targets():
    env = Env(2, 4)
    env.wind_force = 9.0  # stale values are cleared
    ds = [
        ConstantWind([1.0, 0, 0]),
        ConstantWind([0.5, 0, 0]),
        ConstantWind([0, 0, 0.01], target="ext_torque"),
        SensorNoise(3, sigma=1.0),
    ]
    for d in ds:
        d.reset(2, np.random.default_rng(0))
    apply_to_env(env, ds, 0.0, 1e-3)
    np.testing.assert_array_equal(env.wind_force, [[1.5, 0, 0]] * 2)
    np.testing.assert_array_equal(env.ext_torque, [[0, 0, 0.01]] * 2)
    np.testing.assert_array_equal(env.wind_velocity, 0.0)


# ------------------------------------------------------------------ faults
def test_fault_schedule_subset_and_order():
    env = Env(4, 4)
    sched = FaultSchedule(
        [
            InertiaChange(12.0, 0.3),
            RotorEffectiveness(2.0, 3, 0.6, vehicles=[0, 2]),
            RotorLoss(5.0, 1, vehicles=np.array([False, True, False, False])),
        ]
    )
    assert sched.update(1.0, env) == []
    assert [type(e).__name__ for e in sched.update(6.0, env)] == ["RotorEffectiveness", "RotorLoss"]
    np.testing.assert_array_equal(env.rotor_effectiveness[:, 2], [0.6, 1.0, 0.6, 1.0])
    np.testing.assert_array_equal(env.rotor_effectiveness[:, 0], [1.0, 0.0, 1.0, 1.0])
    assert sched.update(7.0, env) == []  # applied once
    sched.update(12.0, env)
    np.testing.assert_array_equal(env.inertia_scale, 0.3)
    sched.reset()
    env.clear()
    assert len(sched.update(100.0, env)) == 3


def test_fault_validation():
    with pytest.raises(ModelError, match=r"rotor: expected a rotor number in 1..4, got 5"):
        RotorLoss(1.0, 5).apply(Env(1, 4))
    with pytest.raises(ModelError, match=r"rotor number in 1..4, got 0"):
        RotorLoss(1.0, 0).apply(Env(1, 4))
    with pytest.raises(ModelError, match="factor"):
        RotorEffectiveness(1.0, 1, 1.5)
    with pytest.raises(ModelError, match="factor"):
        InertiaChange(1.0, 0.0)


def test_rotor_loss_forces_speed_to_zero_in_the_model():
    m = Model(load("bebop2"))
    env = m.env(2)
    x, u = m.hover_state(2), m.hover_input(2)
    RotorLoss(0.0, 2, vehicles=[1]).apply(env)
    x1 = m.step(x, u, 1e-3, env)
    assert x1[1, 13 + 1] == 0.0 and x1[0, 13 + 1] == x[0, 13 + 1]
    # and the healthy vehicle still hovers while the faulty one rolls
    assert abs(x1[0, 10]) < 1e-12 and abs(x1[1, 10]) > 1e-3
