"""The spherical-UAV attitude controllers (docs/studies/spherical_uav_nndob.md): flap
allocation by linearised inversion (45)–(46), the outer P loop with the NN-DOB and PI inner
laws, and their linear predictions."""

import numpy as np
import pytest

from workbench.controllers.spherical_attitude import (
    FlapAllocator,
    SphericalAttitudeController,
    euler_rate_matrix,
)
from workbench.dynamics import Model, euler_to_quat, quat_to_euler
from workbench.dynamics.disturbances import SinusoidalWind
from workbench.errors import ModelError
from workbench.pipeline.kinds.nndob import channel_loop
from workbench.sim import Bounds, simulate
from workbench.vehicles import load

V = load("spherical_uav")
BOX = Bounds(box_lo=(-1e4,) * 3, box_hi=(1e4,) * 3)


def _wrenches(rng, n):
    """Wrenches inside what the actuators give about hover thrust (the yaw torque needs
    the speed difference: at F = 6.2 N, |N| ≤ 0.0147 N m before a rotor reaches Ω_max)."""
    return np.column_stack(
        [
            rng.uniform(4.5, 6.2, n),
            rng.uniform(-0.02, 0.02, n),
            rng.uniform(-0.02, 0.02, n),
            rng.uniform(-0.008, 0.008, n),
        ]
    )


def test_allocation_round_trip_within_1e9_when_no_limit_is_active():
    al = FlapAllocator(V, newton_steps=6)
    W = _wrenches(np.random.default_rng(3), 500)
    u, clipped = al(W)
    assert not clipped.any()
    # the forward model (eqs. (3)-(4)) of the commands gives the commanded wrench back
    assert np.abs(al.wrench(u) - W).max() < 1e-9


def test_one_newton_step_per_sample_converges_on_a_held_command():
    al = FlapAllocator(V)  # eq. (46) as printed: one step per sample from the last command
    W = _wrenches(np.random.default_rng(4), 200)
    u, res = None, []
    for _ in range(6):
        u, clipped = al(W, u)
        res.append(np.abs(al.wrench(u) - W).max())
        assert not clipped.any()
    assert res[-1] < 1e-9  # Newton converges quadratically
    assert res[2] < 1e-2 * res[1] and res[1] < 1e-1 * res[0]


def test_closed_form_jacobian_matches_the_complex_step():
    al = FlapAllocator(V)
    rng = np.random.default_rng(5)
    uR = np.column_stack(
        [
            rng.uniform(0.7, 7.6, 100),
            rng.uniform(-0.03, 0.03, 100),
            rng.uniform(-0.78, 0.78, (100, 2)),
        ]
    )
    f, J = al.jacobian(uR)
    np.testing.assert_allclose(J, al.mixer.jacobian(uR), atol=1e-13)
    # det(∂f/∂u_R) = −F² d_V² cα₁ cα₂ / (1 − s²α₁ s²α₂)^{3/2} (the paper's "always full rank")
    F, a1, a2 = uR[:, 0], uR[:, 2], uR[:, 3]
    det = -(F**2) * al.d_V**2 * np.cos(a1) * np.cos(a2)
    det /= (1 - np.sin(a1) ** 2 * np.sin(a2) ** 2) ** 1.5
    np.testing.assert_allclose(np.linalg.det(J), det, rtol=1e-9)


def test_limits_are_applied_and_reported():
    al = FlapAllocator(V, newton_steps=3)
    u, clipped = al(np.array([[5.8, 0.08, 0.0, 0.0], [5.8, 0.0, 0.0, 0.05], [5.8, 0.0, 0.0, 0.0]]))
    assert clipped.tolist() == [True, True, False]
    assert abs(u[0, 2]) == pytest.approx(np.pi / 4)  # the flap at its limit
    assert u[1, :2].max() == pytest.approx(1000.0)  # a rotor at Ω_max
    assert np.all(u[:, :2] >= 298.455 - 1e-9) and np.all(np.abs(u[:, 2:]) <= np.pi / 4 + 1e-12)


def test_euler_rate_matrix_against_finite_differences():
    rng = np.random.default_rng(6)
    eul = rng.uniform(-0.6, 0.6, (20, 3))
    w = rng.normal(size=(20, 3))
    J, Ji = euler_rate_matrix(eul[:, 0], eul[:, 1])
    np.testing.assert_allclose(J @ Ji, np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-12)
    # rotate by ω (body) for h and compare the change of the Euler angles with J ω
    h = 1e-6
    q = euler_to_quat(eul)
    dq = np.column_stack([np.ones(20), 0.5 * h * w])
    w0, v0 = q[:, :1], q[:, 1:]
    w1, v1 = dq[:, :1], dq[:, 1:]
    q2 = np.column_stack(
        [w0 * w1 - np.sum(v0 * v1, 1, keepdims=True), w0 * v1 + w1 * v0 + np.cross(v0, v1)]
    )
    num = (quat_to_euler(q2 / np.linalg.norm(q2, axis=1, keepdims=True)) - eul) / h
    np.testing.assert_allclose(num, (J @ w[..., None])[..., 0], atol=1e-4)


