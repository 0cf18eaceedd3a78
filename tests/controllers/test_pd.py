"""Cascaded PD (Crazyflie study, eqs. 6–9; docs/studies/crazyflie_wind_and_rotor_failure.md) on the
Crazyflie 2.1."""

import numpy as np
import pytest
from scipy.linalg import expm

from workbench.controllers.pd import CascadedPD, allocation_matrix
from workbench.dynamics import Mixer, Model, euler_to_quat
from workbench.errors import ModelError, SpecError
from workbench.sim import Fidelity, simulate
from workbench.vehicles import load


@pytest.fixture(scope="module")
def cf():
    return load("crazyflie21")


@pytest.fixture(scope="module")
def model(cf):
    return Model(cf)


def test_allocation_matches_the_dynamics_mixer(cf):
    np.testing.assert_allclose(allocation_matrix(cf), Mixer(cf).M, rtol=1e-15)


def test_hover_is_an_equilibrium(cf, model):
    pd = CascadedPD(cf)
    pd.reset(1)
    u = pd.update(0.0, model.hover_state(1), None)
    np.testing.assert_allclose(u, model.hover_input(1), rtol=1e-12)  # 1788.6 rad/s
    r = simulate(cf, pd, model.hover_state(1), 2.0, fidelity="ideal", decimate=10)
    assert np.abs(r.x[0, :, :13] - model.hover_state(1)[0, :13]).max() < 1e-9


def test_holds_hover_at_realistic_fidelity(cf, model):
    r = simulate(
        cf,
        CascadedPD(cf),
        model.hover_state(4),
        3.0,
        fidelity=Fidelity.realistic(controller_delay=True),
        ref=np.zeros(3),
        seed=5,
        decimate=10,
    )
    assert all(o.value == "ok" for o in r.outcome)
    assert r.max_error(t0=1.0).max() < 0.01  # metres, with 1 mm / 1 cm/s sensor noise
    assert np.abs(r.euler()[..., :2]).max() < np.deg2rad(2.0)


def test_tracks_a_position_and_yaw_step(cf, model):
    target = np.array([0.5, -0.3, 0.4, 0.3])
    for fid in ("ideal", "realistic"):
        r = simulate(
            cf, CascadedPD(cf), model.hover_state(1), 6.0, fidelity=fid, ref=target, decimate=10
        )
        assert r.outcome[0].value == "ok"
        tol = 1e-3 if fid == "ideal" else 0.01
        np.testing.assert_allclose(r.x[0, -1, :3], target[:3], atol=tol)
        assert abs(r.euler()[0, -1, 2] - 0.3) < (1e-3 if fid == "ideal" else 0.02)
        assert r.settling_time(2, 0.4, tol=0.05)[0] < 3.0


