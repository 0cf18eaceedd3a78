"""Bebop 2 H∞ loop-shaping altitude/attitude inner loop at hover, flown in the nonlinear simulator.

One design for the module (``design`` fixture): ``loopsyn`` on the scaled hover model in series
with the motor lag and a Padé delay of 1.5 samples at 500 Hz, to an integrator-type target with
a 12 rad/s crossover, corners at 4 and 3 rad/s and a roll-off at 60 rad/s, γ = 1.1 γ_min,
then the certified coprime-factor reduction.

Oracles: python-control's Tustin discretisation of K and its discrete/continuous closed loops of
the same model, the effectiveness matrix (wrench of the allocated speeds), and the simulator's
per-vehicle seeding (vehicle i alone = row i of the batch).
"""

from types import SimpleNamespace

import control as ct
import numpy as np
import pytest

from workbench.controllers.hover_loop import (
    HoverLoopController,
    hover_loop_model,
    hover_target_loop,
)
from workbench.dynamics import Model, euler_to_quat, quat_to_euler
from workbench.dynamics.allocation import effectiveness
from workbench.errors import ModelError, SpecError
from workbench.linearize import check_minimal, hover_model
from workbench.sim import Fidelity, simulate, vehicle_seed
from workbench.synthesis import loopsyn, margins, ncfmargin, reduce_controller
from workbench.vehicles import load

RATE = 500.0
CROSSOVER, CORNERS, ROLLOFF = 12.0, (4.0, 3.0), 60.0
REALISTIC = Fidelity.realistic(
    controller_delay=True
)  # noise, 500 Hz, delay, lag, saturation, sil geometry


@pytest.fixture(scope="module")
def design():
    v = load("bebop2")
    model = hover_loop_model(v)
    G = model.design_plant(RATE)
    res = loopsyn(G, model.target_loop(CROSSOVER, CORNERS, ROLLOFF), factor=1.1)
    table = reduce_controller(G, res.K, use_nugap=False)
    Kr = table.K_reduced
    m_in = margins(Kr * G)
    wc = float(np.median([lm.pm_frequency for lm in m_in.loops]))
    return SimpleNamespace(v=v, model=model, G=G, res=res, table=table, Kr=Kr, m_in=m_in, wc=wc)


def zero_K(n=4):
    return ct.ss([], [], [], np.zeros((n, n)))


def unit_K(n=4):
    return ct.ss([], [], [], np.eye(n))


def perturbed_states(v, n, seed):
    """Hover states with roll, pitch uniform in ±0.1 rad and body rates in ±0.5 rad/s."""
    rng = np.random.default_rng(seed)
    x0 = Model(v).hover_state(n)
    eul = np.zeros((n, 3))
    eul[:, :2] = rng.uniform(-0.1, 0.1, (n, 2))
    x0[:, 6:10] = euler_to_quat(eul)
    x0[:, 10:13] = rng.uniform(-0.5, 0.5, (n, 3))
    return x0


# ---------------------------------------------------------------- model and design


def test_model_minimal_and_scaled_channels_alike(design):
    v, model = design.v, design.model
    # the full 12-state model with these outputs is not minimal: x, y, vx, vy are unobservable
    with pytest.raises(ModelError, match="unobservable"):
        check_minimal(hover_model(v, inputs="wrench", outputs=["z", "phi", "theta", "psi"]))
    assert model.sys.nstates == 8 and model.output_labels == ["z", "phi", "theta", "psi"]
    check_minimal(model.sys)
    # every scaled channel is g/s² well above the rotational drag (k_r/I < 0.4 rad/s)
    w = 100.0
    Gs = np.asarray(model.scaled()(1j * w))
    np.testing.assert_allclose(-Gs * w**2, v.g * np.eye(4), atol=0.01 * v.g)
    np.testing.assert_allclose(model.damping, [0.0, *(v.k_r / np.diag(v.inertia))], rtol=1e-12)


