"""NIMC of the Bebop 2 SIL study (docs/studies/bebop2_sil.md): the paper's numbers and closed forms."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from workbench.controllers.nimc import (
    RETUNED,
    TABLE_III,
    TABLE_IV,
    NIMCController,
    attitude_spectral_radius,
    constraint_check,
    nested_law,
    pd_law,
    vertical_check,
)
from workbench.dynamics import Model, euler_to_quat
from workbench.errors import SpecError
from workbench.vehicles import load

M, G = 0.5, 9.81


@pytest.fixture(scope="module")
def bebop():
    return load("bebop2")


# ------------------------------------------------------------------ sampled attitude loop

# (μ, β, ρ without delay, ρ with a one-sample delay), the study's table
SPECTRAL = [
    (0.09, -14.8134, 0.947, 1.050),  # Table III φ
    (0.26, -16.1561, 0.981, 0.981),  # Table III θ
    (0.05, -14.3431, 0.996, 1.173),  # Table III ψ
    (0.04, -14.3431, 1.038, 1.236),  # released ψ
    (0.0544, -1.7514, 0.926, 0.928),  # released retuned φ
    (0.0543, -1.7513, 0.926, 0.928),  # released retuned θ
    (0.44, -14.3431, 0.989, 0.989),  # released retuned ψ
]


@pytest.mark.parametrize("mu, beta, rho, rho_d", SPECTRAL)
def test_spectral_radii_of_the_study(mu, beta, rho, rho_d):
    assert round(attitude_spectral_radius(mu, beta), 3) == rho
    assert round(attitude_spectral_radius(mu, beta, delay=True), 3) == rho_d


def _rho_by_python_control(mu, beta, delay):
    """Independent: python-control's ZOH discretisation and feedback interconnection."""
    tm, ts = 0.0125, 0.005
    plant = control.ss(
        [[0, 1, 0], [0, 0, 1], [0, 0, -1 / tm]], [[0], [0], [1 / tm]], np.eye(3)[:2], [[0], [0]]
    )
    pd = control.c2d(plant, ts, "zoh")
    if delay:  # a one-sample delay on the input
        pd = control.series(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], ts), pd)
    kp, kd = -beta / mu**2, (1.0 - beta) / mu
    cl = control.feedback(pd, control.ss([], [], [], [[kp, kd]], ts))
    return float(np.max(np.abs(control.poles(cl))))


@pytest.mark.parametrize("mu, beta, rho, rho_d", SPECTRAL[:3])
def test_spectral_radius_matches_transfer_function_poles(mu, beta, rho, rho_d):
    for delay in (False, True):
        assert attitude_spectral_radius(mu, beta, delay=delay) == pytest.approx(
            _rho_by_python_control(mu, beta, delay), abs=1e-6
        )


# ------------------------------------------------------------------ (13)


def test_constraint_check_numbers():
    a, b, c = constraint_check(TABLE_IV["U"], TABLE_IV["eps_c_deg"], M, G, 18.6)
    assert a.verdict and a.lhs == 4.667 and a.rhs == 9.81
    assert b.verdict and round(b.lhs, 5) == 2.78952 and round(b.rhs, 5) == 2.79245
    assert c.verdict and round(c.lhs, 2) == 7.29 and c.rhs == 18.6
    assert "7.287 N" in c.explanation and "17.99°" in b.explanation


def test_constraint_check_fails_when_the_bounds_are_too_wide():
    a, b, c = constraint_check((3.0, 3.0, 10.0), 18.0, M, G, 5.0)
    assert not a.verdict and not b.verdict and not c.verdict


# ------------------------------------------------------------------ laws


def test_nested_saturation_reduces_to_the_pd_unsaturated():
    rng = np.random.default_rng(0)
    e = rng.uniform(-1e-3, 1e-3, 50)
    ed = rng.uniform(-1e-3, 1e-3, 50)
    for mu, beta in zip(TABLE_III["mu"][:3], TABLE_III["beta"][:3]):
        np.testing.assert_allclose(
            nested_law(e, ed, mu, beta, 4.667, M), pd_law(e, ed, mu, beta, M), rtol=1e-12
        )


