"""The reduced rotor-failure model (Lanzon et al.; docs/studies/crazyflie_wind_and_rotor_failure.md,
rotor-failure model) against the published numbers, the simulator's numerical Jacobian and the
simulator's own right-hand side."""

import control as ct
import numpy as np
import pytest

from workbench.dynamics import Env, Model, euler_to_quat
from workbench.errors import InfeasibleTrim, ModelError
from workbench.linearize import check_minimal, linearize, pbh_check, rotor_failure_model
from workbench.linearize._frames import body_rates_from_quat_rate, euler_rates
from workbench.vehicles import load

# The printed A_r and B_r of the Crazyflie study (rotor 4 lost) are reproduced, to every
# printed digit, by k_r = 1.09727e-5 N m s; the quoted "k_r = 1.0973e-5" is this value
# rounded: with 1.0973e-5 exactly, r̄ would be 90.956, not the printed 90.959, and 1.09726e-5
# already gives 92.868 for the printed 92.867 (docs/studies/crazyflie_wind_and_rotor_failure.md,
# findings of the workbench).
K_R_NOTES = 1.09727e-5
A_NOTES = np.array(
    [
        [0, 90.959, 1, 0, 0],
        [-90.959, 0, 0, 1, 0],
        [0, 0, -0.76732, -92.867, 0],
        [0, 0, 92.867, -0.76732, 0],
        [0, 0, 0, 0, -0.37968],
    ]
)
B4_NOTES = np.array(
    [[0, 0, 0], [0, 0, 0], [1608.39, 0, -474269.3], [0, 69930.07, 0], [0, 0, 34602.08]]
)


def paper_model(failed):
    cf = load("crazyflie21", k_r=[K_R_NOTES] * 3)
    return rotor_failure_model(cf, failed, ignore_limits=True, rotor_gyro=False)


def test_published_numbers_rotor_4():
    rf = paper_model(4)
    assert rf.sigma == 1 and rf.opposite_rotor == 2 and rf.pair == (1, 3)
    assert list(rf.sys.input_labels) == ["du_f", "dtau_q", "dtau_r"]
    assert list(rf.sys.state_labels) == ["phi", "theta", "p", "q", "dr"]
    assert list(rf.sys.output_labels) == ["phi", "theta", "dr"]
    # B_r is printed to 6-7 digits: every printed digit (half a unit in the last one, which
    # is 1.0e-6 relative for 1608.39 and below it for the others)
    nz = B4_NOTES != 0
    half_ulp = 0.5 * np.array([1e-2, 1e-1, 1e-2, 1e-2])
    assert np.all(np.abs(rf.B[nz] - B4_NOTES[nz]) <= half_ulp)
    np.testing.assert_allclose(rf.B[nz], B4_NOTES[nz], rtol=1.01e-6)
    assert np.all(rf.B[~nz] == 0)
    # A_r is printed to 5 significant digits: agree to half a unit in the last digit
    nz = A_NOTES != 0
    last_digit = np.array([1e-3, 0, 1e-3, 0, 1e-5, 1e-3, 1e-3, 1e-5, 1e-5])  # row-major nonzeros
    got = rf.A[nz]
    assert np.all(np.abs(got - A_NOTES[nz]) <= 0.5 * last_digit + 1e-12)
    assert np.all(rf.A[~nz] == 0)
    np.testing.assert_array_equal(rf.C, [[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 1]])
    assert np.all(rf.sys.D == 0)
    assert rf.r_bar == pytest.approx(0.030 * 9.81 * (7.8e-11 / 2.3e-8) / K_R_NOTES, rel=1e-14)


def test_rotor_2_flips_row_3_of_B():
    rf2, rf4 = paper_model(2), paper_model(4)
    assert rf2.sigma == -1 and rf2.opposite_rotor == 4
    np.testing.assert_array_equal(rf2.A, rf4.A)
    np.testing.assert_allclose(rf2.B[2], -rf4.B[2], rtol=1e-14)
    np.testing.assert_allclose(np.delete(rf2.B, 2, 0), np.delete(rf4.B, 2, 0), rtol=1e-14)