def test_design_certificates(design):
    res, G, Kr, m_in = design.res, design.G, design.Kr, design.m_in
    b_shaped = ncfmargin(res.design.Gs, res.design.Ks)
    assert res.gamma <= 3.3 and b_shaped >= 0.3
    assert abs(res.gamma - 1.1 * res.gamma_min) < 1e-6 * res.gamma
    # certified reduction, to fewer states
    row = next(r for r in design.table.rows if r.order == design.table.chosen_order)
    assert row.verdict and Kr.nstates < res.K.nstates
    # closed loop on the design plant: continuous, and sampled (G by ZOH, K by Tustin at 500 Hz)
    cl = ct.feedback(G * Kr, np.eye(4))
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    disc = ct.feedback(
        ct.sample_system(G, 1 / RATE, method="zoh"), ct.sample_system(Kr, 1 / RATE, method="tustin")
    )
    assert np.max(np.abs(np.linalg.eigvals(disc.A))) < 1
    # input margins of the reduced loop, loop at a time and all loops at once
    assert m_in.stable
    assert min(lm.disk_margin for lm in m_in.loops) > 0.8
    assert m_in.disk_margin_multiloop > 0.8
    assert min(lm.phase_margin for lm in m_in.loops) > 45.0
    # crossover near the target's, well below the 80 rad/s motor bandwidth
    assert 0.8 * CROSSOVER < design.wc < 1.2 * CROSSOVER < 80.0 / 4


def test_target_loop_shape():
    a, wc = 0.37, CROSSOVER
    gd = hover_target_loop(wc, CORNERS, ROLLOFF, damping=a)
    assert abs(abs(gd(1j * wc)) - 1.0) < 1e-12

    def slope(w, h=1e-6):  # d log|gd| / d log ω
        return (np.log(abs(gd(1j * w * (1 + h)))) - np.log(abs(gd(1j * w * (1 - h))))) / (2 * h)

    # each factor's log-magnitude slope at ωc: 1/(s + a), (s + ω_j)/s, 1/(s/ωr + 1)²
    q = (wc / ROLLOFF) ** 2
    expect = (
        -(wc**2) / (wc**2 + a**2) - sum(w**2 / (wc**2 + w**2) for w in CORNERS) - 2 * q / (1 + q)
    )
    assert abs(slope(wc) - expect) < 1e-6 and -1.3 < expect < -1.2  # about −25 dB/decade
    # below the corners the two controller integrators and the plant's: −60 dB/dec above a
    # (−40 below it); above ωr the roll-off: −60 dB/decade
    assert abs(slope(1.0) + 3.0) < 0.4 and abs(slope(1e-3) + 2.0) < 0.01
    assert abs(slope(1e4) + 3.0) < 0.01
    for bad in (
        dict(corners=(13.0,)),
        dict(rolloff_corner=10.0),
        dict(damping=-1.0),
        dict(n_rolloff=7),
    ):
        with pytest.raises(ModelError):
            hover_target_loop(CROSSOVER, **{"corners": CORNERS, "rolloff_corner": ROLLOFF, **bad})


# ---------------------------------------------------------------- the controller's signals