def test_nested_saturation_is_bounded_by_m_U():
    e = np.linspace(-50, 50, 101)
    u = nested_law(e[:, None], e[None, :], 1.0, -27.2277, 4.667, M)
    assert np.max(np.abs(u)) <= M * 4.667 + 1e-12
    # (12): the thrust never has to be negative: u_z + m g ≥ m (g − U_z) = 2.57 N
    assert np.min(u) + M * G == pytest.approx(M * (G - 4.667))


def test_pd_poles_are_minus_one_over_mu_and_beta_over_mu():
    # ë + (α/μ) ė − (β/μ²) e = 0 has the roots −1/μ and β/μ
    for mu, beta in zip(TABLE_III["mu"], TABLE_III["beta"]):
        roots = np.sort(np.roots([1.0, (1 - beta) / mu, -beta / mu**2]).real)
        np.testing.assert_allclose(roots, np.sort([-1 / mu, beta / mu]), rtol=1e-9)


# ------------------------------------------------------------------ 1-D vertical check

# ż₀, (9): min u_z, max |z|; (14): min u_z, max |z| — the study's table
VERTICAL = [
    (0.3, -4.2, 0.009, -1.3, 0.021),
    (0.6, -8.5, 0.046, -1.5, 0.071),
    (1.0, -2818.0, 123.0, -1.7, 0.176),
]


@pytest.mark.parametrize("zd0, pd_u, pd_z, ns_u, ns_z", VERTICAL)
def test_vertical_check_reproduces_the_table(zd0, pd_u, pd_z, ns_u, ns_z):
    pd = vertical_check("pd", zd0)
    ns = vertical_check("nested", zd0)
    assert pd.min_u_z == pytest.approx(pd_u, rel=0.1)
    assert pd.max_abs_z == pytest.approx(pd_z, rel=0.1)
    assert ns.min_u_z == pytest.approx(ns_u, rel=0.1)
    assert ns.max_abs_z == pytest.approx(ns_z, rel=0.1)
    assert pd.runaway == (zd0 == 1.0)
    assert not ns.runaway and ns.max_abs_z < 0.2


def test_vertical_check_first_sample_is_the_closed_form():
    # at t = 0, e = 0 and ė = −ż₀: u_z = −m α_z/μ_z ż₀ (k_d,z = 14.1 N/(m/s))
    r = vertical_check("pd", 0.3)
    assert r.u_z[0] == pytest.approx(-M * 28.2277 * 0.3)


# ------------------------------------------------------------------ the controller


def test_hover_gives_the_hover_speed(bebop):
    c = NIMCController(bebop)
    c.reset(3)
    x = Model(bebop).hover_state(3)
    x[:, 2] = 1.0
    u = c.update(0.0, x, np.tile([0.0, 0.0, 1.0], (3, 1)))
    np.testing.assert_allclose(u, math.sqrt(M * G / (4 * 8.54858e-6)), rtol=1e-9)
    assert round(float(u[0, 0]), 1) == 378.7


def test_inversion_drops_the_sign_below_minus_m_g(bebop):
    c = NIMCController(bebop)
    c.reset(1)
    x = Model(bebop).hover_state(1)
    x[:, 5] = 1.0  # 1 m/s up at the set point: u_z = −14.1 N < −2 m g
    c.update(0.0, x, np.zeros((1, 3)))
    uz = float(c.last_uz[0])
    assert uz < -2 * M * G
    assert c.last_wrench[0, 0] == pytest.approx(min(abs(uz + M * G), 18.6))
    assert c.last_wrench[0, 0] > M * G  # the thrust pushes up while the loop wants down


def test_position_loop_every_second_attitude_sample_and_every_call_at_rate(bebop):
    x = Model(bebop).hover_state(1)
    c = NIMCController(bebop)
    c.reset(1)
    for k in range(6):
        c.update(k * 0.005, x, None)
    assert len(c.record()["t_pos"]) == 3 and len(c.record()["t_att"]) == 6
    f = c.at_rate(1000.0)
    assert f.rate_hz == 1000.0 and f.position_every == 1 and c.position_every == 2
    f.reset(1)
    for k in range(6):
        f.update(k * 0.001, x, None)
    assert len(c.record()["t_pos"]) == 6  # the copy shares the probe


