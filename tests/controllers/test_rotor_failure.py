"""Rotor-failure inner loop in closed loop on the nonlinear simulator (Bebop 2, rotor 1 lost).

K is designed here: LQR on the scaled (A_r, B_r) with a Kalman observer on y = [φ, θ, r − r̄],
written as an output-feedback controller for negative feedback, v = K (r − y).
"""

import control as ct
import numpy as np
import pytest

from workbench.controllers.rotor_failure import AltitudeGains, RotorFailureController
from workbench.dynamics import euler_to_quat
from workbench.dynamics.faults import RotorLoss
from workbench.errors import ModelError
from workbench.linearize import rotor_failure_model
from workbench.sim import Fidelity, simulate
from workbench.vehicles import load

Z_REF = 1.0
# φ0, θ0 (rad), p0, q0 (rad/s), r0 − r̄ (rad/s)
PERTURBATIONS = np.array(
    [[0.1, -0.05, 0.0, 0.0, 5.0], [-0.1, 0.1, 1.0, -1.0, -5.0], [0.05, 0.05, -2.0, 2.0, 0.0]]
)


@pytest.fixture(scope="module")
def rf():
    return rotor_failure_model("bebop2", 1)


def lqg(rf):
    Gs = rf.scaled()
    A, B, C = Gs.A, Gs.B, Gs.C
    # the thrust channel is left to the altitude loop (heavy weight on v1)
    F, _, _ = ct.lqr(A, B, np.diag([100.0, 100.0, 1.0, 1.0, 1.0]), np.diag([1000.0, 1.0, 1.0]))
    L, _, _ = ct.lqe(A, np.eye(5), C, 100 * np.eye(5), 1e-2 * np.eye(3))
    return ct.ss(A - B @ F - L @ C, -L, -F, 0)  # e = r − y = −y  ->  v = −F x̂


def initial_states(rf):
    x0 = np.tile(rf.trim.state, (len(PERTURBATIONS), 1))
    x0[:, 2] = Z_REF
    for i, (phi, th, p, q, dr) in enumerate(PERTURBATIONS):
        x0[i, 6:10] = euler_to_quat([phi, th, 0.0])
        x0[i, 10:13] = [p, q, rf.r_bar + dr]
    return x0


def run(rf, controller, fidelity, T=10.0):
    x0 = initial_states(rf)
    res = simulate(
        load("bebop2"),
        controller,
        x0,
        T,
        dt=1e-3,
        fidelity=fidelity,
        faults=[RotorLoss(0.0, rotor=1)],
    )
    return res, x0


def check_converged(rf, controller, res, x0, T=10.0):
    assert all(o.value == "ok" for o in res.outcome)
    y = controller.measurement(res.x[:, -1])
    assert np.abs(y[:, :2]).max() < 0.02  # φ, θ -> 0
    assert np.abs(res.x[:, -1, 2] - Z_REF).max() < 0.05  # altitude held
    # r -> r̄. From above the controller can brake the spin; from below the opposite rotor
    # cannot push down (F ≥ 0), so τ_r ≤ d u_f ≈ m g d and the spin-up is at best the open
    # loop one, e^(−k_r t / I_zz) (5.4 s for the Bebop 2): the bound is physical.
    dr0 = x0[:, 12] - rf.r_bar
    v = rf.vehicle
    decay = np.exp(-v.k_r[2] * T / v.inertia[2, 2])
    bound = np.where(dr0 < 0, 1.2 * np.abs(dr0) * decay, 0.05 * np.abs(dr0)) + 0.05
    assert np.all(np.abs(y[:, 2]) < bound), (y[:, 2], bound)
    # commands: the failed rotor is off, every other speed within the rotor range
    u = res.u_cmd
    assert np.all(u[:, 1:, 0] == 0.0)
    assert np.all(u[:, 1:, 1:] >= 0.0) and np.all(u[:, 1:, 1:] <= 1475.0 + 1e-9)