def test_published_poles():
    # the published poles: ±90.96 j, −0.767 ± 92.87 j, −0.380
    p = np.sort_complex(np.linalg.eigvals(paper_model(4).A))
    expected = np.sort_complex(
        np.array([90.959j, -90.959j, -0.76732 + 92.867j, -0.76732 - 92.867j, -0.37968])
    )
    np.testing.assert_allclose(p, expected, atol=1e-3)


def test_closed_form_force_maps():
    # F_o = (d u_f − τ_r)/(2d), F_1,3 = (u_f − F_o)/2 ∓ τ_q/(2L)   (rotor 4 lost, o = 2)
    rf = paper_model(4)
    d, L = 7.8e-11 / 2.3e-8, 0.046
    rng = np.random.default_rng(1)
    u = rf.u_bar + rng.normal(size=(20, 3)) * [0.05, 1e-3, 1e-4]
    F = rf.forces_from_input(u)
    Fo = (d * u[:, 0] - u[:, 2]) / (2 * d)
    np.testing.assert_allclose(F[:, 1], Fo, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(
        F[:, 0], (u[:, 0] - Fo) / 2 - u[:, 1] / (2 * L), rtol=1e-10, atol=1e-15
    )
    np.testing.assert_allclose(
        F[:, 2], (u[:, 0] - Fo) / 2 + u[:, 1] / (2 * L), rtol=1e-10, atol=1e-15
    )
    assert np.all(F[:, 3] == 0)
    np.testing.assert_allclose(rf.input_from_forces(F), u, rtol=1e-12, atol=1e-16)
    # dependent roll torque τ_p = σ[(L/2) u_f − (L/(2d)) τ_r] = L F_2
    tau = rf.T_u @ (u - rf.u_bar).T + rf.trim.wrench[1:, None]
    np.testing.assert_allclose(tau[0], L * Fo, rtol=1e-10, atol=1e-16)
    # speeds round trip where the forces are positive
    Fp = np.abs(F)
    np.testing.assert_allclose(rf.forces_from_speeds(rf.speeds_from_forces(Fp)), Fp, rtol=1e-12)
    np.testing.assert_allclose(rf.speeds_bar, [2529.3924, 0, 2529.3924, 0], atol=1e-4)


@pytest.mark.parametrize("name", ["crazyflie21", "bebop2"])
@pytest.mark.parametrize("failed", [1, 2, 3, 4])
@pytest.mark.parametrize("gyro", [False, True])
def test_analytic_equals_numerical_jacobian(name, failed, gyro):
    v = load(name)
    rf = rotor_failure_model(v, failed, ignore_limits=True, rotor_gyro=gyro)
    num = linearize(v, rf.trim, inputs="failure", failure_model=rf, rotor_gyro=gyro)
    for a, b in ((rf.A, num.A), (rf.B, num.B)):
        # 1e-5 relative per entry; entries that are zero analytically to 1e-9 of the largest
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-9 * np.abs(a).max())
    # the gyroscopic coupling is really there for the Crazyflie (J_r = 3.5e-8): ~13 % of
    # (Ixx − Izz) r̄ (docs/studies/crazyflie_wind_and_rotor_failure.md, linearisation)
    if name == "crazyflie21" and gyro:
        paper = rotor_failure_model(v, failed, ignore_limits=True, rotor_gyro=False)
        ratio = abs(rf.A[2, 3] - paper.A[2, 3]) / abs(paper.A[2, 3])
        assert 0.12 < ratio < 0.15


def test_numerical_jacobian_in_rotor_thrusts():
    # an independent input set: the remaining rotors' thrusts (N); B_thrust = B_r G
    v = load("bebop2")
    rf = rotor_failure_model(v, 3)
    num = linearize(v, rf.trim, inputs="thrusts")
    assert list(num.input_labels) == ["F1", "F2", "F4"]
    np.testing.assert_allclose(num.B, rf.B @ rf.G, rtol=1e-6, atol=1e-8 * np.abs(rf.B @ rf.G).max())


