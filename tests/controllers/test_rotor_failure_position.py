"""The outer position loop around the rotor-failure inner loop (Bebop 2, rotor 4 lost).

Oracles: the thrust axis of the commanded attitude, from an independent rotation (scipy);
Routh–Hurwitz for the ideal inner loop; finite differences of the nonlinear closed loop
against the linear full loop; the closed forms −F/m (adaptive estimate) and F/(m k_p) (PD
offset) under a constant force in the nonlinear simulator.
"""

from __future__ import annotations

from pathlib import Path

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from workbench.adaptive import AxisLoop, gamma_stability_region
from workbench.controllers import rotor_failure_position as rp
from workbench.dynamics.disturbances import ConstantWind
from workbench.sim import Fidelity, simulate

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def flagship():
    """The H∞ inner loop of the rotor-failure wind design: design plant G, reduced K, model,
    inner-controller factory (the synthesis, reduction and certificate stages only)."""
    from workbench import pipeline as P
    from workbench.pipeline.kinds import hinf_loopsyn as H

    d = P.load_design(ROOT / "designs" / "bebop2_rotor_failure_wind.toml")
    veh = P.build_vehicle(d)
    mod = P.build_model(d, veh)
    ctx = P.variant_context(d, "pd", veh, mod)
    res = {"synthesis": H.synthesise(ctx)}
    res["reduction"] = H.reduce_order(ctx, res["synthesis"])
    assert d.model.geometry == "sil"  # designed on the as-built rotors, as the flagship
    return {
        "ideal": Fidelity.ideal(asymmetric_geometry=True),
        "position": d.controllers["pd"].position,
        "G": res["synthesis"].G,
        "K": res["reduction"].K_reduced,
        "rf": mod.linear,
        "vehicle": veh,
        "inner": lambda: H.controller(ctx, res),
    }


def test_tilt_reference_points_the_thrust_axis():
    rf_like = type("M", (), {})()
    rf_like.vehicle = type("V", (), {"g": 9.81})()
    inner = type("I", (), {"model": rf_like, "rate_hz": 500.0, "reset": lambda self, n: None})()
    c = rp.RotorFailurePositionController(inner, kp=1.0, kd=1.0)
    rng = np.random.default_rng(3)
    a = rng.uniform(-3, 3, (20, 2))
    psi = rng.uniform(-np.pi, np.pi, 20)
    att = c.tilt_reference(a, psi)
    for (phi, th), p, ai in zip(att, psi, a):
        R = Rotation.from_euler("ZYX", [p, th, phi]).as_matrix()
        want = np.r_[ai, 9.81] / np.linalg.norm(np.r_[ai, 9.81])
        assert np.allclose(R[:, 2], want, atol=1e-12)


def test_ideal_inner_loop_gives_routh_hurwitz():
    ideal = rp.TiltFit(1, (1.0, 1e6), np.zeros(1), 0.0, (-1e6,))
    for kp, kd in ((4.0, 3.0), (2.0, 2.5)):
        a = rp.analyse_outer_gamma(ideal, kp, kd)
        ((lo, hi),) = a.region
        ((lo2, hi2),) = gamma_stability_region(AxisLoop(kp, kd))
        assert hi == pytest.approx(kp * kd, rel=1e-4) and hi2 == pytest.approx(kp * kd, rel=1e-9)
        assert a.contains(a.gamma) and a.decay_rate > 0


def test_rotation_margin_of_a_nearly_ideal_inner_loop():
    """A fast inner loop without spin: each axis is s² + e^{jδ}(k_d s + k_p) = 0 on complex
    positions, whose stability edge in δ is found from its roots (np.roots) independently."""
    from scipy.optimize import brentq

    G = ct.ss(np.zeros((3, 3)), 1e4 * np.eye(3), np.eye(3), np.zeros((3, 3)))
    K = ct.ss([], [], [], np.eye(3))
    kp, kd = 2.0, 2.5

    def edge(sgn):
        def f(d):
            e = np.exp(1j * sgn * d)
            return float(np.max(np.roots([1.0, kd * e, kp * e]).real))

        return sgn * brentq(f, 0.01, 1.55)

    lo, hi = rp.rotation_margin(
        lambda d: rp.full_loop_matrix(G, K, 0.0, kp, kd, 0.0, rotation=d)[:-2, :-2]
    )
    assert lo == pytest.approx(edge(-1.0), abs=2e-3) and hi == pytest.approx(edge(1.0), abs=2e-3)


