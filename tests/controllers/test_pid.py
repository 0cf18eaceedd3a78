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


def _pd_equilibrium(F, kp, m, g):
    """Exact rest point of the cascaded PD under a constant force F (ψ = 0).

    The PD asks a = −k_p e, tilts to θ = a_x/g, φ = −a_y/g and thrusts T = m (g + a_z) along
    body z; at rest R(φ, θ) [0, 0, T] + F − [0, 0, m g] = 0 (ZYX, R e_z = [cφ sθ, −sφ, cφ cθ]).
    """
    from scipy.optimize import fsolve

    def res(e):
        a = -kp * e
        th, ph, T = a[0] / g, -a[1] / g, m * (g + a[2])
        return [
            T * np.cos(ph) * np.sin(th) + F[0],
            -T * np.sin(ph) + F[1],
            T * np.cos(ph) * np.cos(th) + F[2] - m * g,
        ]

    return fsolve(res, F / (m * kp), xtol=1e-13)


def test_pd_static_error_is_F_over_m_kp_to_first_order():
    """F/(m k_p) per axis is the first-order rest point; with F_z the x, y offsets scale by
    g/(g − F_z/m) (the thrust that tilts is m g − F_z) and the tilt costs a little lift."""
    e = fly(CascadedPD(CF))
    m, g = CF.mass, CF.g
    kp = np.array([4.0, 4.0, 6.0])
    exact = _pd_equilibrium(F, kp, m, g)
    np.testing.assert_allclose(e[-1], exact, rtol=2e-3)
    first = F / (m * kp)
    np.testing.assert_allclose(exact, first, rtol=0.1)  # the closed form, to first order
    # the thrust coupling, to second order in the tilt (θ² ≈ 0.4 % here)
    np.testing.assert_allclose(exact[:2], first[:2] * g / (g - F[2] / m), rtol=5e-3)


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


@pytest.mark.parametrize(
    "bad", [dict(ki_pos=(1.0, -1.0, 0.0)), dict(ki_pos=(1.0, 1.0)), dict(a_max=0.0)]
)
def test_bad_gains_are_refused(bad):
    with pytest.raises(SpecError):
        CascadedPID(CF, **bad)