@pytest.mark.parametrize("failed", [1, 2, 3, 4])
def test_pair_moment_sign_from_the_numerical_jacobian(failed):
    """τ_c = L (F_b − F_a) for rotor 2 or 4 lost (pair (1, 3), τ_c = τ_q) and L (F_a − F_b) for
    rotor 1 or 3 lost (pair (2, 4), τ_c = τ_p), as the docstring of ``pair`` says: the moment
    per newton of each pair rotor, from the simulator's finite-difference Jacobian in the
    thrusts, projected on ``control_axis``, and the model's own map G."""
    v = load("crazyflie21")
    rf = rotor_failure_model(v, failed, ignore_limits=True)
    num = linearize(v, rf.trim, inputs="thrusts")
    moment = rf.inertia @ num.B[2:5]  # body moment per newton of each remaining rotor
    labels = list(num.input_labels)
    a, b = rf.pair
    tc_a = float(rf.control_axis @ moment[:, labels.index(f"F{a}")])
    tc_b = float(rf.control_axis @ moment[:, labels.index(f"F{b}")])
    sign = 1.0 if failed in (2, 4) else -1.0  # τ_c = sign · L (F_b − F_a)
    L = 0.046
    np.testing.assert_allclose([tc_a, tc_b], [-sign * L, sign * L], rtol=1e-6)
    rem = [i + 1 for i in range(4) if i != failed - 1]
    np.testing.assert_allclose(
        rf.G[1, [rem.index(a), rem.index(b)]], [-sign * L, sign * L], rtol=1e-12
    )
    assert rf.pair == ((1, 3) if failed in (2, 4) else (2, 4))


def test_bebop_model_is_feasible_and_crazyflie_is_not():
    rf = rotor_failure_model("bebop2", 1)
    assert rf.feasibility.verdict and not rf.limits_ignored
    with pytest.raises(InfeasibleTrim, match="2529 rad/s"):
        rotor_failure_model("crazyflie21", 4)
    assert paper_model(4).limits_ignored
    assert paper_model(4).to_dict()["feasibility"]["violating"] == [1, 3]


@pytest.mark.parametrize("name,failed", [("crazyflie21", 4), ("crazyflie21", 2), ("bebop2", 1)])
def test_controllable_and_observable(name, failed):
    v = load(name, k_r=[K_R_NOTES] * 3) if name == "crazyflie21" else load(name)
    rf = rotor_failure_model(v, failed, ignore_limits=True)
    rec = check_minimal(rf.sys)
    assert rec["ctrb_rank"] == 5 and rec["obsv_rank"] == 5
    assert min(rec["ctrb_margin"]) > 1e-6 and min(rec["obsv_margin"]) > 1e-6
    # independent Kalman ranks of the scaled plant with python-control
    Gs = rf.scaled()
    assert np.linalg.matrix_rank(ct.ctrb(Gs.A, Gs.B)) == 5
    assert np.linalg.matrix_rank(ct.obsv(Gs.A, Gs.C)) == 5


def test_uncontrollable_user_model_is_named():
    rf = paper_model(4)
    B = rf.B.copy()
    B[4] = 0.0  # τ_r no longer reaches r: the yaw mode −k_r/Izz is uncontrollable
    bad = ct.ss(rf.A, B, rf.C, 0)
    with pytest.raises(ModelError, match=r"mode λ = -0\.3796\d+ is uncontrollable"):
        check_minimal(bad)
    C = rf.C.copy()
    C[2] = 0.0  # r not measured
    with pytest.raises(ModelError, match=r"mode λ = -0\.3796\d+ is unobservable"):
        check_minimal(ct.ss(rf.A, rf.B, C, 0))
    rec = pbh_check(rf.A, B, rf.C)
    assert len(rec["uncontrollable"]) == 1 and rec["ctrb_rank"] == 4