def test_gamma_inside_the_interval_and_the_full_loop_stable(flagship):
    G, K, rf = flagship["G"], flagship["K"], flagship["rf"]
    v = flagship["vehicle"].vehicle
    drag = v.drag[0] / v.mass
    w = np.linspace(-15, 15, 161)
    P, Q = rp.tilt_response(G, K, rf.r_bar, w, rf.scaling.y)
    # the body-frame tilt mode sits at j r̄: a world-fixed tilt is tracked exactly
    assert abs(P[80] - 1.0) < 1e-9 and np.max(np.abs(Q)) < 1e-3
    fit = rp.fit_tilt_response(w, P, 3)
    assert fit.max_error < 0.1

    def full(gm):
        return rp.full_loop_matrix(G, K, rf.r_bar, 2.0, 2.5, gm, drag, v.g, rf.scaling.y)

    a = rp.analyse_outer_gamma(fit, 2.0, 2.5, drag=drag, full=full)
    assert a.contains(a.gamma) and a.full_abscissa < 0
    ((_, hi),), ((_, hi_full),) = a.region, a.full_region
    assert abs(hi - hi_full) < 0.05 * hi_full  # the reduced loop predicts the full one's edge
    # the check can fail: past the full loop's edge it is unstable
    assert np.max(np.linalg.eigvals(full(1.05 * hi_full)).real) > 0


def _smooth_inner(flagship):
    """The flagship's inner loop without clipping (for rotors that may pull)."""
    from workbench.controllers import RotorFailureController

    return RotorFailureController(
        flagship["rf"],
        flagship["K"],
        rate_hz=500.0,
        clipping="none",
        altitude={"kp": 9.0, "kd": 6.0, "ki": 4.0},
    )


def _fd_response(flagship, inner, fidelity, T=3.0, eps=0.02, ka=0.0):
    """Central difference of the world position after a ±ε offset in x, per unit offset."""
    ctl = rp.RotorFailurePositionController(
        inner, kp=2.0, kd=2.5, gamma=0.4, hold=np.zeros(3), tilt_feedback=ka
    )
    x0 = np.tile(flagship["rf"].trim.state, (2, 1))
    x0[0, 0], x0[1, 0] = eps, -eps
    r = simulate(
        flagship["vehicle"].sim_vehicle, ctl, x0, T, dt=1e-3, fidelity=fidelity, decimate=50
    )
    return r.t, (r.x[0, :, :2] - r.x[1, :, :2]) / (2 * eps)


def _linear_response(flagship, t, sign=1.0, ka=0.0):
    """The same from the full linear loop in the spinning frame, mapped back by ψ = r̄ t."""
    rf = flagship["rf"]
    v = flagship["vehicle"].vehicle
    rb = sign * rf.r_bar
    # the physics-rate plant of ideal fidelity: no motor lag, no delay
    A = rp.full_loop_matrix(
        rf.scaled(), flagship["K"], rb, 2.0, 2.5, 0.4, v.drag[0] / v.mass, v.g, tilt_feedback=ka
    )
    n = A.shape[0]
    z0 = np.zeros(n)
    z0[n - 6] = 1.0  # p_b(0) = (1, 0): ψ(0) = 0, the yaw frame is the world frame
    out = []
    for tk in t:
        pb = (expm(A * tk) @ z0)[n - 6 : n - 4]
        c, s = np.cos(rb * tk), np.sin(rb * tk)
        out.append([c * pb[0] - s * pb[1], s * pb[0] + c * pb[1]])
    return np.asarray(out)


def test_linearisation_matches_finite_differences(flagship):
    """With rotors that may pull (no zero-thrust floor, so the closed loop is smooth at the trim)
    the nonlinear closed loop's central difference matches the linear full loop; the same loop
    with the spin direction flipped does not."""
    inner = _smooth_inner(flagship)
    t, fd = _fd_response(
        flagship, inner, Fidelity.ideal(asymmetric_geometry=True, reversible_rotors=True)
    )
    lin = _linear_response(flagship, t)
    err, flipped = (
        np.max(np.abs(fd - lin)),
        np.max(np.abs(fd - _linear_response(flagship, t, sign=-1.0))),
    )
    assert err < 0.02  # per unit offset; the response spans [−0.3, 1]
    assert flipped > 3 * err
    assert fd[-1, 0] < 0.2  # and it does move back


def test_tilt_feedback_linearisation_matches_finite_differences(flagship):
    """The tilt feedback (command a_des + k_a (a_des − a_meas), a_meas from the measured
    quaternion) in the nonlinear loop against its term in the full linear loop: the central
    difference matches the loop with k_a and not the one without."""
    inner = _smooth_inner(flagship)
    fid = Fidelity.ideal(asymmetric_geometry=True, reversible_rotors=True)
    t, fd = _fd_response(flagship, inner, fid, ka=0.5)
    err = np.max(np.abs(fd - _linear_response(flagship, t, ka=0.5)))
    without = np.max(np.abs(fd - _linear_response(flagship, t, ka=0.0)))
    assert err < 0.02 and without > 3 * err