def test_algorithm1_keeps_the_torques_naive_does_not(bebop):
    x = Model(bebop).hover_state(1)
    x[:, 6:10] = euler_to_quat([[0.1, 0.0, 0.0]])  # a rotor below 0, spread < Ω_max²
    out = {}
    for clip in ("naive", "compensate"):
        c = NIMCController(bebop, clipping=clip)
        c.reset(1)
        u = c.update(0.0, x, np.zeros((1, 3)))
        got = (u**2) @ c.mixer.M.T
        out[clip] = (got[0], c.last_wrench[0].copy())
    got, want = out["compensate"]
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-9, atol=1e-15)
    assert got[0] > want[0]  # only the thrust changes (it rises by 4 b_f · shift)
    got_n, want_n = out["naive"]
    assert np.max(np.abs(got_n[1:] - want_n[1:])) > 1e-4


def test_one_row_of_gains_per_vehicle_is_the_same_as_separate_controllers(bebop):
    x = Model(bebop).hover_state(2)
    x[:, 6:10] = euler_to_quat([[0.1, 0.05, 0.0], [0.1, 0.05, 0.0]])
    x[:, 3:6] = [0.2, -0.1, 0.3]
    mu = np.array([TABLE_III["mu"], (1.0, 1.0, 1.0) + RETUNED["mu"]])
    beta = np.array([TABLE_III["beta"], TABLE_III["beta"][:3] + RETUNED["beta"]])
    both = NIMCController(bebop, mu, beta, law="nested")
    both.reset(2)
    ub = both.update(0.0, x, np.tile([0.0, 0.0, 1.0], (2, 1)))
    for i in range(2):
        one = NIMCController(bebop, mu[i], beta[i], law="nested")
        one.reset(1)
        np.testing.assert_allclose(
            one.update(0.0, x[i : i + 1], np.array([[0.0, 0.0, 1.0]]))[0], ub[i], rtol=1e-12
        )


def test_bad_inputs_are_named(bebop):
    with pytest.raises(SpecError, match="law"):
        NIMCController(bebop, law="pid")
    with pytest.raises(SpecError, match="mu/beta"):
        NIMCController(bebop, mu=(1, 1, 1, 1, 1, -1))
    with pytest.raises(SpecError, match="law"):
        vertical_check("lqr", 0.3)


def test_compiled_attitude_law_equals_the_numpy_reference(bebop):
    from workbench.controllers.nimc import _attitude_kernel, attitude_torques

    rng = np.random.default_rng(3)
    n = 40
    x = Model(bebop).hover_state(n)
    x[:, 6:10] = euler_to_quat(rng.uniform(-0.6, 0.6, (n, 3)) * [1, 1, 5])
    x[:, 10:13] = rng.normal(0, 2, (n, 3))
    ang = rng.uniform(-0.5, 0.5, (n, 3)) * [1, 1, 6]
    mu = np.tile(TABLE_III["mu"], (n, 1)) * rng.uniform(0.5, 2, (n, 6))
    beta = np.tile(TABLE_III["beta"], (n, 1)) * rng.uniform(0.5, 2, (n, 6))
    J = np.array([0.00389, 0.00389, 0.0078])
    tau, e2 = np.zeros((n, 3)), np.zeros(n)
    _attitude_kernel(x, ang, mu, beta, J, tau, e2)
    ref_tau, ref_e2 = attitude_torques(x, ang, mu, beta, J)
    np.testing.assert_allclose(tau, ref_tau, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(e2, ref_e2, rtol=1e-10)


def test_vertical_check_matches_an_accurate_ode_solve():
    """Independent: scipy's adaptive solver between the 100 Hz samples (ZOH)."""
    from scipy.integrate import solve_ivp

    tau_m, cap = 0.0125, 18.6
    s = np.array([0.0, 0.6, M * G])
    zmax = 0.0
    for _ in range(300):  # 3 s at 100 Hz
        uz = float(nested_law(-s[0], -s[1], 1.0, -27.2277, 4.667, M))
        ut = min(abs(uz + M * G), cap)
        sol = solve_ivp(
            lambda t, x, u=ut: [x[1], x[2] / M - G, (u - x[2]) / tau_m],
            (0.0, 0.01),
            s,
            rtol=1e-10,
            atol=1e-12,
            dense_output=True,
        )
        zmax = max(zmax, float(np.max(np.abs(sol.sol(np.linspace(0, 0.01, 11))[0]))))
        s = sol.y[:, -1]
    r = vertical_check("nested", 0.6)
    assert r.max_abs_z == pytest.approx(zmax, rel=1e-4)