def test_scaling():
    rf = paper_model(4)
    m, g, L, d = 0.030, 9.81, 0.046, 7.8e-11 / 2.3e-8
    np.testing.assert_allclose(rf.scaling.u, [m * g, m * g * L, m * g * d], rtol=1e-14)
    Gs = rf.scaled()
    np.testing.assert_allclose(Gs.B, rf.B @ np.diag(rf.scaling.u), rtol=1e-14)
    user = rotor_failure_model(
        load("crazyflie21", k_r=[K_R_NOTES] * 3),
        4,
        ignore_limits=True,
        scaling={"u": [1, 2, 3], "y": [0.1, 0.1, 10]},
    )
    np.testing.assert_allclose(user.scaled().C, np.diag([10, 10, 0.1]) @ rf.C)
    with pytest.raises(ModelError, match="scaling"):
        rotor_failure_model("bebop2", 1, scaling={"u": [1, -1, 1]})


# ---------------------------------------------------------------- the linearising laws


def _sim_reduced_derivative(rf, x5, u_abs, gyro=False):
    """Reduced state derivative from the simulator's rhs at reduced state x5 and inputs u."""
    v = rf.vehicle
    m = Model(v)
    n = len(x5)
    X = np.zeros((n, m.nx))
    X[:, 6:10] = euler_to_quat(np.column_stack([x5[:, 0], x5[:, 1], np.zeros(n)]))
    X[:, 10:13] = np.column_stack([x5[:, 2], x5[:, 3], x5[:, 4] + rf.r_bar])
    env = Env(n, m.n_rotors, instant_motors=True, saturate=False, rotor_gyro=gyro)
    env.rotor_effectiveness = np.broadcast_to(rf.trim.rotor_effectiveness, (n, 4))
    U = rf.speeds_from_input(u_abs)
    Xd = m.rhs(0.0, X, U, env)
    w = body_rates_from_quat_rate(X[:, 6:10], Xd[:, 6:10])
    er = euler_rates(np.column_stack([x5[:, 0], x5[:, 1], np.zeros(n)]), w)
    return np.column_stack([er[:, :2], Xd[:, 10:13]])


def _samples(rf, law, n=400, seed=7):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(n, 5)) * [0.3, 0.3, 3.0, 3.0, 10.0]
    v = rng.normal(size=(n, 3)) * rf.scaling.u * [0.05, 0.5, 0.05]
    u = rf.u_bar + rf.law(x, v, law)
    ok = np.all(rf.forces_from_input(u)[:, list(np.array(rf.remaining) - 1)] > 0, axis=1)
    return x[ok], v[ok], u[ok]


@pytest.mark.parametrize("name,failed", [("bebop2", 1), ("bebop2", 2), ("crazyflie21", 4)])
def test_rates_only_law_makes_rate_rows_linear(name, failed):
    v = load(name)
    rf = rotor_failure_model(v, failed, ignore_limits=True, rotor_gyro=False)
    x, vv, u = _samples(rf, "rates")
    assert len(x) > 50
    xd = _sim_reduced_derivative(rf, x, u)
    lin = x @ rf.A.T + vv @ rf.B.T
    scale = np.abs(lin[:, 2:]).max()
    assert np.abs(xd[:, 2:] - lin[:, 2:]).max() < 1e-9 * scale
    # the kinematic rows keep their O(|x|²) residual (no law can cancel it)
    assert np.abs(xd[:, :2] - lin[:, :2]).max() > 1e-3
    np.testing.assert_array_equal(rf.beta(x), np.broadcast_to(np.eye(3), (len(x), 3, 3)))