def test_flown_loop_off_the_zero_floor_matches_too(flagship):
    """The flown loop clips the rotor opposite the lost one at zero thrust; on the as-built
    rotors the trim has it at 173 rad/s, off that floor, so a small offset stays linear."""
    rf = flagship["rf"]
    assert rf.trim.state[13 + rf.opposite_rotor - 1] > 150.0
    t, fd = _fd_response(flagship, flagship["inner"](), flagship["ideal"])
    err = np.max(np.abs(fd - _linear_response(flagship, t)))
    assert err < 0.02


def _offset_growth(flagship, kp, kd, fidelity, T=15.0, ka=0.0):
    """Largest horizontal error in 3–6 s and in the last 3 s after a 5 cm offset from the trim
    (PD outer loop)."""
    ctl = rp.RotorFailurePositionController(
        flagship["inner"](), kp=kp, kd=kd, gamma=0.0, hold=np.zeros(3), tilt_feedback=ka
    )
    x0 = flagship["rf"].trim.state[None].copy()
    x0[0, 0] = 0.05
    r = simulate(
        flagship["vehicle"].sim_vehicle, ctl, x0, T, dt=1e-3, fidelity=fidelity, decimate=20
    )
    e = np.linalg.norm(r.x[0, :, :2], axis=-1)
    return e[(r.t >= 3.0) & (r.t < 6.0)].max(), e[r.t >= T - 3.0].max()


def test_outer_gains_are_checked_on_the_plant_ideal_fidelity_flies(flagship):
    """K is shaped on the plant with motor lag and delay; flown without them (ideal fidelity:
    instantaneous motors) its phase lead lifts the world-frame tilt response, and outer gains
    that are stable on the design plant (k_p = 3, k_d = 3.5) are unstable on the bare one. The
    nonlinear flights agree: with those gains an offset at ideal fidelity grows into an
    oscillation, and decays once the motor lag is put back; the design's gains hold both."""
    G, K, rf = flagship["G"], flagship["K"], flagship["rf"]
    v = flagship["vehicle"].vehicle
    drag = v.drag[0] / v.mass
    bare = rf.scaled()
    w = np.linspace(-15, 15, 161)
    peak = lambda plant: np.max(np.abs(rp.tilt_response(plant, K, rf.r_bar, w, rf.scaling.y)[0]))  # noqa: E731
    assert peak(G) < 1.05 and peak(bare) > 1.3

    def abscissa(plant, kp, kd, ka=0.0):
        A = rp.full_loop_matrix(
            plant, K, rf.r_bar, kp, kd, 0.0, drag, v.g, rf.scaling.y, tilt_feedback=ka
        )
        return np.max(np.linalg.eigvals(A[:-2, :-2]).real)

    assert abscissa(G, 3.0, 3.5) < 0 < abscissa(bare, 3.0, 3.5)
    pos = flagship["position"]
    ka = pos.tilt_feedback
    assert abscissa(G, pos.kp, pos.kd, ka) < 0 and abscissa(bare, pos.kp, pos.kd, ka) < 0
    early, late = _offset_growth(flagship, 3.0, 3.5, flagship["ideal"])
    assert late > 1.1 * early
    lagged = Fidelity.ideal(asymmetric_geometry=True, motor_lag=True)
    early, late = _offset_growth(flagship, 3.0, 3.5, lagged)
    assert late < 0.5 * early
    early, late = _offset_growth(flagship, pos.kp, pos.kd, flagship["ideal"], ka=ka)
    assert late < 0.5 * early


def _constant_force_flight(flagship, gamma, F, T=15.0):
    ctl = rp.RotorFailurePositionController(
        flagship["inner"](), kp=2.0, kd=2.5, gamma=gamma, hold=np.zeros(3)
    )
    rf = flagship["rf"]
    r = simulate(
        flagship["vehicle"].sim_vehicle,
        ctl,
        rf.trim.state[None],
        T,
        dt=1e-3,
        fidelity="realistic",
        disturbances=[ConstantWind(list(F), target="wind_force")],
        decimate=20,
        seed=2,
    )
    assert r.ok.all()
    return ctl, r


def test_adaptive_estimate_converges_to_the_force(flagship):
    F = np.array([0.2, -0.1, 0.0])
    m = flagship["vehicle"].vehicle.mass
    ctl, r = _constant_force_flight(flagship, 0.44, F)
    assert np.allclose(ctl.log()["A"][0], -F[:2] / m, rtol=0.03, atol=0.005)
    assert np.linalg.norm(r.x[0, -1, :2]) < 0.01


def test_pd_offset_matches_its_closed_form(flagship):
    F = np.array([0.15, 0.1, 0.0])
    m = flagship["vehicle"].vehicle.mass
    _, r = _constant_force_flight(flagship, 0.0, F, T=10.0)
    want = rp.pd_static_offset(F, m, 2.0)
    tail = r.x[0, r.t >= 7.5, :2].mean(axis=0)
    assert np.allclose(tail, want, rtol=0.05, atol=0.003)
