"""Cascaded PID: integral action removes the static error a constant force leaves the PD."""

import numpy as np
import pytest

from workbench.controllers import CascadedPD
from workbench.controllers.pid import CascadedPID
from workbench.dynamics import Model
from workbench.dynamics.disturbances import ConstantWind
from workbench.errors import SpecError
from workbench.sim import simulate
from workbench.vehicles import load

CF = load("crazyflie21")
REF = np.array([0.0, 0.0, 1.0])
F = np.array([0.02, 0.01, -0.03])  # N: the z part too, which the adaptive terms do not touch


def fly(ctl, T=20.0):
    x0 = Model(CF).hover_state(1, position=REF)
    r = simulate(CF, ctl, x0, T, ref=REF, disturbances=[ConstantWind(F)], decimate=10)
    return r.x[0, :, :3] - REF


def test_pd_static_error_is_F_over_m_kp_on_every_axis():
    """At rest the PD balances F: z by the thrust, e_z = F_z/(m k_pz); x and y through the tilt,
    whose horizontal force is the thrust T = m g − F_z times θ_des = k_p e/g, so
    e_x = F_x g / (m k_px (g − F_z/m)) — the plain F/(m k_p) only when F_z = 0."""
    e = fly(CascadedPD(CF))
    m, g = CF.mass, CF.g
    kp = np.array([4.0, 4.0, 6.0])
    expected = F / (m * kp)
    expected[:2] *= g / (g - F[2] / m)
    np.testing.assert_allclose(e[-1], expected, rtol=0.01)


def test_pid_removes_it():
    e = fly(CascadedPID(CF, ki_pos=(1.0, 1.0, 2.0)))
    assert np.abs(e[-1]).max() < 1e-3
    # and it got there without winding up past the clamp: never more than the PD's peak ×3
    assert np.abs(e).max() < 3 * np.abs(F / (CF.mass * 4.0)).max()


def test_zero_integral_gain_is_the_pd():
    y = Model(CF).hover_state(4, position=REF)
    y[:, :3] += np.random.default_rng(3).normal(scale=0.05, size=(4, 3))
    pid, pd = CascadedPID(CF, ki_pos=(0.0, 0.0, 0.0)), CascadedPD(CF)
    pid.reset(4)
    pd.reset(4)
    ref = np.tile(REF, (4, 1))
    for _ in range(5):
        np.testing.assert_array_equal(pid.update(0.0, y, ref), pd.update(0.0, y, ref))


def test_anti_windup_clamps_the_integral_acceleration():
    pid = CascadedPID(CF, ki_pos=(2.0, 2.0, 2.0), a_max=0.5)
    pid.reset(1)
    y = Model(CF).hover_state(1, position=REF + np.array([5.0, 0.0, 0.0]))  # a large error
    for _ in range(5000):
        pid.update(0.0, y, REF[None])
    assert np.abs(pid.ki_pos * pid.integral).max() <= 0.5 + 1e-12


@pytest.mark.parametrize("bad", [dict(ki_pos=(1.0, -1.0, 0.0)), dict(ki_pos=(1.0, 1.0)),
                                 dict(a_max=0.0)])
def test_bad_gains_are_refused(bad):
    with pytest.raises(SpecError):
        CascadedPID(CF, **bad)