@pytest.mark.parametrize("name,failed", [("bebop2", 1), ("crazyflie21", 2)])
def test_exact_law_linearises_exactly(name, failed):
    # the robust feedback linearisation: ξ̇ = A_ξ ξ + B_ξ v with ξ = [φ, θ, φ̇, θ̇, r − r̄]
    # (docs/studies/crazyflie_wind_and_rotor_failure.md, feedback-linearising laws).
    v = load(name)
    rf = rotor_failure_model(v, failed, ignore_limits=True, rotor_gyro=False)
    x, vv, u = _samples(rf, "exact", n=200, seed=3)
    xd = _sim_reduced_derivative(rf, x, u)
    h = 1e-7
    xi_dot = (rf.xi(x + h * xd) - rf.xi(x - h * xd)) / (2 * h)
    T = rf.T
    target = rf.xi(x) @ (T @ rf.A @ np.linalg.inv(T)).T + vv @ (T @ rf.B).T
    assert np.abs(xi_dot - target).max() < 1e-6 * np.abs(target).max()
    # α(0) = 0, β(0) = I, and u = α + β v
    np.testing.assert_allclose(
        rf.alpha(np.zeros((1, 5)), "exact"), 0, atol=1e-12 * rf.scaling.u.max()
    )
    np.testing.assert_allclose(rf.beta(np.zeros((1, 5)), "exact")[0], np.eye(3), atol=1e-14)
    np.testing.assert_allclose(
        rf.law(x, vv, "exact"),
        rf.alpha(x, "exact") + np.einsum("nij,nj->ni", rf.beta(x, "exact"), vv),
        rtol=1e-9,
        atol=1e-12 * rf.scaling.u.max(),
    )
    # y = C z = C x exactly
    np.testing.assert_allclose(rf.z_from_x(x) @ rf.C.T, x @ rf.C.T, atol=1e-12)


def test_state_from_full():
    rf = paper_model(4)
    x5 = np.array([[0.1, -0.2, 0.3, 0.4, 0.5]])
    X = np.zeros((1, 17))
    X[0, 6:10] = euler_to_quat([0.1, -0.2, 1.3])
    X[0, 10:13] = [0.3, 0.4, 0.5 + rf.r_bar]
    np.testing.assert_allclose(rf.state_from_full(X), x5, atol=1e-12)


def test_sil_geometry_model_equals_simulator_sil_jacobian():
    # the dynamics room's own "sil" rotor set, not the vehicle copy used by the model
    v = load("bebop2")
    rf = rotor_failure_model(v, 4, geometry="sil")
    num = linearize(Model(v, geometry="sil"), rf.trim, inputs="failure", failure_model=rf)
    np.testing.assert_allclose(num.A, rf.A, rtol=1e-5, atol=1e-9 * np.abs(rf.A).max())
    np.testing.assert_allclose(num.B, rf.B, rtol=1e-5, atol=1e-9 * np.abs(rf.B).max())
    assert rf.forces_bar[rf.opposite_rotor - 1] > 0  # rotor 2 carries thrust here


def test_results_serialise():
    import json

    rf = paper_model(4)
    d = json.loads(json.dumps(rf.to_dict()))
    assert d["failed_rotor"] == 4 and d["sigma"] == 1 and d["limits_ignored"] is True
    assert "2529 rad/s" in d["feasibility"]["explanation"] and d["feasibility"]["verdict"] is False
    poles = np.asarray(d["poles"]["re"]) + 1j * np.asarray(d["poles"]["im"])  # one encoding
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(rf.A)))
    assert set(rf.arrays()) == {"A_r", "B_r", "C", "G", "T_u"}
    json.dumps(rf.trim.to_dict())


def test_body_rates_from_quat_rate_of_a_constant_body_rotation():
    # q(t) = q0 (x) [cos(|w| t / 2), sin(|w| t / 2) w / |w|] turns at the constant body rate w;
    # its derivative by central differences of that closed form must give back w.
    rng = np.random.default_rng(7)
    q0 = rng.normal(size=(5, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    w = rng.normal(size=(5, 3))

    def q_of(t):
        a = np.linalg.norm(w, axis=1, keepdims=True)
        dq = np.hstack([np.cos(a * t / 2), np.sin(a * t / 2) * w / a])
        a0, av = q0[:, :1], q0[:, 1:]
        b0, bv = dq[:, :1], dq[:, 1:]
        return np.hstack(
            [a0 * b0 - np.sum(av * bv, axis=1, keepdims=True), a0 * bv + b0 * av + np.cross(av, bv)]
        )

    h = 1e-6
    qdot = (q_of(h) - q_of(-h)) / (2 * h)
    np.testing.assert_allclose(body_rates_from_quat_rate(q0, qdot), w, rtol=1e-8, atol=1e-8)
