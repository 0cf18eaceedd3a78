"""The batched nonlinear model: trim, accuracy against DOP853, invariants, motors, rotor loss."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench.dynamics import (
    Env,
    Model,
    euler_to_quat,
    quat_multiply,
    quat_to_euler,
    rotation_matrix,
)
from workbench.errors import ModelError
from workbench.vehicles import list_presets, load


# ------------------------------------------------------------------ hover trim
@pytest.mark.parametrize("name", list_presets())
@pytest.mark.parametrize("geometry", ["nominal", "sil"])
def test_hover_trim_reproduces_weight(name, geometry):
    v = load(name)
    m = Model(v, geometry)
    w = m.hover_speeds()
    # thrust exactly the weight, every torque zero
    W = m.M @ w**2
    assert math.isclose(W[0], v.weight, rel_tol=1e-13)
    np.testing.assert_allclose(W[1:], 0.0, atol=1e-15 * v.weight)
    # independent sum over rotors (not through M): sum k_f w^2 and the moment arms
    T = sum(r.k_f * wi**2 for r, wi in zip(m.rotors, w))
    assert math.isclose(T, v.mass * v.g, rel_tol=1e-13)
    xdot = m.rhs(0.0, m.hover_state(2), m.hover_input(2))
    assert np.abs(xdot).max() < 1e-12 * v.g


def test_crazyflie_hover_speed():
    m = Model(load("crazyflie21"))
    np.testing.assert_allclose(m.hover_speeds(), 1788.6, atol=0.05)
    assert round(float(m.hover_input(1)[0, 0]), 1) == 1788.6


def test_bebop_sil_hover_balances_asymmetric_arms():
    m = Model(load("bebop2"), "sil")
    w2 = m.hover_speeds() ** 2
    x = np.array([r.position[0] for r in m.rotors])
    k_f = m.rotors[0].k_f
    # pitch balance: sum x_i F_i = 0 with front arms 0.08441, back 0.06854
    assert abs(np.sum(x * k_f * w2)) < 1e-15
    assert w2[0] < w2[1]  # the longer front arm needs less thrust


# ------------------------------------------------------------------ accuracy
def _manoeuvre(m, dt=1e-3):
    """Four held input segments of 0.5 s around hover, different per rotor."""
    h = m.hover_input(1)[0]
    segs = []
    for k, f in enumerate(
        [
            (1.05, 0.97, 1.02, 0.99),
            (0.98, 1.03, 0.99, 1.04),
            (1.0, 1.0, 1.06, 0.96),
            (1.02, 0.99, 0.98, 1.01),
        ]
    ):
        u = h.copy()
        u[: m.n_rotors] = h[: m.n_rotors] * np.resize(np.array(f), m.n_rotors)
        if m.n_flaps:
            u[m.n_rotors :] = [0.2 * (-1) ** k, -0.15]
        segs.append(u)
    return segs


# The Crazyflie's 5 ms motor lag is stiff for a 1 ms step: with lag, RK4 at 1 ms is 1.1e-7 m
# off DOP853 after 2 s (a fourth-order error: 6.4e-9 m at 0.5 ms), so it is checked with ideal
# motors at 1 ms and with the lag at 0.5 ms.
@pytest.mark.parametrize(
    "name,geometry,instant,dt",
    [
        ("crazyflie21", "nominal", True, 1e-3),
        ("crazyflie21", "nominal", False, 5e-4),
        ("bebop2", "sil", False, 1e-3),
        ("spherical_uav", "nominal", False, 1e-3),
        ("octorotor", "nominal", False, 1e-3),
    ],
)
def test_rk4_matches_dop853(name, geometry, instant, dt):
    v = load(name, drag=0.05, k_r=1e-4) if name != "crazyflie21" else load(name, drag=0.01)
    m = Model(v, geometry)
    env = m.env(1, instant_motors=instant)
    env.wind_velocity = [1.0, -0.5, 0.2]
    env.wind_force = [0.01, 0.0, -0.02]
    env.ext_torque = [1e-6, -2e-6, 1e-6]
    x0 = m.hover_state(1)[0]
    x0[3:6] = [0.3, -0.2, 0.1]
    x0[6:10] = euler_to_quat([0.05, -0.03, 0.4])
    x0[10:13] = [0.2, -0.1, 0.3]
    seg_steps = int(round(0.5 / dt))
    x_rk = x0.copy()
    x_ref = x0.copy()
    for u in _manoeuvre(m):
        x_rk = m.step(x_rk, u, dt, env, nsteps=seg_steps)
        x_ref = m.actuator_state(x_ref, u, env)  # ideal motors jump to the command
        sol = solve_ivp(
            lambda t, x, u=u: m.rhs(t, x, u, env),
            (0.0, dt * seg_steps),
            x_ref,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        assert sol.success
        x_ref = sol.y[:, -1]
    moved = np.linalg.norm(x_ref[:3] - x0[:3])
    assert moved > 0.2  # a real manoeuvre, not a hover
    assert np.abs(x_rk[:3] - x_ref[:3]).max() < 1e-8
    assert np.abs(x_rk[10:13] - x_ref[10:13]).max() < 1e-7


def test_torque_free_tumbling_invariants():
    v = load("spherical_uav", k_r=0.0)  # full (non-diagonal) inertia
    m = Model(v)
    env = m.env(1, saturate=False)
    x = m.hover_state(1)
    x[0, m.ROTOR] = 0.0
    x[0, 10:13] = [3.0, -2.0, 5.0]
    u = np.zeros((1, m.nu))
    J = v.inertia

    def momentum(x):
        return rotation_matrix(x[0, 6:10]) @ J @ x[0, 10:13]

    def energy(x):
        w = x[0, 10:13]
        return 0.5 * w @ J @ w

    H0, E0 = momentum(x), energy(x)
    x10 = m.step(x, u, 1e-3, env, nsteps=10_000)
    assert abs(np.linalg.norm(x10[0, 6:10]) - 1.0) < 1e-9
    np.testing.assert_allclose(momentum(x10), H0, rtol=0, atol=1e-9 * np.linalg.norm(H0))
    assert abs(energy(x10) - E0) < 1e-9 * E0
    # the body rates did change (asymmetric top), so the test is not trivial
    assert np.abs(x10[0, 10:13] - x[0, 10:13]).max() > 0.1


def test_gravity_free_fall_closed_form():
    m = Model(load("bebop2", drag=0.0))
    x = m.hover_state(1)
    x[0, 3:6] = [1.0, 2.0, 3.0]
    u = np.zeros((1, m.nu))
    env = m.env(1, instant_motors=True)
    x2 = m.step(x, u, 1e-3, env, nsteps=1000)
    t = 1.0
    np.testing.assert_allclose(x2[0, :3], [1.0, 2.0, 3.0 * t - 0.5 * 9.81 * t**2], atol=1e-12)
    # with the preset's horizontal drag c the level vehicle coasts as v e^{-c t / m}
    m = Model(load("bebop2"))
    c = m.vehicle.drag[0]
    x2 = m.step(x, u, 1e-3, env, nsteps=1000)
    np.testing.assert_allclose(x2[0, 3], math.exp(-c * t / 0.5), rtol=1e-10)
    np.testing.assert_allclose(x2[0, 0], 0.5 / c * (1 - math.exp(-c * t / 0.5)), rtol=1e-10)


# ------------------------------------------------------------------ motors
def test_motor_lag_reaches_63_percent_at_tau():
    v = load("bebop2")
    m = Model(v)
    tau = v.rotors[0].tau_m
    x = m.hover_state(1)
    w0 = x[0, m.ROTOR].copy()
    u = m.hover_input(1)
    u[0, : m.n_rotors] = 1000.0
    n = 125  # tau = 12.5 ms at 0.1 ms
    x2 = m.step(x, u, tau / n, m.env(1), nsteps=n)
    frac = (x2[0, m.ROTOR] - w0) / (1000.0 - w0)
    np.testing.assert_allclose(frac, 1 - math.exp(-1), atol=1e-9)
    assert round(float(frac[0]), 3) == 0.632


def test_motor_rate_limit_holds():
    v = load("crazyflie21", rate_max=2e4)
    m = Model(v)
    x = m.hover_state(1)
    u = m.hover_input(1)
    u[0, :] = 2500.0
    dt = 1e-4
    w = [x[0, 13]]
    for _ in range(300):
        x = m.step(x, u, dt, m.env(1))
        w.append(x[0, 13])
    rate = np.diff(w) / dt
    assert rate.max() <= 2e4 * (1 + 1e-9)
    # while the unlimited lag would demand more, the speed ramps at exactly the limit
    np.testing.assert_allclose(rate[:10], 2e4, rtol=1e-9)
    assert w[-1] <= 2500.0
    # without saturation the same command follows the plain lag
    x = m.hover_state(1)
    x1 = m.step(x, u, dt, m.env(1, saturate=False))
    assert (x1[0, 13] - x[0, 13]) / dt > 5e4


def test_speed_saturation_switch_and_instant_motors():
    m = Model(load("crazyflie21"))
    x = m.hover_state(1)
    u = np.full((1, 4), 3000.0)
    on = m.step(x, u, 1e-3, m.env(1, instant_motors=True))
    off = m.step(x, u, 1e-3, m.env(1, instant_motors=True, saturate=False))
    np.testing.assert_array_equal(on[0, m.ROTOR], 2500.0)
    np.testing.assert_array_equal(off[0, m.ROTOR], 3000.0)
    # the forces use the commanded speed at once: vertical acceleration from k_f w^2
    a_on = m.rhs(0.0, x, u, m.env(1, instant_motors=True))[0, 5]
    assert math.isclose(a_on, 4 * 2.3e-8 * 2500**2 / 0.030 - 9.81, rel_tol=1e-12)


# ------------------------------------------------------------------ rotor loss (spinning hover)
def test_rotor_loss_open_loop_spin_rate():
    v = load("crazyflie21")
    m = Model(v)
    k_f, k_m = v.rotors[0].k_f, v.rotors[0].k_m
    d = k_m / k_f
    w13 = math.sqrt(v.weight / 2 / k_f)  # F1 = F3 = mg/2 -> 2529 rad/s > 2500
    assert round(w13) == 2529
    env = m.env(1, saturate=False)
    env.rotor_effectiveness[0, 1] = 0.0  # rotor 2 lost
    u = np.array([[w13, 1500.0, w13, 0.0]])  # rotor 4 opposite at zero thrust
    x = m.hover_state(1)
    x[0, m.ROTOR] = [w13, 0.0, w13, 0.0]  # start at the commanded speeds (no spin-down torque)
    x = m.step(x, u, 1e-3, env, nsteps=40_000)
    r_bar = v.weight * d / v.k_r[2]
    assert round(r_bar, 2) == 90.96
    assert abs(x[0, 12] - r_bar) < 1e-4 * r_bar
    assert x[0, 13 + 1] == 0.0  # speed forced to zero
    np.testing.assert_allclose(x[0, 10:12], 0.0, atol=1e-9)  # roll/pitch torques balance
    np.testing.assert_allclose(x[0, 3:6], 0.0, atol=1e-9)  # F1 + F3 = mg, level
    # with saturation the same command cannot be held
    x_sat = m.step(m.hover_state(1), u, 1e-3, m.env(1), nsteps=100)
    assert x_sat[0, 13] <= 2500.0


def test_partial_effectiveness_scales_thrust():
    m = Model(load("octorotor"))
    x, u = m.hover_state(1), m.hover_input(1)
    env = m.env(1)
    env.rotor_effectiveness[0, :] = 0.5
    a = m.rhs(0.0, x, u, env)[0, 5]
    assert math.isclose(a, -0.5 * 9.81, rel_tol=1e-12)


def test_inertia_scale_speeds_up_rotation():
    m = Model(load("spherical_uav"))
    x, u = m.hover_state(1), m.hover_input(1)
    env = m.env(1)
    env.ext_torque = [0.005, 0.0, 0.0]
    w1 = m.rhs(0.0, x, u, env)[0, 10:13]
    env.inertia_scale = 0.3
    w2 = m.rhs(0.0, x, u, env)[0, 10:13]
    np.testing.assert_allclose(w2, w1 / 0.3, rtol=1e-12)
    np.testing.assert_allclose(
        w1, np.linalg.solve(load("spherical_uav").inertia, [0.005, 0, 0]), rtol=1e-10
    )


# ------------------------------------------------------------------ terms of the rhs
def test_gyroscopic_torque_matches_formula():
    v = load("crazyflie21")
    m = Model(v)
    x, u = m.hover_state(1), m.hover_input(1)
    u[0] *= [1.1, 0.9, 1.05, 0.95]
    x[0, 13:17] = u[0]
    x[0, 10:13] = [2.0, -1.0, 0.5]
    on = m.rhs(0.0, x, u, m.env(1))[0, 10:13]
    off = m.rhs(0.0, x, u, m.env(1, rotor_gyro=False))[0, 10:13]
    h = np.zeros(3)
    for r, w in zip(v.rotors, x[0, 13:17]):
        h += -r.spin * r.inertia * w * np.array([0.0, 0.0, 1.0])
    expected = np.linalg.solve(v.inertia, -np.cross(x[0, 10:13], h))
    np.testing.assert_allclose(on - off, expected, rtol=1e-10)


def test_translational_drag_settles_at_wind_speed():
    m = Model(load("bebop2", drag=[0.3, 0.3, 0.5]))
    env = m.env(1)
    env.wind_velocity = [2.0, -1.0, 0.0]
    x = m.step(m.hover_state(1), m.hover_input(1), 1e-3, env, nsteps=40_000)
    np.testing.assert_allclose(x[0, 3:6], [2.0, -1.0, 0.0], atol=1e-6)


def test_flap_vectoring_seed_002_eqs_3_4():
    v = load("spherical_uav")
    m = Model(v)
    a1, a2 = 0.3, -0.2
    u = m.hover_input(1)
    u[0, 2:] = [a1, a2]
    x = m.hover_state(1)
    env = m.env(1, instant_motors=True)
    xd = m.rhs(0.0, x, u, env)[0]
    F = v.weight
    # Matassini et al. eq. (3) in NED body axes, converted to ours (y, z flip)
    n = math.sqrt(math.cos(a1) ** 2 * math.sin(a2) ** 2 + math.cos(a2) ** 2)
    f_ned = (
        F
        / n
        * np.array(
            [
                -math.cos(a1) * math.sin(a2),
                math.sin(a1) * math.cos(a2),
                -math.cos(a1) * math.cos(a2),
            ]
        )
    )
    f_flu = f_ned * [1, -1, -1]
    np.testing.assert_allclose(xd[3:6] * v.mass + [0, 0, v.weight], f_flu, rtol=1e-12)
    # eq. (4): [L, M, N] = [-d_V F_y, d_V F_x, tau] in NED, converted to ours
    mom_ned = np.array([-v.flaps.d_V * f_ned[1], v.flaps.d_V * f_ned[0], 0.0])
    np.testing.assert_allclose(v.inertia @ xd[10:13], mom_ned * [1, -1, -1], rtol=1e-12, atol=1e-15)
    # the flap lag: first-order with tau = 0.175 s
    xl = m.rhs(0.0, x, u, m.env(1))[0]
    np.testing.assert_allclose(xl[m.FLAP], np.array([a1, a2]) / 0.175, rtol=1e-12)


def test_batch_rows_are_independent_and_parallel_matches_serial():
    m = Model(load("crazyflie21"))
    rng = np.random.default_rng(7)
    n = 16
    x = m.hover_state(n)
    x[:, 10:13] = rng.normal(0, 0.5, (n, 3))
    u = m.hover_input(n) * rng.uniform(0.95, 1.05, (n, 4))
    env = m.env(n)
    env.wind_force = rng.normal(0, 0.01, (n, 3))
    env.rotor_effectiveness[3, 2] = 0.0
    xs = m.step(x, u, 1e-3, env, nsteps=50, parallel=False)
    xp = m.step(x, u, 1e-3, env, nsteps=50, parallel=True)
    np.testing.assert_array_equal(xs, xp)
    for i in (0, 3, 11):
        e1 = m.env(1)
        e1.wind_force = env.wind_force[i]
        e1.rotor_effectiveness = env.rotor_effectiveness[i]
        np.testing.assert_array_equal(m.step(x[i], u[i], 1e-3, e1, nsteps=50), xs[i])


def test_rotor_count_beyond_the_kernel_layout_is_refused_and_the_largest_flies():
    import dataclasses

    from workbench.dynamics import _kernel

    octo = load("octorotor")
    many = dataclasses.replace(octo, rotors=tuple(octo.rotors) * 2, sil_rotors=None)
    m = Model(many)  # 16 rotors: the most the chunk buffer holds
    assert m.n_rotors == _kernel.NRMAX == 16
    x = m.hover_state(3)
    w = np.sqrt(octo.mass * octo.g / (16 * octo.rotors[0].k_f))
    xdot = m.rhs(0.0, x, np.full((3, 16), w))
    np.testing.assert_allclose(xdot[:, 5], 0.0, atol=1e-12)  # 16 equal rotors carry the weight
    too_many = dataclasses.replace(many, rotors=tuple(many.rotors) + (octo.rotors[0],))
    with pytest.raises(ModelError, match=r"17 rotors.*at most 16 rotors"):
        Model(too_many)


def test_shape_errors_name_the_argument():
    m = Model(load("crazyflie21"))
    with pytest.raises(ModelError, match=r"x: expected shape \(N, 17\)"):
        m.rhs(0.0, np.zeros((2, 5)), np.zeros((2, 4)))
    with pytest.raises(ModelError, match="u: expected"):
        m.step(m.hover_state(2), np.zeros((3, 4)), 1e-3)
    with pytest.raises(ModelError, match="dt"):
        m.step(m.hover_state(1), m.hover_input(1), 0.0)
    with pytest.raises(ModelError, match="env"):
        m.step(m.hover_state(2), m.hover_input(2), 1e-3, m.env(3))
    with pytest.raises(ModelError, match="rotor_effectiveness"):
        m.env(1).rotor_effectiveness = 1.5


# ------------------------------------------------------------------ attitude helpers
def test_rotation_matrix_is_zyx_of_seed_000_eq4():
    phi, th, psi = 0.3, -0.5, 1.2
    R = rotation_matrix(euler_to_quat([phi, th, psi]))
    c, s = np.cos, np.sin
    R4 = np.array(
        [
            [
                c(psi) * c(th),
                -s(psi) * c(phi) + c(psi) * s(th) * s(phi),
                s(psi) * s(phi) + c(psi) * s(th) * c(phi),
            ],
            [
                s(psi) * c(th),
                c(psi) * c(phi) + s(psi) * s(th) * s(phi),
                -c(psi) * s(phi) + s(psi) * s(th) * c(phi),
            ],
            [-s(th), c(th) * s(phi), c(th) * c(phi)],
        ]
    )
    np.testing.assert_allclose(R, R4, atol=1e-15)


def test_euler_round_trip_and_quaternion_product():
    rng = np.random.default_rng(3)
    e = np.column_stack(
        [rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3, 3, 50)]
    )
    np.testing.assert_allclose(quat_to_euler(euler_to_quat(e)), e, atol=1e-12)
    q1, q2 = euler_to_quat(e[:10]), euler_to_quat(e[10:20])
    np.testing.assert_allclose(
        rotation_matrix(quat_multiply(q1, q2)),
        rotation_matrix(q1) @ rotation_matrix(q2),
        atol=1e-14,
    )


def test_quaternion_kinematics_body_rates():
    # a constant body rate about x_B for 1 s rotates by exactly that angle about x_B
    m = Model(load("crazyflie21", k_r=0.0, rotor_inertia=0.0))
    x = m.hover_state(1)
    x[0, m.ROTOR] = 0.0
    x[0, 10:13] = [0.7, 0.0, 0.0]
    x2 = m.step(x, np.zeros((1, 4)), 1e-3, m.env(1, saturate=False), nsteps=1000)
    np.testing.assert_allclose(quat_to_euler(x2[0, 6:10]), [0.7, 0.0, 0.0], atol=1e-12)


def test_env_views_share_one_buffer():
    env = Env(3, 4)
    env.wind_force = [1.0, 2.0, 3.0]
    env.ext_torque[1] = [0.0, 0.0, 5.0]
    assert env._e3[2, 0].tolist() == [1.0, 2.0, 3.0] and env._e3[1, 2, 2] == 5.0
    c = env.copy()
    c.wind_force[:] = 0
    assert env.wind_force[0, 0] == 1.0
    env.clear()
    assert not env._e3.any() and env.rotor_effectiveness.min() == 1.0


def test_octorotor_rhs_matches_seed_000_eqs_9_12_13():
    """Newton-Euler of the octorotor study, eq. (12) with the coaxial mixer and the
    gyroscopic term (9) of docs/studies/octorotor_it2fnn.md, written out independently of the
    kernel."""
    J_T = 2e-5
    v = load("octorotor", rotor_inertia=J_T)
    m = Model(v)
    rng = np.random.default_rng(12)
    phi, th, psi = 0.3, -0.2, 0.8
    x = m.hover_state(1)
    x[0, 6:10] = euler_to_quat([phi, th, psi])
    pqr = np.array([0.4, -0.7, 0.25])
    x[0, 10:13] = pqr
    Om = m.hover_speeds() * rng.uniform(0.8, 1.2, 8)
    x[0, m.ROTOR] = Om
    xd = m.rhs(0.0, x, Om[None, :], m.env(1, instant_motors=True))[0]
    b, d, l = v.rotors[0].k_f, v.rotors[0].k_m, 0.3
    W = Om**2
    U1 = b * W.sum()
    U2 = b * l * ((W[0] + W[1]) - (W[4] + W[5]))
    U3 = b * l * ((W[6] + W[7]) - (W[2] + W[3]))
    U4 = d * np.sum(W * np.array([1, -1, 1, -1, 1, -1, 1, -1]))
    c, s = np.cos, np.sin
    acc = np.array(
        [
            (s(psi) * s(phi) + c(psi) * s(th) * c(phi)) * U1 / v.mass,
            (-c(psi) * s(phi) + s(psi) * s(th) * c(phi)) * U1 / v.mass,
            c(th) * c(phi) * U1 / v.mass - v.g,
        ]
    )
    np.testing.assert_allclose(xd[3:6], acc, rtol=1e-12)
    Ix, Iy, Iz = np.diag(v.inertia)
    p, q, r = pqr
    gyro = J_T * np.array([q, -p, 0.0]) * np.sum(np.array([1, -1, 1, -1, 1, -1, 1, -1]) * Om)
    wdot = np.array(
        [
            (U2 - (Iz - Iy) * q * r + gyro[0]) / Ix,
            (U3 - (Ix - Iz) * r * p + gyro[1]) / Iy,
            (U4 - (Iy - Ix) * p * q) / Iz,
        ]
    )
    np.testing.assert_allclose(xd[10:13], wdot, rtol=1e-10)


def test_input_limits_and_names():
    m = Model(load("spherical_uav"))
    np.testing.assert_allclose(m.u_min, [298.455, 298.455, -np.pi / 4, -np.pi / 4])
    np.testing.assert_allclose(m.u_max, [1000.0, 1000.0, np.pi / 4, np.pi / 4])
    assert len(m.state_names) == m.nx == 17 and m.state_names[15:] == ["alpha1", "alpha2"]
    assert m.input_names == ["omega1_cmd", "omega2_cmd", "alpha1_cmd", "alpha2_cmd"]


# ------------------------------------------------------------------ reversible rotors ("as in the paper")
def _random_states(m, rng, n, signed):
    x = m.hover_state(n)
    x[:, 0:6] = rng.normal(0, 0.5, (n, 6))
    q = rng.normal(0, 1, (n, 4))
    x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 10:13] = rng.normal(0, 3.0, (n, 3))
    lo = -2500.0 if signed else 0.0
    x[:, m.ROTOR] = rng.uniform(lo, 2500.0, (n, m.n_rotors))
    u = rng.uniform(lo, 2500.0, (n, m.nu))
    return x, u


def test_reversible_switch_off_is_todays_model_and_on_matches_it_for_pushing_rotors():
    m = Model(load("crazyflie21"))
    rng = np.random.default_rng(2024)
    n = 40
    x, u = _random_states(m, rng, n, signed=True)
    env = m.env(n)
    env.wind_force = rng.normal(0, 0.01, (n, 3))
    env.wind_velocity = rng.normal(0, 1.0, (n, 3))
    off = m.env(n, reversible=False)
    off.wind_force = env.wind_force
    off.wind_velocity = env.wind_velocity
    assert off.flags == env.flags and not off.flags & 8
    np.testing.assert_array_equal(m.rhs(0.0, x, u, off), m.rhs(0.0, x, u, env))
    np.testing.assert_array_equal(
        m.step(x, u, 1e-3, off, nsteps=5), m.step(x, u, 1e-3, env, nsteps=5)
    )
    # off, a negative speed still pushes: level, at rest, vertical acceleration from k_f Ω²
    xl = m.hover_state(1)
    xl[0, m.ROTOR] = [-2000.0, 1500.0, -1000.0, 2200.0]
    ez = m.rhs(0.0, xl, m.hover_input(1), m.env(1, saturate=False))[0, 5]
    assert math.isclose(
        ez, 2.3e-8 * (2000.0**2 + 1500.0**2 + 1000.0**2 + 2200.0**2) / 0.030 - 9.81, rel_tol=1e-12
    )
    # on, with every speed >= 0, Ω|Ω| == Ω·Ω exactly: the same rhs bit for bit
    xp, up = _random_states(m, rng, n, signed=False)
    for kw in ({}, {"instant_motors": True}, {"saturate": False}):
        np.testing.assert_array_equal(
            m.rhs(0.0, xp, up, m.env(n, reversible=True, **kw)), m.rhs(0.0, xp, up, m.env(n, **kw))
        )


def test_reversible_rotors_pull_with_signed_thrust_and_torque():
    v = load("crazyflie21")
    m = Model(v)
    x = m.hover_state(1)
    w = np.array([-2000.0, 1500.0, -1000.0, 2200.0])
    x[0, m.ROTOR] = w
    env = m.env(1, saturate=False, reversible=True)
    assert env.flags & 8 and env.copy().reversible and "reversible=True" in repr(env)
    xd = m.rhs(0.0, x, m.hover_input(1), env)[0]
    # hand computation at rest and level: thrust k_f Ω|Ω| (negative speeds pull),
    # yaw torque Σ spin k_m Ω|Ω|, no roll/pitch coupling into z
    kf, km = v.rotors[0].k_f, v.rotors[0].k_m
    s = w * np.abs(w)
    assert math.isclose(xd[5], kf * s.sum() / v.mass - v.g, rel_tol=1e-12)
    tau_z = sum(r.spin * r.k_m * si for r, si in zip(v.rotors, s))
    # plus the reaction to the rotors' acceleration toward the hover command, s_i J_r dΩ_i/dt
    dw = (m.hover_input(1)[0] - w) / v.rotors[0].tau_m
    np.testing.assert_allclose(xd[m.ROTOR], dw, rtol=1e-12)
    tau_z += sum(r.spin * r.inertia * di for r, di in zip(v.rotors, dw))
    assert math.isclose(xd[12], tau_z / v.inertia[2, 2], rel_tol=1e-12)
    tau_x = sum(r.position[1] * r.k_f * si for r, si in zip(v.rotors, s))
    assert math.isclose(xd[10], tau_x / v.inertia[0, 0], rel_tol=1e-12, abs_tol=1e-9)
    assert km > 0 and kf > 0
    # a single negative speed gives negative thrust
    x1 = m.hover_state(1)
    x1[0, m.ROTOR] = [-1000.0, 0.0, 0.0, 0.0]
    assert math.isclose(
        m.rhs(0.0, x1, m.hover_input(1), env)[0, 5], -kf * 1000.0**2 / v.mass - v.g, rel_tol=1e-12
    )
    # saturating, the speed limits become [-omega_max, omega_max] (a command of -3000 clips to
    # -2500); without the switch they stay [omega_min, omega_max]
    u = np.full((1, 4), -3000.0)
    on = m.step(x, u, 1e-3, m.env(1, instant_motors=True, reversible=True))
    off = m.step(x, u, 1e-3, m.env(1, instant_motors=True))
    np.testing.assert_array_equal(on[0, m.ROTOR], -2500.0)
    np.testing.assert_array_equal(off[0, m.ROTOR], v.rotors[0].omega_min)


def test_roll_pitch_are_the_first_two_euler_angles_bit_for_bit():
    from workbench.dynamics import quat_to_roll_pitch

    rng = np.random.default_rng(11)
    q = rng.standard_normal((200, 7, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[0, 0] = euler_to_quat([0.3, np.pi / 2, -1.0])  # at the pitch singularity
    e = quat_to_euler(q)
    phi, theta = quat_to_roll_pitch(q)
    np.testing.assert_array_equal(phi, e[..., 0])
    np.testing.assert_array_equal(theta, e[..., 1])
    with pytest.raises(ModelError, match="shape"):
        quat_to_roll_pitch(np.ones((3, 3)))


def test_advance_holds_the_input_over_its_steps_vehicle_by_vehicle():
    # the simulator's unchecked step: seven steps in one call are seven calls of one step,
    # and each vehicle of the batch ends where it ends flown alone through Model.step
    m = Model(load("crazyflie21"))
    rng = np.random.default_rng(4)
    x = np.repeat(m.hover_state(1), 37, axis=0)
    x[:, 3:6] += rng.normal(0, 0.5, (37, 3))
    x[:, 10:13] += rng.normal(0, 2.0, (37, 3))
    u = m.hover_input(37) * rng.uniform(0.9, 1.1, (37, m.nu))
    env = m.env(37, saturate=True)
    seven = m.advance(x, u, 1e-3, env, 7)
    one = x
    for _ in range(7):
        one = m.advance(one, u, 1e-3, env, 1)
    np.testing.assert_array_equal(seven, one)
    alone = m.env(1, saturate=True)
    for i in (0, 17, 36):
        np.testing.assert_array_equal(seven[i], m.step(x[i], u[i], 1e-3, alone, nsteps=7))
    assert not np.array_equal(seven, m.advance(x, u, 1e-3, env, 6))