def test_ideal_fidelity_with_rates_only_law(rf):
    c = RotorFailureController(
        rf, lqg(rf), rate_hz=500.0, z_ref=Z_REF, altitude=AltitudeGains(kp=4.0, kd=4.0, ki=1.0)
    )
    res, x0 = run(rf, c, "ideal")  # the simulator rediscretises K through at_rate(1000)
    check_converged(rf, c, res, x0)


def test_own_rate_with_exact_law_and_force_rate_limit(rf):
    c = RotorFailureController(
        rf,
        lqg(rf),
        rate_hz=500.0,
        z_ref=Z_REF,
        law="exact",
        altitude=AltitudeGains(kp=4.0, kd=4.0, ki=1.0),
        force_rate_max=200.0,
    )
    res, x0 = run(rf, c, Fidelity(controller_rates=True))
    check_converged(rf, c, res, x0)
    # the force-rate limit holds between samples (2 ms, 200 N/s -> 0.4 N per sample)
    k_f = 8.54858e-6
    F = k_f * res.u_cmd[:, 1:, :] ** 2
    dF = np.abs(np.diff(F[:, ::2], axis=1))
    assert dF.max() <= 0.4 + 1e-9


def test_at_trim_commands_trim_speeds(rf):
    c = RotorFailureController(rf, lqg(rf), rate_hz=500.0, z_ref=0.0)
    c.reset(2)
    u = c.update(0.0, np.tile(rf.trim.state, (2, 1)), None)
    # (the opposite rotor sees the sqrt of a 1e-15 N round-off: 1e-5 rad/s)
    np.testing.assert_allclose(u, np.tile(rf.trim.input, (2, 1)), rtol=1e-12, atol=1e-4)


def test_measurement(rf):
    c = RotorFailureController(rf, ct.ss([], [], [], np.zeros((3, 3))), rate_hz=100.0)
    x = rf.trim.state.copy()
    x[6:10] = euler_to_quat([0.2, -0.1, 2.0])
    x[12] = rf.r_bar + 0.5
    np.testing.assert_allclose(c.measurement(x[None]), [[0.2, -0.1, 0.5]], atol=1e-12)


def test_rates_and_discretisation(rf):
    K = lqg(rf)
    c = RotorFailureController(rf, K, rate_hz=250.0)
    assert c.rate_hz == 250.0 and c.K.dt == pytest.approx(1 / 250)
    fast = c.at_rate(1000.0)
    assert fast.rate_hz == 1000.0 and fast.K.dt == pytest.approx(1e-3) and c.rate_hz == 250.0
    # the discretised K matches the continuous one at low frequency (Tustin)
    w = 1.0
    np.testing.assert_allclose(fast.K(np.exp(1j * w * 1e-3)), K(1j * w), rtol=1e-3, atol=1e-6)
    Kd = ct.sample_system(K, 1 / 250, method="tustin")
    d = RotorFailureController(rf, Kd)
    assert d.rate_hz == pytest.approx(250.0)
    # a discrete K is resampled through the inverse Tustin map: exact at its own rate,
    # and the same controller as the continuous design at another one
    same = d.at_rate(250.0)
    np.testing.assert_allclose(same._Ad, d._Ad, atol=1e-9)
    np.testing.assert_allclose(same._Bd, d._Bd, atol=1e-9 * np.abs(d._Bd).max())
    np.testing.assert_allclose(same._Cd, d._Cd, atol=1e-9 * np.abs(d._Cd).max())
    np.testing.assert_allclose(same._Dd, d._Dd, atol=1e-9 * np.abs(d._Dd).max())
    d2 = d.at_rate(1000.0)
    np.testing.assert_allclose(d2._Ad, fast._Ad, atol=1e-8)
    np.testing.assert_allclose(d2._Cd, fast._Cd, rtol=1e-6, atol=1e-8 * np.abs(fast._Cd).max())
    with pytest.raises(ModelError, match="rate_hz"):
        RotorFailureController(rf, K)
    with pytest.raises(ModelError, match="does not match"):
        RotorFailureController(rf, Kd, rate_hz=100.0)
    with pytest.raises(ModelError, match="3 inputs"):
        RotorFailureController(rf, ct.ss([], [], [], np.zeros((2, 3))), rate_hz=100.0)
    with pytest.raises(ModelError, match="clipping"):
        RotorFailureController(rf, K, rate_hz=100.0, clipping="floor")