def test_update_is_the_tustin_discretisation_of_K(design):
    v, model, Kr = design.v, design.model, design.Kr
    c = HoverLoopController(v, model, Kr, rate_hz=RATE)
    n, steps = 3, 60
    rng = np.random.default_rng(4)
    sig = rng.normal(size=(steps, n, 4)) * [2e-3, 1e-3, 1e-3, 1e-3]  # z (m), φ, θ, ψ (rad)
    ref = np.tile(
        [0.0, 0.0, 0.003, 0.0, 0.0, 0.002], (n, 1)
    )  # z_ref, ψ_ref through the 6-column form
    ref[:, 3:5] = [[1e-3, -1e-3]] * n  # φ_ref, θ_ref
    c.reset(n)
    M = effectiveness(v.rotors)
    W = np.empty((steps, n, 4))
    for k in range(steps):
        y = Model(v).hover_state(n)
        y[:, 2] = sig[k, :, 0]
        y[:, 6:10] = euler_to_quat(sig[k, :, 1:])
        u = c.update(k / RATE, y, ref)
        assert not c.last_saturated.any()
        W[k] = (u**2) @ M.T  # the wrench the rotors deliver
        np.testing.assert_allclose(W[k], c.last_wrench, rtol=1e-10, atol=1e-12)
    r = ref[:, [2, 3, 4, 5]]
    e = (r[None] - sig) / model.scaling.y  # (steps, n, 4) scaled errors
    Kd = ct.sample_system(Kr, 1 / RATE, method="tustin")
    for i in range(n):
        v_s = ct.forced_response(Kd, U=e[:, i, :].T).outputs  # (4, steps)
        expect = model.wrench_bar + (v_s.T * model.scaling.u)
        np.testing.assert_allclose(W[:, i], expect, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("preset", ["bebop2", "octorotor"])
def test_allocation_round_trip(preset):
    v = load(preset)
    c = HoverLoopController(v, hover_loop_model(v), zero_K(), rate_hz=RATE)
    rng = np.random.default_rng(2)
    wbar = c.wrench_bar
    W = wbar + rng.uniform(-1, 1, (20, 4)) * wbar[0] * np.array([0.2, 5e-3, 5e-3, 1e-3])
    u = c.allocate(W)
    M = effectiveness(v.rotors)
    assert np.all(u > 0)
    np.testing.assert_allclose((u**2) @ M.T, W, rtol=1e-10, atol=1e-14)
    # minimum-norm squared speeds (least squares on more than four rotors)
    np.testing.assert_allclose(u**2, W @ np.linalg.pinv(M).T, rtol=1e-10)
    # beyond the limits: zero thrust is the floor and the speed limit the ceiling
    big = np.array([[wbar[0], 50 * wbar[0], 0.0, 0.0], [50 * wbar[0], 0.0, 0.0, 0.0]])
    ub = c.allocate(big)
    w_max = np.array([r.omega_max for r in v.rotors])
    assert np.all(ub >= 0) and np.all(ub <= w_max) and np.any(ub == 0)
    # "compensate" keeps the torques of a wrench that needs a negative square; "none" gives
    # signed speeds whose k Ω|Ω| wrench is the request
    d = max(r.k_m / r.k_f for r in v.rotors)  # yaw moment per newton of rotor thrust, m
    low = np.array([[0.3 * wbar[0], 0.0, 0.0, 2 * d * 0.3 * wbar[0]]])
    assert np.any(low @ np.linalg.pinv(M).T < 0)
    uc = HoverLoopController(
        v, hover_loop_model(v), zero_K(), rate_hz=RATE, clipping="compensate"
    ).allocate(low)
    np.testing.assert_allclose(((uc**2) @ M.T)[0, 1:], low[0, 1:], rtol=1e-9, atol=1e-15)
    un = HoverLoopController(
        v, hover_loop_model(v), zero_K(), rate_hz=RATE, clipping="none"
    ).allocate(low)
    assert np.any(un < 0)
    np.testing.assert_allclose((np.sign(un) * un**2) @ M.T, low, rtol=1e-10, atol=1e-15)


def test_yaw_error_wraps_and_reference_forms(design):
    v, model = design.v, design.model
    c = HoverLoopController(
        v, model, unit_K(), rate_hz=RATE
    )  # u_s = e_s: the error shows in the wrench
    c.reset(1)
    y = Model(v).hover_state(1)
    y[:, 6:10] = euler_to_quat([[0.0, 0.0, np.pi - 0.01]])
    c.update(0.0, y, np.array([0.0, 0.0, 0.0, -np.pi + 0.01]))
    assert np.isclose(
        c.last_wrench[0, 3], model.scaling.u[3] * 0.02 / model.scaling.y[3], rtol=1e-6
    )
    # ref forms: None, (3,), (4,), (6,), (11,), (N, k)
    R = c.reference
    np.testing.assert_array_equal(R(None, 2), np.zeros((2, 4)))
    np.testing.assert_array_equal(R(np.array([1, 2, 3.0]), 1), [[3, 0, 0, 0]])
    np.testing.assert_array_equal(R(np.array([1, 2, 3.0, 0.5]), 1), [[3, 0, 0, 0.5]])
    np.testing.assert_array_equal(R(np.array([1, 2, 3.0, 0.1, 0.2, 0.5]), 1), [[3, 0.1, 0.2, 0.5]])
    r11 = np.arange(11.0)
    np.testing.assert_array_equal(R(np.tile(r11, (2, 1)), 2), [[2, 0, 0, 9]] * 2)
    with pytest.raises(SpecError):
        R(np.zeros((2, 5)), 2)


def test_prefilter_starts_at_the_first_reference(design):
    v, model = design.v, design.model
    c = HoverLoopController(v, model, unit_K(), rate_hz=RATE, ref_filter=CORNERS)
    c.reset(1)
    y = Model(v).hover_state(1)
    y[:, 2] = 1.0
    c.update(0.0, y, np.array([0.0, 0.0, 1.0]))  # constant reference at the vehicle: no error
    np.testing.assert_allclose(c.last_wrench, [model.wrench_bar], atol=1e-12)
    c.update(0.002, y, np.array([0.0, 0.0, 2.0]))  # a step passes through ∏ ω/(s + ω)
    a = [1 - np.exp(-w / RATE) for w in CORNERS]
    assert np.isclose(
        c.last_wrench[0, 0] - model.wrench_bar[0],
        model.scaling.u[0] * a[0] * a[1] * 1.0,
        rtol=1e-12,
    )


def test_at_rate_rediscretises(design):
    v, model, Kr = design.v, design.model, design.Kr
    c = HoverLoopController(v, model, Kr, rate_hz=RATE)
    fast = c.at_rate(1000.0)
    Kd = ct.sample_system(Kr, 1e-3, method="tustin")
    assert fast.rate_hz == 1000.0 and c.rate_hz == RATE
    for a, b in zip((fast.K.A, fast.K.B, fast.K.C, fast.K.D), (Kd.A, Kd.B, Kd.C, Kd.D)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    # a controller built from the discrete K: at_rate goes through the continuous K it came from
    cd = HoverLoopController(v, model, ct.sample_system(Kr, 1 / RATE, method="tustin"))
    assert cd.rate_hz == RATE
    np.testing.assert_allclose(cd.at_rate(RATE).K.A, cd.K.A, atol=1e-9)
    np.testing.assert_allclose(cd.at_rate(1000.0).K.C, fast.K.C, rtol=1e-6, atol=1e-9)
    assert HoverLoopController(v, model, zero_K(), rate_hz=RATE).at_rate(1000.0).rate_hz == 1000.0


def test_bad_inputs(design):
    v, model, Kr = design.v, design.model, design.Kr
    with pytest.raises(ModelError, match="K: expected 4 inputs"):
        HoverLoopController(v, model, zero_K(3), rate_hz=RATE)
    with pytest.raises(ModelError, match="rate_hz"):
        HoverLoopController(v, model, Kr)
    with pytest.raises(ModelError, match="clipping"):
        HoverLoopController(v, model, Kr, rate_hz=RATE, clipping="priority")
    with pytest.raises(ModelError, match="ref_filter"):
        HoverLoopController(v, model, Kr, rate_hz=RATE, ref_filter=(-1.0,))
    with pytest.raises(ModelError, match="model"):
        HoverLoopController(v, "bebop2", Kr, rate_hz=RATE)
    with pytest.raises(ModelError, match="flaps"):
        hover_loop_model("spherical_uav")
    c = HoverLoopController(v, model, Kr, rate_hz=RATE)
    c.reset(2)
    with pytest.raises(ModelError, match="reset for 2"):
        c.update(0.0, Model(v).hover_state(3), None)
    with pytest.raises(SpecError):
        c.update(0.0, Model(v).hover_state(2), np.zeros((2, 7)))
    with pytest.raises(ModelError):
        c.reset(0)
    with pytest.raises(ModelError):
        c.at_rate(-5.0)


# ---------------------------------------------------------------- closed loop, nonlinear simulator


def _linear_initial_response(Gd, Kd, x0, steps, delay):
    """Discrete loop u = Kd(−y) from plant state x0 (``delay``: the command waits one sample)."""
    A, B, C = (np.asarray(M) for M in (Gd.A, Gd.B, Gd.C))
    Ak, Bk, Ck, Dk = (np.asarray(M) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    x, xk = x0.copy(), np.zeros(Ak.shape[0])
    u_held = np.zeros(B.shape[1])
    ys = np.empty((steps, C.shape[0]))
    for k in range(steps):
        ys[k] = C @ x
        e = -ys[k]
        u = Ck @ xk + Dk @ e
        xk = Ak @ xk + Bk @ e
        u_app = u_held if delay else u
        u_held = u
        x = A @ x + B @ u_app
    return ys


def _small_offset_state(v, size=1.0):
    """A hover state a little off the trim, and the same offset in the 8 model states."""
    z, vz = 2e-3 * size, 1e-3 * size
    eul, w = np.array([2e-3, -1.5e-3, 1e-3]) * size, np.array([1e-2, -1e-2, 5e-3]) * size
    x = Model(v).hover_state(1)
    x[0, 2], x[0, 5] = z, vz
    x[0, 6:10] = euler_to_quat(eul)
    x[0, 10:13] = w
    return x, np.concatenate([[z, vz], eul, w])


def test_nonlinear_loop_matches_the_linear_design_loop_ideal(design):
    """Ideal fidelity: K at the physics rate (at_rate), instant motors: the discrete loop of
    the hover model (ZOH, 1 kHz) with the Tustin K is the linearisation of what is flown."""
    v, model, Kr = design.v, design.model, design.Kr
    x_nl, x_lin = _small_offset_state(v)
    steps = 1500
    res = simulate(
        v,
        HoverLoopController(v, model, Kr, rate_hz=RATE),
        x_nl,
        steps * 1e-3,
        dt=1e-3,
        fidelity="ideal",
    )
    Gd = ct.sample_system(model.scaled(), 1e-3, method="zoh")
    Kd = ct.sample_system(Kr, 1e-3, method="tustin")
    # the scaled model keeps the physical states; its outputs are divided by the output scales
    ys = _linear_initial_response(Gd, Kd, x_lin, steps, delay=False) * model.scaling.y
    eul = quat_to_euler(res.x[0, :steps, 6:10])
    y_nl = np.column_stack([res.x[0, :steps, 2], eul])
    scale = np.abs(ys).max(axis=0)
    assert np.all(np.abs(y_nl - ys).max(axis=0) < 2e-3 * scale)


def test_nonlinear_loop_matches_the_sampled_data_loop(design):
    """500 Hz with the one-sample delay and the motor lag (realistic dynamics, without noise,
    saturation or asymmetric geometry): the linear sampled-data loop of the model with the
    lag (ZOH at 2 ms, exact one-sample delay) and the Tustin K."""
    v, model, Kr = design.v, design.model, design.Kr
    fid = Fidelity(name="sampled", controller_rates=True, controller_delay=True, motor_lag=True)
    # smaller: the motors lag in speed, thrust is k_f Ω², so the lagged thrust is linear only
    # to first order in δΩ/Ω̄ (1 % of the response at the offset of the ideal test)
    x_nl, x_lin = _small_offset_state(v, 0.1)
    steps = 750
    res = simulate(
        v,
        HoverLoopController(v, model, Kr, rate_hz=RATE),
        x_nl,
        steps / RATE,
        dt=1e-3,
        fidelity=fid,
        decimate=2,
    )
    Gl = model.design_plant(RATE, delay_samples=0)  # scaled model in series with the motor lag
    Gd = ct.sample_system(Gl, 1 / RATE, method="zoh")
    Kd = ct.sample_system(Kr, 1 / RATE, method="tustin")
    x0 = np.concatenate([x_lin, np.zeros(Gl.nstates - 8)])
    ys = _linear_initial_response(Gd, Kd, x0, steps, delay=True) * model.scaling.y
    eul = quat_to_euler(res.x[0, :steps, 6:10])
    y_nl = np.column_stack([res.x[0, :steps, 2], eul])
    scale = np.abs(ys).max(axis=0)
    assert np.all(np.abs(y_nl - ys).max(axis=0) < 5e-3 * scale)


@pytest.mark.parametrize("fidelity", ["ideal", "realistic"])
def test_converges_from_perturbed_attitudes(design, fidelity):
    v, model, Kr = design.v, design.model, design.Kr
    fid = "ideal" if fidelity == "ideal" else REALISTIC
    x0 = perturbed_states(v, 20, seed=5)
    res = simulate(
        v,
        HoverLoopController(v, model, Kr, rate_hz=RATE),
        x0,
        3.0,
        dt=1e-3,
        fidelity=fid,
        seed=1,
        decimate=5,
    )
    assert all(o.value == "ok" for o in res.outcome)
    eul = quat_to_euler(res.x[..., 6:10])
    late = res.t >= 2.0
    # measured (100 vehicles, 5 s): 0.0012 rad ideal, 0.007 rad realistic (sensor noise 0.005 rad,
    # the asymmetric rotor positions' 0.039 N m pitch moment taken out by the integral action)
    tol_att, tol_z = (0.005, 0.002) if fidelity == "ideal" else (0.02, 0.01)
    assert np.abs(eul[:, late, :2]).max() < tol_att
    assert np.abs(eul[:, late, 2]).max() < tol_att
    assert np.abs(res.x[:, late, 2]).max() < tol_z


def _settling_bound(wc):
    """5 % settling time allowed for a prefiltered step: the prefilter ∏ ω_j/(s + ω_j) at the
    target's corners (ωc/3, ωc/4) alone, plus four loop time constants 1/ωc."""
    t = np.linspace(0, 10, 20001)
    F = ct.tf([1.0], [1.0])
    for w in CORNERS:
        F = F * ct.tf([w], [1.0, w])
    y = ct.step_response(F, T=t).outputs
    return t[np.nonzero(np.abs(y - 1) > 0.05)[0][-1]] + 4.0 / wc


def _settled_after(t, y, target, t_step, frac=0.05):
    bad = np.nonzero(np.abs(y - target) > frac * abs(target))[0]
    return t[bad[-1]] - t_step if bad.size else 0.0


@pytest.mark.parametrize("fidelity", ["ideal", "realistic"])
def test_prefiltered_steps_track(design, fidelity):
    """0.5 m altitude and 20° yaw steps at t = 0.5 s with the prefilter at the corners."""
    v, model, Kr = design.v, design.model, design.Kr
    fid = "ideal" if fidelity == "ideal" else REALISTIC
    t0, z1, psi1 = 0.5, 0.5, np.deg2rad(20.0)
    ref = lambda t: np.array([0.0, 0.0, z1 if t >= t0 else 0.0, psi1 if t >= t0 else 0.0])  # noqa: E731
    c = HoverLoopController(v, model, Kr, rate_hz=RATE, ref_filter=CORNERS)
    res = simulate(v, c, Model(v).hover_state(1), 3.5, dt=1e-3, fidelity=fid, ref=ref, seed=2)
    assert res.outcome[0].value == "ok"
    eul = quat_to_euler(res.x[0, :, 6:10])
    z, psi = res.x[0, :, 2], eul[:, 2]
    bound = _settling_bound(design.wc)  # 1.75 s; measured 1.25 s at both fidelities
    assert _settled_after(res.t, z, z1, t0) < bound
    assert _settled_after(res.t, psi, psi1, t0) < bound
    assert z.max() < 1.05 * z1 and psi.max() < 1.05 * psi1
    if fidelity == "ideal":
        # the loop is exactly linear in z and ψ at zero roll and pitch: the design closed loop
        s = ct.tf("s")
        F = ct.ss(np.prod([w / (s + w) for w in CORNERS]))
        T = ct.feedback(model.scaled() * Kr, np.eye(4))
        m = res.t >= t0
        for ch, amp, meas in ((0, z1, z), (3, psi1, psi)):
            lin = np.zeros_like(res.t)
            lin[m] = amp * ct.step_response(F * T[ch, ch], T=res.t[m] - t0).outputs
            assert np.abs(meas - lin).max() < 0.01 * amp
        assert np.abs(eul[:, :2]).max() < 1e-9


def test_raw_yaw_step_saturates_and_recovers(design):
    """Without the prefilter a 20° yaw step asks for more yaw moment than four rotors at hover
    give (k_m/k_f · m g ≈ 0.08 N m): the allocation clips, and the loop still settles."""
    v, model, Kr = design.v, design.model, design.Kr
    c = HoverLoopController(v, model, Kr, rate_hz=RATE)
    sat = []
    update = c.update

    def counting_update(t, y, ref):
        u = update(t, y, ref)
        sat.append(bool(c.last_saturated[0]))
        return u

    c.update = counting_update
    psi1 = np.deg2rad(20.0)
    ref = lambda t: np.array([0.0, 0.0, 0.0, psi1 if t >= 0.5 else 0.0])  # noqa: E731
    res = simulate(v, c, Model(v).hover_state(1), 4.0, dt=1e-3, fidelity=REALISTIC, ref=ref, seed=2)
    assert res.outcome[0].value == "ok"
    assert sum(sat) / RATE > 0.1  # measured 0.58 s with the allocation limits active
    eul = quat_to_euler(res.x[0, :, 6:10])
    assert abs(eul[-1, 2] - psi1) < np.deg2rad(0.5)
    assert np.abs(res.x[0, -500:, 2]).max() < 0.02


def test_batch_row_equals_single_vehicle(design):
    v, model, Kr = design.v, design.model, design.Kr
    c = HoverLoopController(v, model, Kr, rate_hz=RATE)
    x0 = perturbed_states(v, 50, seed=9)
    seed, i = 11, 17
    batch = simulate(v, c, x0, 1.0, dt=1e-3, fidelity=REALISTIC, seed=seed, decimate=10)
    one = simulate(
        v, c, x0[i], 1.0, dt=1e-3, fidelity=REALISTIC, seed=[vehicle_seed(seed, i)], decimate=10
    )
    np.testing.assert_allclose(one.x[0], batch.x[i], rtol=0, atol=1e-9)
    np.testing.assert_allclose(one.u_cmd[0], batch.u_cmd[i], rtol=0, atol=1e-7)