def zoh(A, B, dt):
    """Exact zero-order-hold discretisation (Φ, Γ) of x' = A x + B u."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def linear_x_response(cf, pd, step, dt, n_steps):
    """The x channel linearised at hover with the controller sampled every dt
    and held (what ``fidelity="ideal"`` runs): plant states [x, ẋ, θ, q],
    ẍ = g θ − (c_x/m) ẋ (translational drag c, body axes), θ̇ = q, q̇ = α − (k_r/Iyy) q
    with the held angular-acceleration
    command α_k = −k_p,θ (θ_k − θ_des,k) − k_d,θ q_k and
    θ_des,k = −(K_d ẋ_k + K_p (x_k − x_T))/g (eqs. 6, 9 and the desired attitude)."""
    g, Kp, Kd = cf.g, pd.kp_pos[0], pd.kd_pos[0]
    kp, kd = pd.kp_att[1], pd.kd_att[1]
    c = cf.k_r[1] / cf.inertia[1, 1]
    cx = cf.drag[0] / cf.mass
    A = np.array([[0, 1, 0, 0], [0, -cx, g, 0], [0, 0, 0, 1], [0, 0, 0, -c]], float)
    B = np.array([[0], [0], [0], [1.0]])
    Phi, Gam = zoh(A, B, dt)
    z = np.zeros(4)
    out = [z]
    for _ in range(n_steps):
        th_des = -(Kd * z[1] + Kp * (z[0] - step)) / g
        alpha = -kp * (z[2] - th_des) - kd * z[3]
        z = Phi @ z + Gam[:, 0] * alpha
        out.append(z)
    return np.array(out)


def test_small_step_matches_the_linearised_closed_loop(cf, model):
    pd = CascadedPD(cf)
    step = 0.01
    r = simulate(
        cf,
        pd,
        model.hover_state(1),
        4.0,
        fidelity="ideal",
        ref=np.array([step, 0.0, 0.0]),
        decimate=10,
    )
    zs = linear_x_response(cf, pd, step, 1e-3, 4000)[::10]
    # nonlinear terms are O(θ²) ~ 1e-5 of the response
    np.testing.assert_allclose(r.x[0, :, 0], zs[:, 0], rtol=0, atol=1e-4 * step)
    np.testing.assert_allclose(r.x[0, :, 3], zs[:, 1], rtol=0, atol=1e-4 * np.abs(zs[:, 1]).max())
    np.testing.assert_allclose(
        r.euler()[0, :, 1], zs[:, 2], rtol=0, atol=1e-4 * np.abs(zs[:, 2]).max()
    )
    assert abs(r.x[0, -1, 0] - step) < 0.01 * step  # and it did arrive


def test_vertical_loop_is_exactly_second_order(cf, model):
    pd = CascadedPD(cf)
    r = simulate(
        cf,
        pd,
        model.hover_state(1),
        3.0,
        fidelity="ideal",
        ref=np.array([0.0, 0.0, 0.2]),
        decimate=10,
    )
    # z'' = a_k − (c_z/m) ż with a_k = −K_d ż_k − K_p (z_k − z_T) held over each step
    # (eqs. 6, 8; level flight, so the body-axis drag is −c_z ż)
    A = np.array([[0, 1.0], [0, -cf.drag[2] / cf.mass]])
    Phi, Gam = zoh(A, np.array([[0], [1.0]]), 1e-3)
    z = np.zeros(2)
    zs = [z]
    for _ in range(3000):
        a = -pd.kd_pos[2] * z[1] - pd.kp_pos[2] * (z[0] - 0.2)
        z = Phi @ z + Gam[:, 0] * a
        zs.append(z)
    np.testing.assert_allclose(r.x[0, :, 2], np.array(zs)[::10, 0], rtol=0, atol=1e-10)


def test_recovers_from_a_tilted_start(cf, model):
    x0 = model.hover_state(1)
    x0[0, 6:10] = euler_to_quat([0.4, -0.3, 1.0])
    r = simulate(
        cf, CascadedPD(cf), x0, 4.0, fidelity="realistic", ref=np.array([0, 0, 0, 1.0]), decimate=10
    )
    assert r.outcome[0].value == "ok"
    np.testing.assert_allclose(r.euler()[0, -1], [0, 0, 1.0], atol=0.02)


def test_gyro_compensation_cancels_omega_cross_I_omega(cf, model):
    pd, pdg = CascadedPD(cf), CascadedPD(cf, gyro_compensation=True)
    x = model.hover_state(1)
    x[0, 10:13] = [1.0, -2.0, 0.1]  # small enough that no squared speed is clamped at 0
    pd.reset(1)
    pdg.reset(1)
    M = Mixer(cf).M
    w = M @ pd.update(0, x, None)[0] ** 2
    wg = M @ pdg.update(0, x, None)[0] ** 2
    om = x[0, 10:13]
    np.testing.assert_allclose(wg[1:] - w[1:], np.cross(om, cf.inertia @ om), rtol=1e-8, atol=1e-14)


def test_rejects_bad_arguments(cf):
    with pytest.raises(SpecError) as e:
        CascadedPD(cf, kp_pos=(-1, 1, 1))
    assert e.value.path == "CascadedPD.kp_pos"
    with pytest.raises(ModelError):
        CascadedPD(load("spherical_uav"))
    pd = CascadedPD(cf)
    pd.reset(2)
    with pytest.raises(SpecError):
        pd.update(0.0, Model(cf).hover_state(2), np.zeros((2, 5)))
