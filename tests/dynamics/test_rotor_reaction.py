"""The body's reaction to rotor acceleration, checked against an independent rigid body + rotors
model written here in total angular momentum form and integrated by scipy's DOP853.

The reference never writes the reaction torque: it integrates the total angular momentum
``H = J w + sum_i J_r Omega_i a_i`` (rotor i spins about ``a_i = -s_i z_B``) with
``dH/dt = tau_aero - k_r w - w x H`` and recovers ``w = J^-1 (H - sum_i J_r Omega_i a_i)``. The
``s_i J_r dOmega_i/dt`` torque of the workbench model and its gyroscopic ``-w x h`` term both
follow from that, so agreement checks both, independently.
"""

import numpy as np
from scipy.integrate import solve_ivp

from workbench.dynamics import Model
from workbench.vehicles import load


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _reference(v, x0, u, t_end, J_r):
    """Independent model: position, velocity, R (row-major), H_B, rotor speeds."""
    m, g = v.mass, v.g
    J = np.array(v.inertia, dtype=float)
    Jinv = np.linalg.inv(J)
    kr = np.array(v.k_r, dtype=float)
    c = np.array(v.drag, dtype=float)
    pos = np.array([r.position for r in v.rotors])
    spin = np.array([r.spin for r in v.rotors], dtype=float)
    kf = np.array([r.k_f for r in v.rotors])
    km = np.array([r.k_m for r in v.rotors])
    tau = np.array([r.tau_m for r in v.rotors])
    axis = -spin[:, None] * np.array([0.0, 0.0, 1.0])  # rotor spin axes in B

    def body_rate(H, Om):
        return Jinv @ (H - J_r * (Om[:, None] * axis).sum(axis=0))

    def f(t, s):
        vel, R, H, Om = s[3:6], s[6:15].reshape(3, 3), s[15:18], s[18:]
        w = body_rate(H, Om)
        F = kf * Om**2
        thrust = np.array([0.0, 0.0, F.sum()])
        thrust -= c * (R.T @ vel)
        tau_aero = np.cross(pos, F[:, None] * np.array([0.0, 0.0, 1.0])).sum(axis=0)
        tau_aero += np.array([0.0, 0.0, (spin * km * Om**2).sum()])
        dH = tau_aero - kr * w - np.cross(w, H)
        return np.concatenate(
            [vel, R @ thrust / m - [0, 0, g], (R @ _skew(w)).ravel(), dH, (u - Om) / tau]
        )

    w0, Om0 = x0[10:13], x0[13:]
    H0 = J @ w0 + J_r * (Om0[:, None] * axis).sum(axis=0)
    s0 = np.concatenate([x0[0:6], np.eye(3).ravel(), H0, Om0])
    sol = solve_ivp(f, (0.0, t_end), s0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success

    def rates(t):
        s = sol.sol(t)
        return body_rate(s[15:18], s[18:])

    return rates


def _yaw_step(v):
    """5 % yaw step from hover: rotors 1, 3 (+z reaction) up 5 %, 2, 4 down 5 %."""
    model = Model(v)
    x0 = model.hover_state(1)[0]
    u = model.hover_input(1)[0] * (1.0 + 0.05 * np.array([r.spin for r in v.rotors]))
    return model, x0, u


def _simulate(model, x0, u, t_end, dt, **flags):
    n = round(t_end / dt)
    x = model.step(x0, u, dt, model.env(1, **flags), nsteps=n)
    return x[10:13]


def test_crazyflie_yaw_step_reaction_shifts_yaw_rate_by_0_43():
    v = load("crazyflie21")
    J_r = v.rotors[0].inertia
    model, x0, u = _yaw_step(v)
    t_end = 0.05  # 10 motor time constants: the rotor speeds have settled
    with_ref = _reference(v, x0, u, t_end, J_r)(t_end)
    without_ref = _reference(v, x0, u, t_end, 0.0)(t_end)
    shift = with_ref[2] - without_ref[2]
    # momentum exchange J_r sum_i s_i dOmega_i / Izz, decayed by the yaw drag over t_end
    d_omega = u - x0[13:]
    spin = np.array([r.spin for r in v.rotors])
    Izz, krz = v.inertia[2][2], v.k_r[2]
    exchange = J_r * float(spin @ d_omega) / Izz
    assert abs(exchange - 0.4330) < 5e-4
    # the reference's yaw-rate shift is the exchange up to the drag decay (about 2 % here)
    assert 0.42 < shift < 0.435
    assert abs(shift - exchange * np.exp(-krz / Izz * t_end)) < 0.01 * exchange
    # the workbench model with the reaction on agrees with the reference; off, with J_r = 0
    on = _simulate(model, x0, u, t_end, 1e-4)
    off = _simulate(model, x0, u, t_end, 1e-4, rotor_accel=False)
    np.testing.assert_allclose(on, with_ref, atol=1e-7)
    np.testing.assert_allclose(off, without_ref, atol=1e-7)
    assert abs((on[2] - off[2]) - shift) < 1e-6


def test_reaction_and_gyroscopic_terms_match_reference_in_a_tumble():
    """Unequal rotor commands and a tilted, rolling start: all three rates, over 0.2 s."""
    v = load("crazyflie21")
    J_r = v.rotors[0].inertia
    model = Model(v)
    x0 = model.hover_state(1)[0]
    x0[10:13] = [3.0, -2.0, 5.0]
    x0[13:] *= [0.9, 1.1, 1.0, 0.95]
    u = model.hover_input(1)[0] * [1.08, 0.93, 0.97, 1.04]
    t_end = 0.2
    ref = _reference(v, x0, u, t_end, J_r)
    # the reference's attitude stays in R; compare rates at several times
    for t in (0.01, 0.05, 0.2):
        got = _simulate(model, x0, u, t, 1e-4)
        np.testing.assert_allclose(got, ref(t), atol=2e-7)


def test_reaction_is_zero_with_instant_motors_and_without_rotor_inertia():
    v = load("crazyflie21")
    model, x0, u = _yaw_step(v)
    x0 = x0[None, :]
    # instantaneous motors: no finite dOmega/dt, the flag changes nothing
    a = model.rhs(0.0, x0, u, model.env(1, instant_motors=True))
    b = model.rhs(0.0, x0, u, model.env(1, instant_motors=True, rotor_accel=False))
    np.testing.assert_array_equal(a, b)
    # lagged motors: the flag adds exactly sum_i s_i J_r dOmega_i/dt / Izz to dr/dt
    on = model.rhs(0.0, x0, u, model.env(1))[0]
    off = model.rhs(0.0, x0, u, model.env(1, rotor_accel=False))[0]
    spin = np.array([r.spin for r in v.rotors])
    expected = v.rotors[0].inertia * float(spin @ on[13:17]) / v.inertia[2][2]
    np.testing.assert_allclose(on[12] - off[12], expected, rtol=1e-12)
    np.testing.assert_array_equal(on[10:12], off[10:12])
    # the Bebop 2 preset has no rotor inertia: nothing changes
    bb = Model(load("bebop2"))
    xb = bb.hover_state(1)
    ub = bb.hover_input(1) * 1.05
    np.testing.assert_array_equal(
        bb.rhs(0.0, xb, ub, bb.env(1)), bb.rhs(0.0, xb, ub, bb.env(1, rotor_accel=False))
    )