def test_priority_clipping_keeps_thrust_and_free_moment(rf):
    # a command that would need a negative opposite-rotor force: F_o is held at 0 and the
    # pair keeps u_f and τ_c exactly
    gain = np.zeros((3, 3))
    gain[2, 2] = -1e3  # v3 = -1000 * e_r: a large τ_r for a spin deficit
    c = RotorFailureController(
        rf, ct.ss([], [], [], gain), rate_hz=100.0, scaled=False, altitude=None
    )
    c.reset(1)
    x = rf.trim.state.copy()
    x[12] = rf.r_bar + 1.0  # e_r = −1 -> v3 = +1000 N m, far beyond what the rotors give
    u = c.update(0.0, x[None], None)
    F = 8.54858e-6 * u[0, :4] ** 2
    assert F[2] == 0.0 and F[0] == 0.0
    np.testing.assert_allclose(F.sum(), rf.u_bar[0], rtol=1e-12)
    np.testing.assert_allclose(rf.input_from_forces(F)[1], 0.0, atol=1e-12)


def test_crazyflie_holds_only_without_force_limits():
    # the 30 g Crazyflie needs 2529 rad/s on two rotors, limit 2500
    # (docs/studies/crazyflie_wind_and_rotor_failure.md, spinning hover and feasibility).
    # As in the paper (no force limit) the loop holds the spinning hover; with the real
    # F_max = k_f 2500² the pair cannot carry the weight and the vehicle sinks.
    cf = load("crazyflie21")
    rf = rotor_failure_model(cf, 4, ignore_limits=True)
    x0 = np.tile(rf.trim.state, (2, 1))
    x0[:, 2] = Z_REF
    for i, (phi, th, p, q, dr) in enumerate(PERTURBATIONS[:2]):
        x0[i, 6:10] = euler_to_quat([phi, th, 0.0])
        x0[i, 10:13] = [p, q, rf.r_bar + dr]
    z_end = {}
    for label, fmax in (("paper", np.inf), ("limited", None)):
        c = RotorFailureController(
            rf,
            lqg(rf),
            rate_hz=500.0,
            z_ref=Z_REF,
            force_max=fmax,
            altitude=AltitudeGains(kp=4.0, kd=4.0, ki=1.0),
        )
        res = simulate(cf, c, x0, 6.0, dt=1e-3, fidelity="ideal", faults=[RotorLoss(0.0, rotor=4)])
        z_end[label] = res.x[:, -1, 2]
        if label == "paper":
            y = c.measurement(res.x[:, -1])
            assert np.abs(y[:, :2]).max() < 0.01
            assert np.abs(z_end[label] - Z_REF).max() < 0.05
    # 2.4 % thrust deficit: at best (mg − 2 F_max)/m = 0.23 m/s² downwards, 4 m in 6 s
    assert np.all(z_end["limited"] < Z_REF - 2.0)


