"""Disturbances and faults through the engine."""

import math

import numpy as np
import pytest

from workbench.controllers.pd import CascadedPD
from workbench.dynamics.disturbances import ConstantWind, DrydenTurbulence, SensorNoise
from workbench.dynamics.faults import FaultSchedule, RotorLoss
from workbench.sim import Fidelity, Outcome, simulate, vehicle_seed

from .conftest import OpenLoop


def test_constant_wind_force_gives_the_closed_form_pd_offset(cf, cf_model):
    """PD without integral action: at equilibrium tan θ = −F/(m g), the outer loop
    commands a₁ = g θ = −K_p x, and T cos θ = m g with T = m (g + a₃), a₃ = −K_p,z z."""
    F = 0.01
    pd = CascadedPD(cf)
    r = simulate(
        cf,
        pd,
        cf_model.hover_state(1),
        14.0,
        fidelity="ideal",
        disturbances=[ConstantWind([F, 0.0, 0.0])],
        decimate=100,
    )
    th = -math.atan(F / (cf.mass * cf.g))
    x_ss = -cf.g * th / pd.kp_pos[0]
    z_ss = -cf.g * (1 / math.cos(th) - 1) / pd.kp_pos[2]
    assert x_ss == pytest.approx(0.0833, abs=1e-4)
    np.testing.assert_allclose(r.x[0, -1, [0, 2]], [x_ss, z_ss], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(r.euler()[0, -1, 1], th, rtol=1e-5)


def test_stochastic_wind_agrees_vehicle_by_vehicle(cf, cf_model):
    def dryden():
        return DrydenTurbulence([0.5, 0.5, 0.2], [20.0, 20.0, 5.0], airspeed=3.0, force_gain=0.02)

    fid = Fidelity.realistic()
    big = simulate(
        cf,
        CascadedPD(cf),
        cf_model.hover_state(64),
        1.0,
        fidelity=fid,
        seed=9,
        disturbances=[dryden()],
        decimate=10,
    )
    for i in (0, 37):
        one = simulate(
            cf,
            CascadedPD(cf),
            cf_model.hover_state(1),
            1.0,
            fidelity=fid,
            seed=[vehicle_seed(9, i)],
            disturbances=[dryden()],
            decimate=10,
        )
        np.testing.assert_allclose(one.x[0], big.x[i], rtol=0, atol=1e-12)
    assert np.abs(big.x[0, -1, :3] - big.x[1, -1, :3]).max() > 1e-4  # independent gusts


def test_rotor_loss_at_its_time_stops_only_that_vehicle(cf, cf_model):
    faults = FaultSchedule([RotorLoss(0.5, rotor=2, vehicles=[1])])
    r = simulate(
        cf,
        CascadedPD(cf),
        cf_model.hover_state(2),
        3.0,
        fidelity="realistic",
        faults=faults,
        decimate=1,
    )
    k = 500
    assert r.x[1, k - 1, 14] > 1000 and r.x[1, k + 1, 14] == 0.0  # rotor 2 speed forced to zero
    assert r.x[0, k + 1, 14] > 1000
    assert r.outcome[0] is Outcome.OK
    assert r.outcome[1] is not Outcome.OK and r.t_end[1] > 0.5


def test_measurement_noise_disturbance_reaches_the_controller(cf_model):
    ctrl = OpenLoop(lambda t, n: cf_model.hover_input(n), rate_hz=500.0)
    simulate(
        cf_model,
        ctrl,
        cf_model.hover_state(1),
        2.0,
        fidelity="realistic",
        disturbances=[SensorNoise(3, sigma=0.01)],
        sensors=None,
        seed=2,
    )
    y = np.array(ctrl.ys)[:, 0, :3]
    # 0.01 m from the disturbance plus 1 mm of the default position sensor
    assert y.std() == pytest.approx(math.sqrt(0.01**2 + 0.001**2), rel=0.05)


def test_measurement_noise_on_a_slice_of_the_state(cf_model):
    """``first`` puts the noise on y[:, first:first + dim]: on the rates (10..12) the rest of
    the measurement is the clean state, bit for bit (no quaternion renormalisation); on the
    quaternion's vector part (7..9) the quaternion is renormalised."""
    from workbench.errors import SpecError
    from workbench.sim._plant import Disturbances, make_env

    n = 4000
    y0 = np.repeat(cf_model.hover_state(1), n, axis=0)
    q = np.array([0.9, 0.1, -0.3, 0.2])
    y0[:, 6:10] = q / np.linalg.norm(q)
    seeds = [[vehicle_seed(5, i) for i in range(n)]]
    sig = np.array([0.01, 0.02, 0.03])
    rates = Disturbances(
        [SensorNoise(3, sigma=sig, first=10)],
        n,
        seeds,
        make_env(cf_model, n, Fidelity.resolve("ideal")),
    )
    y = y0.copy()
    rates.measurement(0.0, 2e-3, y)
    np.testing.assert_array_equal(y[:, :10], y0[:, :10])
    np.testing.assert_array_equal(y[:, 13:], y0[:, 13:])
    np.testing.assert_allclose((y - y0)[:, 10:13].std(axis=0), sig, rtol=0.05)
    att = Disturbances(
        [SensorNoise(3, sigma=0.05, first=7)],
        n,
        seeds,
        make_env(cf_model, n, Fidelity.resolve("ideal")),
    )
    y = y0.copy()
    att.measurement(0.0, 2e-3, y)
    np.testing.assert_allclose(np.linalg.norm(y[:, 6:10], axis=1), 1.0, rtol=1e-14)
    assert np.all(np.abs(y[:, 7:10] - y0[:, 7:10]).max(axis=0) > 0.05)
    np.testing.assert_array_equal(y[:, 10:], y0[:, 10:])
    past = Disturbances(
        [SensorNoise(3, sigma=0.05, first=cf_model.nx - 1)],
        n,
        seeds,
        make_env(cf_model, n, Fidelity.resolve("ideal")),
    )
    with pytest.raises(SpecError, match=f"components {cf_model.nx - 1}..{cf_model.nx + 1}"):
        past.measurement(0.0, 2e-3, y0.copy())
    with pytest.raises(Exception, match="first: expected an integer >= 0"):
        SensorNoise(3, sigma=0.1, first=-1)


class Recording:
    """Wraps a disturbance and records the (t, dt) of every sample."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []
        self.target = inner.target

    def reset(self, n, rng):
        self.calls = []
        self.inner.reset(n, rng)

    def sample(self, t, dt):
        self.calls.append((round(t, 9), round(dt, 9)))
        return self.inner.sample(t, dt)


def test_disturbances_on_their_own_grid_whatever_the_fidelity_and_logging(cf, cf_model):
    def turb():
        return Recording(
            DrydenTurbulence([0.5, 0.5, 0.2], [20.0, 20.0, 5.0], airspeed=3.0, force_gain=0.02)
        )

    runs = {}
    for fid in ("ideal", "realistic"):
        for dec in (1, 7):
            d = turb()
            r = simulate(
                cf,
                CascadedPD(cf),
                cf_model.hover_state(1),
                0.3,
                fidelity=fid,
                seed=4,
                disturbances=[d],
                decimate=dec,
            )
            runs[fid, dec] = (d.calls, r)
    grid = [(round(k * 2e-3, 9), 2e-3) for k in range(150)]  # the PD's 500 Hz
    assert all(calls == grid for calls, _ in runs.values())
    a, b = runs["realistic", 1][1], runs["realistic", 7][1]
    np.testing.assert_array_equal(a.x[:, ::7], b.x)
    c = simulate(
        cf,
        CascadedPD(cf),
        cf_model.hover_state(1),
        0.3,
        fidelity="ideal",
        seed=4,
        disturbances=[turb()],
        disturbance_hz=1000.0,
    )
    assert c.info["disturbance_hz"] == 1000.0