def test_validation():
    with pytest.raises(ModelError, match="law"):
        SphericalAttitudeController(V, "pid")
    with pytest.raises(ModelError, match="no flaps"):
        FlapAllocator(load("bebop2"))
    with pytest.raises(ModelError, match="k_outer"):
        SphericalAttitudeController(V, k_outer=(2.0, 0.0, 4.0))


def _fly(law, disturbances, duration=20.0, ref=None):
    c = SphericalAttitudeController(V, law, rate_hz=250.0)
    r = simulate(
        V,
        c,
        Model(V).hover_state(1),
        duration,
        dt=1 / 250,
        ref=ref,
        disturbances=disturbances,
        bounds=BOX,
        decimate=5,
    )
    return c, r


@pytest.mark.parametrize("law", ["si", "nlmimo"])
def test_constant_torque_is_estimated_and_rejected(law):
    """A constant 0.005 N m on each body axis: D̂ → D (as a torque) and the attitude holds."""
    Td = np.array([0.005, 0.005, 0.005])
    dist = [SinusoidalWind([0, 0, 0], frequency=0.0, offset=list(Td), target="ext_torque")]
    c, r = _fly(law, dist)
    assert r.ok.all()
    tq = c.log()["torque_estimate"][0]
    np.testing.assert_allclose(tq, Td, rtol=0.02)  # the observer sees the applied torque
    eul = quat_to_euler(r.x[0, -1, 6:10])
    assert np.abs(eul).max() < 1e-3  # rad: the integral action of δ̂ removes the offset


def test_sinusoidal_error_amplitude_matches_the_linear_channel_prediction():
    """Roll channel under 0.005 sin(π t) N m: the simulated φ amplitude against |e/D| of the
    linearised loop (outer P, inner law, no lag) — the same for NN-DOB and PI."""
    Ixx = float(V.inertia[0, 0])
    a, w = 0.005, np.pi
    dist = [SinusoidalWind([a, 0, 0], frequency=0.5, offset=[0, 0, 0], target="ext_torque")]
    eta_eff = 2.0 * (1 + np.sum(np.exp(-((np.linspace(-1, 1, 9) / 0.25) ** 2))))
    amp, pred = {}, {}
    for law, ki in (("si", eta_eff), ("pi", 9.0)):
        _, r = _fly(law, dist)
        phi = quat_to_euler(r.x[0, :, 6:10])[:, 0]
        amp[law] = np.abs(phi[r.t >= 10]).max()
        A, b, cvec = channel_loop("pi" if law == "pi" else "nndob", 6.0, 2.0, ki)
        pred[law] = abs(cvec @ np.linalg.solve(1j * w * np.eye(3) - A, b)) * a / Ixx
    assert amp["pi"] == pytest.approx(pred["pi"], rel=0.05)  # PI is linear
    # the NN-DOB's linearisation about e = 0 (η_eff, feed-forward) is below the PI's, and
    # the flight below its linearisation (the RBF term is not linear at errors of the
    # order of σ = 0.25 rad/s), but by less than a factor of 2
    assert pred["si"] < pred["pi"]
    assert 0.5 * pred["si"] < amp["si"] < pred["si"]


def test_pi_yaw_cascade_with_the_actuator_lag_is_unstable_by_routh():
    """K_P = 6, K_I = 9, k_ψ = 4, τ = 0.175 s: 0.175 s⁴ + s³ + 6 s² + 33 s + 36 fails Routh."""
    A, _, _ = channel_loop("pi", 6.0, 4.0, 9.0, 0.175)
    poly = np.poly(A) * 0.175
    np.testing.assert_allclose(poly, [0.175, 1.0, 6.0, 33.0, 36.0], atol=1e-9)
    b1 = (1 * 6 - 0.175 * 33) / 1
    c1 = (b1 * 33 - 1 * 36) / b1
    assert c1 < 0 and np.linalg.eigvals(A).real.max() > 0
    # the roll cascade (k_φ = 2) and the NN-DOB's linearisation stay stable
    assert np.linalg.eigvals(channel_loop("pi", 6.0, 2.0, 9.0, 0.175)[0]).real.max() < 0
    assert np.linalg.eigvals(channel_loop("nndob", 6.0, 4.0, 5.545, 0.175)[0]).real.max() < 0


def test_hover_torque_authority_against_the_allocation():
    """Roll/pitch d_V m g sin(π/4) = 0.0351 N m (the paper's Table 1); the yaw torque at hover
    thrust is below the Table-1 range of 0.0352 N m: the allocation clips just above it."""
    from workbench.pipeline.kinds.nndob import hover_authority

    a = hover_authority(V)
    assert a["roll_pitch"] == pytest.approx(0.0351, abs=5e-5)
    al = FlapAllocator(V, newton_steps=6)
    mg = V.weight
    _, c_in = al(np.array([[mg, 0.0, 0.0, 0.999 * a["yaw"]]]))
    _, c_out = al(np.array([[mg, 0.0, 0.0, 1.001 * a["yaw"]]]))
    assert not c_in[0] and c_out[0]
    assert 0.0185 < a["yaw"] < 0.02  # the study's 0.02 N m yaw step exceeds it