def test_none_clipping_sends_a_signed_speed_without_a_force_floor(rf):
    # the same command as above: the opposite rotor's force goes negative. "none" keeps it
    # (no zero floor) and commands the signed speed sign(F) √(|F|/k_f); "naive" floors it at 0
    gain = np.zeros((3, 3))
    gain[2, 2] = -1e3
    x = rf.trim.state.copy()
    x[12] = rf.r_bar + 0.01
    k_f = np.array([r.k_f for r in rf.vehicle.rotors])
    u = {}
    for mode in ("none", "naive"):
        c = RotorFailureController(
            rf,
            ct.ss([], [], [], gain),
            rate_hz=100.0,
            scaled=False,
            altitude=None,
            clipping=mode,
            force_max=np.inf,
        )
        c.reset(1)
        u[mode] = c.update(0.0, x[None], None)[0, :4]
    o = rf.opposite_rotor - 1
    assert u["none"][o] < 0.0 and u["naive"][o] == 0.0
    keep = np.arange(4) != o  # naive only floors the negative force: the others agree exactly
    np.testing.assert_array_equal(u["none"][keep], u["naive"][keep])
    F_none = np.sign(u["none"]) * k_f * u["none"] ** 2
    assert F_none[o] < 0.0 and F_none[0] == 0.0  # rotor 1 is the lost one
    # the signed forces still give the model's u_f: no floor raised the total thrust
    np.testing.assert_allclose(F_none.sum(), rf.u_bar[0], rtol=1e-9)
    assert F_none.sum() < (np.sign(u["naive"]) * k_f * u["naive"] ** 2).sum()
    with pytest.raises(ModelError, match="'none'"):
        RotorFailureController(rf, ct.ss([], [], [], gain), rate_hz=100.0, clipping="floor")


class _Twin:
    """Closed loop on the compiled update; the NumPy reference path is fed the same samples
    and must give the same rotor forces, K state and altitude integral at every sample."""

    def __init__(self, fast, ref_ctrl):
        self.fast, self.slow = fast, ref_ctrl
        self.slow._compiled = False
        self.rate_hz = fast.rate_hz
        self.worst = 0.0
        self.opposite_floored = 0
        self.updates = 0

    def reset(self, n):
        self.fast.reset(n)
        self.slow.reset(n)

    def update(self, t, y, ref):
        u = self.fast.update(t, y, ref)
        u_ref = self.slow.update(t, y.copy(), ref)
        k_f = self.fast._k_f
        F, F_ref = (
            np.sign(u[:, :4]) * k_f * u[:, :4] ** 2,
            np.sign(u_ref[:, :4]) * k_f * u_ref[:, :4] ** 2,
        )
        scale = float(np.max(self.fast._f_max[np.isfinite(self.fast._f_max)], initial=1.0))
        self.worst = max(self.worst, float(np.abs(F - F_ref).max()) / scale)
        np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(self.fast._xk, self.slow._xk, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(self.fast._zint, self.slow._zint, rtol=1e-12, atol=1e-15)
        o = self.fast._o
        self.opposite_floored += int(np.sum(F[:, o] == 0.0))
        self.updates += 1
        return u


@pytest.mark.parametrize("law", ["rates", "exact"])
@pytest.mark.parametrize("clipping", ["priority", "naive", "none"])
@pytest.mark.parametrize("force_rate_max", [None, 200.0])
@pytest.mark.parametrize("altitude", [None, AltitudeGains(kp=4.0, kd=4.0, ki=1.0)])
def test_compiled_update_matches_the_numpy_reference(rf, law, clipping, force_rate_max, altitude):
    K = lqg(rf)
    kw = dict(
        rate_hz=500.0,
        z_ref=Z_REF,
        law=law,
        clipping=clipping,
        force_rate_max=force_rate_max,
        altitude=altitude,
    )
    twin = _Twin(RotorFailureController(rf, K, **kw), RotorFailureController(rf, K, **kw))
    fid = Fidelity.resolve("realistic")
    if clipping == "none":
        fid = Fidelity(**{**fid.to_dict(), "reversible_rotors": True})
    x0 = initial_states(rf)
    # a 1 rad/s spin deficit on top: the opposite rotor is asked to push down at first
    x0[:, 12] -= 1.0
    ref = np.array([0.02, -0.02, 0.5, Z_REF + 0.1])  # 4 columns: attitude, yaw rate and z
    res = simulate(
        load("bebop2"),
        twin,
        x0,
        1.0,
        dt=1e-3,
        fidelity=fid,
        ref=ref,
        faults=[RotorLoss(0.0, rotor=1)],
        seed=3,
    )
    assert twin.updates == 500 and all(o.value == "ok" for o in res.outcome)
    if clipping != "none":  # the floor on the opposite rotor was exercised
        assert twin.opposite_floored > 0
