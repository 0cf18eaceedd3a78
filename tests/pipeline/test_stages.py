"""The real stages on small versions of the designs, checked against independent numbers.

Oracles: closed forms (the spinning-hover trim, the PD's static offset F/(m k_p), the
actuator model's frequency response), the numbers of the studies the designs reproduce
(2529 rad/s against 2500 rad/s), and recomputation from first principles of what the
stages report (σ curves, discrete closed loops, peak sensitivities, disk margins,
ncfmargins, every requirement metric from the SimResult).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pipeline_toys import real, shortened, toy

from workbench.pipeline import (
    DesignErrors,
    _scenarios as scen_mod,
    build_model,
    build_vehicle,
    run_stages,
    run_variant,
    variant_context,
    verify,
    with_changes,
)
from workbench.pipeline._metrics import envelope, per_run_metric, saturated_samples
from workbench.pipeline._spec import ScenarioSpec
from workbench.pipeline.kinds.hinf_loopsyn import certify, reduce_order, synthesise


def resp(sys, w):
    """C (jωI − A)⁻¹ B + D of a continuous state-space system, solved here directly."""
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:
        return D.astype(complex)
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


def sigma_max(f, w):
    """Largest singular value of f(w) at each frequency of ``w``."""
    return np.array([np.linalg.svd(f(x), compute_uv=False)[0] for x in w])


def euler_by_hand(q):
    w, x, y, z = (q[..., i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    return roll, pitch


# ------------------------------------------------------------------ the flagship, once


@pytest.fixture(scope="module")
def flagship():
    d = shortened("flagship", count=4, duration=3.5)
    # the full design's requirement windows (times in the recovery, not fractions of the
    # flight), without the trend metrics, which need the 30 s flight's last third
    reqs = [r.to_plain() for r in real("flagship").requirements if not r.metric.endswith("_trend")]
    d = with_changes(d, {"requirements": reqs})
    v = build_vehicle(d)
    m = build_model(d, v)
    ctx = variant_context(d, "hinf", v, m)
    s = synthesise(ctx)
    r = reduce_order(ctx, s)
    c = certify(ctx, s, r)
    return SimpleNamespace(
        d=d,
        v=v,
        m=m,
        ctx=ctx,
        s=s,
        r=r,
        c=c,
        spec=d.controllers["hinf"],
        results={"synthesis": s, "reduction": r, "certificates": c},
    )


@pytest.fixture(scope="module")
def flagship_flown(flagship):
    f = flagship
    return verify(f.d, f.v, f.m, {"hinf": (f.ctx, f.results)})


def test_spinning_hover_trim_matches_the_closed_form(flagship):
    # the nominal (symmetric) rotors: Lanzon's closed form, the opposite rotor at zero
    veh = flagship.v.vehicle
    m = build_model(with_changes(flagship.d, {"model.geometry": "nominal"}), flagship.v)
    k_f, k_m = veh.rotors[0].k_f, veh.rotors[0].k_m
    r_bar = veh.mass * veh.g * (k_m / k_f) / veh.k_r[2]  # r̄ = m g d / k_r
    assert abs(m.r_bar) == pytest.approx(r_bar, rel=1e-9)
    assert abs(r_bar) == pytest.approx(54.55, abs=0.01)
    pair_speed = math.sqrt(veh.mass * veh.g / 2 / k_f)  # two rotors carry m g
    assert pair_speed == pytest.approx(535.6, abs=0.1)  # the Bebop 2 study: about 536
    speeds = np.sort(m.trim_speeds)
    assert speeds[-1] == pytest.approx(pair_speed, rel=1e-9) and speeds[0] == 0.0
    assert m.failed_rotor == 4 and m.opposite_rotor == 2
    assert m.trim_speeds[3] == 0.0 and m.trim_speeds[1] == 0.0
    (c,) = m.checks()
    assert c.kind == "feasibility" and c.verdict
    assert c.value == pytest.approx(pair_speed / 1475.0, rel=1e-9)
    assert m.feasible and not m.limits_ignored
    # the as-built rotors the flagship is designed on: r̄ from their positions alone, and the
    # opposite rotor carries thrust (about 173 rad/s) because the pair is off the roll axis
    sil = flagship.m
    assert sil.r_bar == pytest.approx(_spin_rate_by_hand(flagship.v.sim_vehicle, True), rel=1e-9)
    assert sil.r_bar == pytest.approx(-48.89, abs=0.01) and m.r_bar < sil.r_bar
    assert sil.trim_speeds[1] == pytest.approx(172.5, abs=0.1) and sil.trim_speeds[3] == 0.0
    assert sil.feasible


def test_crazyflie_trim_is_infeasible_with_the_study_numbers():
    d = real("crazyflie_rotor_failure")
    m = build_model(d, build_vehicle(d))
    (c,) = m.checks()
    need = math.sqrt(0.030 * 9.81 / 2 / 2.3e-8)  # 2529 rad/s
    assert round(need) == 2529
    assert not c.verdict and c.kind == "feasibility"
    assert c.value == pytest.approx(need / 2500.0, rel=1e-6)
    for number in ("2529 rad/s", "2500 rad/s", "29.3 g"):
        assert number in c.explanation
    assert m.feasible is False and m.explanation == c.explanation


def test_paper_design_reports_ignored_limits_and_no_feasibility_check():
    d = real("crazyflie_rotor_failure_paper")
    v = build_vehicle(d)
    m = build_model(d, v)
    assert m.checks() == ()
    assert m.limits_ignored and v.limits_ignored and not m.feasible
    assert "limits ignored" in m.explanation
    assert all(math.isinf(r.omega_max) for r in v.sim_vehicle.rotors)
    assert all(r.omega_max == 2500.0 for r in v.vehicle.rotors)


def test_synthesis_loop_is_stable_and_gamma_is_the_asked_factor(flagship):
    s, spec = flagship.s, flagship.spec
    assert np.all(s.cl_poles.real < 0)
    assert s.gamma == pytest.approx(spec.synthesis.gamma_factor * s.gamma_min, rel=1e-6)
    assert s.method == "loopsyn" and s.order == s.K.nstates
    # the σ curves are those of G and G K
    G = flagship.m.design_plant(spec.rate_hz)
    for i in (50, 150, 250):
        w = s.omega[i]
        np.testing.assert_allclose(
            s.sv_plant[:, i], np.linalg.svd(resp(G, w), compute_uv=False), rtol=1e-8
        )
        L = resp(G, w) @ resp(s.K, w)
        np.testing.assert_allclose(s.sv_loop[:, i], np.linalg.svd(L, compute_uv=False), rtol=1e-7)
    # the lag target G_d = 5/(0.3 s + 1) · 1/(s/50 + 1)² of the design file
    tg = spec.synthesis.target
    assert (tg.gain, tg.tau, tg.rolloff) == (5.0, 0.3, 50.0)
    jw = 1j * s.omega
    np.testing.assert_allclose(
        s.sv_target[0], 5.0 / np.abs((0.3 * jw + 1) * (jw / 50.0 + 1) ** 2), rtol=1e-9
    )


def ncfmargin_by_hand(G, K, w):
    """b(G, K) = 1/‖[I; K](I + G K)⁻¹[I, G]‖∞ (negative feedback), sampled on ``w``."""

    def f(x):
        g, k = resp(G, x), resp(K, x)
        ny, nu = g.shape
        S = np.linalg.inv(np.eye(ny) + g @ k)
        return np.vstack([np.eye(ny), k]) @ S @ np.hstack([np.eye(ny), g])

    return 1.0 / sigma_max(f, w).max()


W_DENSE = np.logspace(-2, 4, 1500)


def test_reduction_is_certified_and_keeps_the_margin(flagship):
    r, spec, s = flagship.r, flagship.spec, flagship.s
    table = {row["order"]: row for row in r.table}
    chosen = table[r.order]
    assert chosen["verdict"] and chosen["stable"]
    assert chosen["b_reduced"] >= spec.reduction.margin_keep * r.b_full * (1 - 1e-9)
    assert all(not table[k]["verdict"] for k in table if k < r.order)
    assert r.K_reduced.nstates == r.order < r.full_order == s.K.nstates
    # the rule of every row: the bound 2Σσ_i of the dropped Hankel singular values below
    # b(G, K), the reduced loop stable and b(G, K_r) >= margin_keep · b(G, K)
    for k, row in table.items():
        assert row["bound"] == pytest.approx(2 * r.hsv[k:].sum(), rel=1e-9, abs=1e-15)
        rule = (
            row["bound"] < r.b_full
            and row["stable"]
            and row["b_reduced"] >= spec.reduction.margin_keep * r.b_full
        )
        assert bool(row["verdict"]) == rule, row
    # b(G, K) and b(G, K_r) recomputed on a frequency grid
    G = s.G
    b_full = ncfmargin_by_hand(G, s.K, W_DENSE)
    assert r.b_full <= b_full * (1 + 1e-6) and r.b_full >= 0.98 * b_full
    b_red = ncfmargin_by_hand(G, r.K_reduced, W_DENSE)
    assert chosen["b_reduced"] <= b_red * (1 + 1e-6) and chosen["b_reduced"] >= 0.98 * b_red
    # Tustin at the variant's rate keeps the low-frequency response
    assert r.K_discrete.dt == pytest.approx(1 / spec.rate_hz) and r.rate_hz == spec.rate_hz
    w = 1.0
    Kc = np.asarray(r.K_reduced(1j * w))
    Kd = np.asarray(r.K_discrete(np.exp(1j * w * r.K_discrete.dt)))
    np.testing.assert_allclose(Kd, Kc, rtol=1e-4, atol=1e-9 * np.abs(Kc).max())


def test_fixed_and_no_reduction(flagship):
    f = flagship
    k = f.r.order - 1
    d = with_changes(
        f.d, {"controllers.hinf.reduction.method": "fixed", "controllers.hinf.reduction.order": k}
    )
    fixed = reduce_order(variant_context(d, "hinf", f.v, f.m), f.s)
    assert fixed.K_reduced.nstates == fixed.order == k and fixed.method == "fixed"
    row = next(x for x in fixed.table if x["order"] == k)
    assert ("NOT certified" in fixed.rule) == (not row["verdict"])
    d = with_changes(f.d, {"controllers.hinf.reduction.method": "none"})
    none = reduce_order(variant_context(d, "hinf", f.v, f.m), f.s)
    assert none.order == none.full_order == f.s.K.nstates == none.K_reduced.nstates


def discrete_loop_by_hand(G, K, dt):
    """State matrix of G (ZOH) in negative feedback with K (Tustin), via scipy."""
    from scipy.signal import cont2discrete

    Ag, Bg, Cg, Dg, _ = cont2discrete(
        tuple(np.asarray(M, float) for M in (G.A, G.B, G.C, G.D)), dt, method="zoh"
    )
    Ak, Bk, Ck, Dk, _ = cont2discrete(
        tuple(np.asarray(M, float) for M in (K.A, K.B, K.C, K.D)), dt, method="bilinear"
    )
    assert np.allclose(Dg, 0.0)
    return np.block([[Ag - Bg @ Dk @ Cg, -Bg @ Ck], [Bk @ Cg, Ak]])


def test_certificates_agree_with_independent_computations(flagship):
    f = flagship
    items = {i["name"].split(":")[0]: i for i in f.c.items}
    G, Kr = f.s.G, f.r.K_reduced
    rho = np.abs(np.linalg.eigvals(discrete_loop_by_hand(G, Kr, 1 / f.spec.rate_hz))).max()
    lyap = items["Lyapunov LMI"]
    assert lyap["verdict"] == bool(rho < 1) and lyap["value"] == pytest.approx(rho, rel=1e-9)
    assert np.abs(f.c.cl_poles_discrete).max() == pytest.approx(rho, rel=1e-9)
    # the certified M_s bound dominates the sampled peak of σ̄((I + G K_r)⁻¹) and is close to it
    peak = sigma_max(lambda w: np.linalg.inv(np.eye(3) + resp(G, w) @ resp(Kr, w)), W_DENSE).max()
    br = items["bounded-real LMI"]
    assert peak * (1 - 1e-6) <= br["value"] <= peak * 1.02
    assert br["verdict"] == (br["value"] <= f.spec.certificates.hinf_max)
    # the ncfmargin item is b(G, K_r)
    b = items["ncfmargin b(G, K_r) of the reduced loop"]
    b_hand = ncfmargin_by_hand(G, Kr, W_DENSE)
    assert b_hand * 0.98 <= b["value"] <= b_hand * (1 + 1e-6)
    # every item is a check of the variant, with the design's limits
    checks = {c.name: c for c in f.c.checks()}
    assert len(checks) == len(f.c.items) == 6
    assert all(c.kind == "certificate" and c.variant == "hinf" for c in checks.values())
    assert (
        checks["ncfmargin b(G, K_r) of the reduced loop"].limit == f.spec.certificates.ncfmargin_min
    )


def test_actuated_design_plant_is_the_scaled_plant_times_motor_lag_and_pade(flagship):
    f = flagship
    m, spec = f.m, f.spec
    assert f.d.model.actuator
    G0, Ga = m.scaled, m.design_plant(spec.rate_hz)
    assert Ga.nstates == G0.nstates + 2 * G0.ninputs == 11  # lag + first-order Padé per input
    assert (Ga.ninputs, Ga.noutputs) == (G0.ninputs, G0.noutputs) == (3, 3)
    assert f.s.K.ninputs == 3 and f.r.K_reduced.noutputs == 3
    tau_m = f.v.vehicle.rotors[0].tau_m
    T = 1.5 / spec.rate_hz
    assert tau_m == pytest.approx(0.0125) and T == pytest.approx(0.003)
    assert m.actuator == {"tau_m": tau_m, "pade_order": 1}
    # dc gain: the actuator has unit gain (the model has no pole at 0: 1e-6 rad/s suffices)
    np.testing.assert_allclose(resp(Ga, 1e-6), resp(G0, 1e-6), rtol=1e-6)
    for w in (3.0, 40.0, 400.0):  # G(jω) · 1/(τ_m jω + 1) · (1 − jωT/2)/(1 + jωT/2)
        a = (1 - 0.5j * w * T) / (1 + 0.5j * w * T) / (1j * w * tau_m + 1)
        np.testing.assert_allclose(resp(Ga, w), resp(G0, w) * a, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(resp(f.s.G, w), resp(Ga, w), rtol=1e-10, atol=1e-14)
    assert "motor lag" in f.s.design_plant and "Padé" in f.s.design_plant
    assert "3 ms" in f.s.design_plant
    # at another rate the delay is another: 1.5 samples at 250 Hz
    G250 = m.design_plant(250.0)
    a = (1 - 0.5j * 40 * 0.006) / (1 + 0.5j * 40 * 0.006) / (1j * 40 * tau_m + 1)
    np.testing.assert_allclose(resp(G250, 40.0), resp(G0, 40.0) * a, rtol=1e-8, atol=1e-12)


def test_certificates_are_computed_on_the_actuated_plant(flagship):
    import control as ct

    f = flagship
    items = {i["name"].split(":")[0]: i for i in f.c.items}
    Kr, Ga, G0 = f.r.K_reduced, f.m.design_plant(f.spec.rate_hz), f.m.scaled
    w = np.logspace(-2, 4, 3000)

    def peak(G):
        return sigma_max(lambda x: np.linalg.inv(np.eye(3) + resp(G, x) @ resp(Kr, x)), w).max()

    peak_act, peak_bare = peak(Ga), peak(G0)
    bound = items["bounded-real LMI"]["value"]
    assert peak_act * (1 - 1e-6) <= bound <= peak_act * 1.02
    assert abs(peak_act - peak_bare) > 0.05 * peak_bare  # the lag and delay matter
    # input disk margins: α = 2/‖S_i − T_i‖∞ = 2/‖2 S_i − I‖∞ with S_i = (I + K_r G)⁻¹
    alpha = (
        2.0
        / sigma_max(
            lambda x: 2 * np.linalg.inv(np.eye(3) + resp(Kr, x) @ resp(Ga, x)) - np.eye(3), w
        ).max()
    )
    multi = items["multiloop disk margin at the plant input"]
    assert alpha * 0.98 <= multi["value"] <= alpha * (1 + 1e-6)
    assert multi["limit"] == f.spec.certificates.disk_margin_multiloop_min
    loops = []
    for i in range(3):  # loop i broken at input i, the others closed
        E = np.delete(np.eye(3), i, 0)
        Li = ct.feedback(Kr * Ga, E.T @ E)
        li = np.asarray(ct.ss(Li)[i, i](1j * w)).ravel()
        loops.append(2.0 / np.max(np.abs((1 - li) / (1 + li))))
    loop = items["loop-at-a-time disk margin at the plant input"]
    assert min(loops) * 0.98 <= loop["value"] <= min(loops) * (1 + 1e-6)
    b_s = items["b(G_s, K_s) of the shaped design"]["value"]
    assert b_s == pytest.approx(1.0 / f.s.result.gamma, rel=0.05)
    assert b_s >= 1.0 / f.s.result.gamma
    assert f.c.margins["plant_states"] == Ga.nstates == 11
    # the same design without the actuator model designs on the scaled plant alone
    d0 = with_changes(f.d, {"model.actuator": False})
    m0 = build_model(d0, build_vehicle(d0))
    assert m0.actuator is None
    assert m0.design_plant(500.0) is m0.scaled and m0.design_plant(500.0).nstates == G0.nstates


def test_the_small_flagship_meets_every_check(flagship, flagship_flown):
    """Feasibility, every certificate and every requirement at both fidelities."""
    f = flagship
    checks = [*f.m.checks(), *f.c.checks(), *flagship_flown.checks()]
    failed = [c for c in checks if not c.verdict]
    assert failed == []
    n_req = sum(len(q.fidelity) for q in f.d.requirements)
    # six requirements (the saturation time twice: the whole flight and after the recovery)
    # at two fidelities
    assert len(flagship_flown.checks()) == n_req == 12


# ------------------------------------------------------------------ initial states


def test_initial_states_are_seeded_and_within_their_ranges(flagship):
    from workbench.dynamics import quat_to_euler

    m = flagship.m
    scen = flagship.d.scenarios["recovery"]
    x0 = scen_mod.initial_states(1, scen, m.trim_state, m.r_bar)
    again = scen_mod.initial_states(1, scen, m.trim_state, m.r_bar)
    other = scen_mod.initial_states(2, scen, m.trim_state, m.r_bar)
    np.testing.assert_array_equal(x0, again)
    assert not np.allclose(x0, other)
    ic = scen.initial_states
    assert x0.shape == (ic.count, 17)
    e = quat_to_euler(x0[:, 6:10])
    assert np.all(np.abs(e[:, :2]) <= ic.attitude) and np.allclose(e[:, 2], 0.0)
    assert np.allclose(np.linalg.norm(x0[:, 6:10], axis=1), 1.0)
    assert np.all(np.abs(x0[:, 10:12]) <= ic.rates)
    assert np.all(np.abs(x0[:, 12] - m.r_bar) <= ic.yaw_rate)
    np.testing.assert_array_equal(x0[:, :6], np.tile(m.trim_state[:6], (ic.count, 1)))
    np.testing.assert_array_equal(x0[:, 13:17], np.tile(m.trim_state[13:17], (ic.count, 1)))


def _scenario(**kw):
    return ScenarioSpec.model_validate({"duration": 5.0, **kw})


def test_position_and_velocity_draws_come_after_the_attitude_draws():
    trim = np.zeros(17)
    trim[6] = 1.0
    ic = {"count": 500, "attitude": 0.1, "rates": 0.5, "yaw_rate": 1.0}
    plain = _scenario(initial_states=ic, reference={"kind": "hold", "position": [0, 0, 1.0]})
    moved = _scenario(
        initial_states={**ic, "position": 0.05, "velocity": 0.2},
        reference={"kind": "hold", "position": [0, 0, 1.0]},
    )
    a = scen_mod.initial_states(4, plain, trim, 0.0)
    b = scen_mod.initial_states(4, moved, trim, 0.0)
    np.testing.assert_array_equal(a[:, 6:], b[:, 6:])  # the same attitude and rates
    np.testing.assert_array_equal(a[:, :3], np.tile([0, 0, 1.0], (500, 1)))  # at the start
    assert np.all(np.abs(b[:, :3] - [0, 0, 1.0]) <= 0.05) and np.all(np.abs(b[:, 3:6]) <= 0.2)
    assert np.abs(b[:, :3] - [0, 0, 1.0]).max() > 0.04  # the range is used
    assert np.all(a[:, 3:6] == 0.0)


def test_normal_initial_states_have_the_asked_standard_deviation():
    trim = np.zeros(17)
    trim[6] = 1.0
    sc = _scenario(
        initial_states={"count": 4000, "distribution": "normal", "rates": 0.5, "yaw_rate": 2.0}
    )
    x0 = scen_mod.initial_states(0, sc, trim, 10.0)
    assert np.std(x0[:, 10:12]) == pytest.approx(0.5, rel=0.05)
    assert np.std(x0[:, 12]) == pytest.approx(2.0, rel=0.05)
    assert np.mean(x0[:, 12]) == pytest.approx(10.0, abs=0.15)
    assert np.abs(x0[:, 12] - 10.0).max() > 2.0  # not clipped to ±a


# ------------------------------------------------------------------ verification


def _spin_rate_by_hand(vehicle, sil, failed=4):
    """r̄ of the spinning hover after losing rotor ``failed``, from the rotor positions alone:
    the three remaining thrusts give u_f = m g and no roll or pitch moment, their reaction
    torques sum to τ_r, and k_r r̄ = τ_r."""
    rotors = vehicle.sil_rotors if sil else vehicle.rotors
    rem = [i for i in range(4) if i != failed - 1]
    P = np.array([rotors[i].position for i in rem])
    A = np.vstack([np.ones(3), P[:, 1], -P[:, 0]])
    F = np.linalg.solve(A, [vehicle.mass * vehicle.g, 0.0, 0.0])
    tau_r = sum(rotors[i].spin * rotors[i].k_m / rotors[i].k_f * f for i, f in zip(rem, F))
    return tau_r / vehicle.k_r[2]


def test_verification_metrics_cross_checked_against_the_sim_results(flagship, flagship_flown):
    d, m = flagship.d, flagship.m
    ver = flagship_flown
    assert set(ver.results) == {("hinf", "recovery", f) for f in ("ideal", "realistic")}
    reqs = {}
    for q in d.requirements:  # the first requirement on a metric sets its stored window
        reqs.setdefault(q.metric, q)
    for (vn, sn, fid), res in ver.results.items():
        pre = f"{vn}/{sn}/{fid}"
        roll, pitch = euler_by_hand(res.x[..., 6:10])
        tilt = np.maximum(np.abs(roll), np.abs(pitch))
        sil = fid == "realistic" or d.model.geometry == "sil"

        def worst(sig, after, _res=res):
            mask = _res.valid & (_res.t >= after)[None]
            return np.where(mask, sig, 0.0).max(axis=1)

        expect = {
            "max_abs_roll_pitch": worst(tilt, reqs["max_abs_roll_pitch"].after),
            # against the spin rate of the plant flown (the as-built rotors at realistic
            # fidelity, and at ideal fidelity too when the design is on them)
            "max_yaw_rate_error": worst(
                np.abs(res.x[..., 12] - _spin_rate_by_hand(flagship.v.sim_vehicle, sil)),
                reqs["max_yaw_rate_error"].after,
            ),
            # the hold reference of a rotor-failure model: the trim altitude
            "max_altitude_error": worst(np.abs(res.x[..., 2] - m.trim_state[2]), 0.0),
            "diverged_fraction": (~res.ok).astype(float),
        }
        dt_log = res.t[1] - res.t[0]
        nr = 4
        working = np.array([True, True, True, False])
        cmd = res.u_cmd[..., :nr]
        at_limit = (cmd >= res.u_max[:nr] * (1 - 1e-9)) | (cmd <= 0.0)  # top speed or zero
        sat = (at_limit & working).any(axis=-1)
        expect["max_saturation_time"] = (sat & res.valid).sum(axis=1) * dt_log
        assert res.ok.all()
        for name, e in expect.items():
            np.testing.assert_allclose(
                ver.data[f"{pre}/metric/{name}"], e, rtol=1e-12, atol=1e-15, err_msg=name
            )
            (c,) = [
                c
                for c in ver.checks()
                if (c.variant, c.scenario, c.fidelity) == (vn, sn, fid)
                and c.name.split(" after")[0] == name
                and c.after == reqs[name].after
            ]
            value = e.mean() if name == "diverged_fraction" else e.max()
            assert c.value == pytest.approx(value, rel=1e-12, abs=1e-15)
            assert c.verdict == (value <= c.limit) and c.limit == reqs[name].max
            assert c.kind == "requirement" and c.metric == name
            assert c.after == reqs[name].after
        np.testing.assert_allclose(
            ver.data[f"{pre}/ref_position"], np.tile(m.trim_state[:3], (res.t.size, 1))
        )
        # the envelope brackets every run
        env = ver.data[f"{pre}/env/tilt"]
        assert env.shape == (5, res.t.size)
        assert np.all(env[0] <= tilt.min(axis=0) + 1e-12)
        assert np.all(env[4] >= tilt.max(axis=0) - 1e-12)
        flight = ver.flight(vn, sn, fid)
        assert flight.n == 4 and flight.outcomes == {"ok": 4}
        assert flight.metrics["max_abs_roll_pitch"] == pytest.approx(
            expect["max_abs_roll_pitch"].max()
        )


def test_verification_is_seeded(flagship, flagship_flown):
    f = flagship
    again = verify(f.d, f.v, f.m, {"hinf": (f.ctx, f.results)})
    assert set(again.data) == set(flagship_flown.data)
    for k, a in flagship_flown.data.items():
        np.testing.assert_array_equal(a, again.data[k], err_msg=k)


def test_a_partial_fault_of_a_scenario_reaches_the_simulator(flagship):
    f = flagship
    ideal = {
        "simulation.fidelity": ["ideal"],
        "requirements": [{**q.to_plain(), "fidelity": ["ideal"]} for q in f.d.requirements],
    }
    clean = with_changes(f.d, ideal)
    faulty = with_changes(
        f.d,
        {
            **ideal,
            "scenarios.recovery.faults": [
                {"kind": "partial", "rotor": 1, "effectiveness": 0.8, "at": 0.5}
            ],
        },
    )
    a = verify(faulty, f.v, f.m, {"hinf": (variant_context(faulty, "hinf", f.v, f.m), f.results)})
    b = verify(clean, f.v, f.m, {"hinf": (variant_context(clean, "hinf", f.v, f.m), f.results)})
    ra, rb = a.results[("hinf", "recovery", "ideal")], b.results[("hinf", "recovery", "ideal")]
    k = int(np.searchsorted(ra.t, 0.5))
    np.testing.assert_array_equal(ra.x[:, :k], rb.x[:, :k])  # identical before the fault
    assert np.abs(ra.x[:, -1, 13] - rb.x[:, -1, 13]).max() > 1.0  # rotor 1 works harder after
    # the report's sentence on the scenario, from the saved design alone, names the fault
    from workbench.report._prose import scenario_setup

    assert "partial at 0.5 s" in scenario_setup(faulty.to_dict(), "recovery", f.m.to_dict())


def test_paper_design_as_in_the_paper_meets_its_requirements_at_ideal_fidelity():
    # "as in the paper": no speed limits and rotors that can pull. With them the paper's loop
    # settles the tilt and holds the spin rate; realistic fidelity keeps the zero-thrust floor
    d = shortened("crazyflie_rotor_failure_paper", count=6)
    spec = d.controllers["hinf"]
    assert d.vehicle.reversible_rotors and spec.inner_loop.clipping == "none"
    v = build_vehicle(d)
    m = build_model(d, v)
    ctx = variant_context(d, "hinf", v, m)
    s = synthesise(ctx)
    r = reduce_order(ctx, s)
    vr = verify(d, v, m, {"hinf": (ctx, {"synthesis": s, "reduction": r})})
    res = vr.results[("hinf", "recovery", "ideal")]
    o = m.opposite_rotor - 1
    assert res.u_cmd[..., o].min() < 0.0  # the opposite rotor is commanded to pull
    checks = {c.name: c for c in vr.checks() if c.fidelity == "ideal"}
    assert len(checks) == 4 and all(c.verdict for c in checks.values()), checks
    assert checks["max_abs_roll_pitch after 1 s"].value < 0.035
    assert checks["max_yaw_rate_error after 2 s"].value < 5.0
    # realistic fidelity keeps the zero-thrust floor: the opposite rotor only pushes there
    assert vr.results[("hinf", "recovery", "realistic")].x[..., 13 + o].min() >= 0.0
    # the report says so, from the saved design alone
    from workbench.report._prose import verification_notes

    assert any(
        "rotors that can pull (negative thrust)" in n and "physically impossible" in n
        for n in verification_notes(d.to_dict(), m.to_dict())
    )
    # and the opposite rotor's time at zero is a number of the flight, not a sentence
    q = vr.flight("hinf", "recovery", "realistic").quantities
    assert 0.0 <= q["opposite_rotor_zero_fraction"] <= 1.0


# ------------------------------------------------------------------ the wind design


@pytest.fixture(scope="module")
def wind():
    d = shortened("crazyflie_wind_pd", count=3)
    assert {s.duration for s in d.scenarios.values()} == {15.0}
    v = build_vehicle(d)
    m = build_model(d, v)
    variants = {}
    for name in d.controllers:
        ctx = variant_context(d, name, v, m)
        variants[name] = (ctx, run_variant(ctx))
    ver = verify(d, v, m, variants)
    return SimpleNamespace(d=d, v=v, m=m, variants=variants, ver=ver)


def test_every_variant_flies_every_scenario_at_every_fidelity(wind):
    ver, d = wind.ver, wind.d
    expect = {(v, s, f) for v in d.controllers for s in d.scenarios for f in d.simulation.fidelity}
    assert len(expect) == 8
    assert {(f.variant, f.scenario, f.fidelity) for f in ver.flights} == expect
    assert len(ver.flights) == 8 and set(ver.results) == expect
    assert {tuple(k.split("/")[:3]) for k in ver.data} == expect
    assert set(ver.variants) == {"pd", "adaptive"} and set(ver.scenarios) == {"step", "hold"}


def test_both_variants_fly_the_same_initial_states(wind):
    d, m = wind.d, wind.m
    for sn, scen in d.scenarios.items():
        x0 = scen_mod.initial_states(d.simulation.seed, scen, m.trim_state, m.r_bar)
        for fid in d.simulation.fidelity:
            pd, ad = (wind.ver.results[(vn, sn, fid)].x[:, 0] for vn in ("pd", "adaptive"))
            np.testing.assert_array_equal(pd, ad)
            np.testing.assert_allclose(pd, x0, rtol=0, atol=1e-15)  # (the quaternion normalised)


def static_offset_by_hand(res, p_ref):
    """Mean over the runs and the last quarter of the flight of p − p_ref."""
    tail = res.t >= 0.75 * res.t[-1]
    return (res.x[:, tail, :3] - p_ref[tail][None]).mean(axis=(0, 1))


def test_the_pd_static_offset_is_f_over_m_kp(wind):
    d, ver = wind.d, wind.ver
    mass = 0.030
    assert wind.v.mass == mass
    kp = d.controllers["pd"].kp_pos
    gains = wind.variants["pd"][1]["gains"]
    np.testing.assert_allclose(gains.static_offset_per_newton, [1 / (mass * k) for k in kp])
    preds = [c for c in ver.checks() if c.kind == "prediction"]
    assert len(preds) == 2 * 2 * 2  # x and y, two scenarios, two fidelities; PD only
    assert all(c.variant == "pd" for c in preds)
    for sn, scen in d.scenarios.items():
        F = np.asarray(scen.wind.force)
        expect = F / (mass * np.asarray(kp))  # (0.1667, 0.0833, 0) m
        np.testing.assert_allclose(expect[:2], [0.02 / 0.12, 0.01 / 0.12])
        for fid in d.simulation.fidelity:
            res = ver.results[("pd", sn, fid)]
            p_ref = ver.data[f"pd/{sn}/{fid}/ref_position"]
            err = static_offset_by_hand(res, p_ref)
            for i, axis in enumerate("xy"):
                (c,) = [
                    c
                    for c in preds
                    if (c.scenario, c.fidelity) == (sn, fid)
                    and c.name == f"static offset in {axis} = F/(m k_p)"
                ]
                assert c.verdict, c
                assert c.limit == pytest.approx(expect[i], rel=1e-9)
                assert c.value == pytest.approx(err[i], rel=1e-9)
                assert abs(err[i] - expect[i]) <= 0.1 * expect[i] + 0.005


def test_the_adaptive_terms_remove_the_offset_and_the_pd_keeps_it(wind):
    d, ver = wind.d, wind.ver
    for sn in d.scenarios:
        for fid in d.simulation.fidelity:
            late = {}
            for vn in ("pd", "adaptive"):
                res = ver.results[(vn, sn, fid)]
                p_ref = ver.data[f"{vn}/{sn}/{fid}/ref_position"]
                err = np.linalg.norm(res.x[..., :3] - p_ref[None], axis=-1)
                late[vn] = np.where(res.valid & (res.t >= 10.0)[None], err, 0.0).max()
            assert late["adaptive"] < 0.03, (sn, fid, late)
            assert late["pd"] > 0.15, (sn, fid, late)
    reqs = [c for c in ver.checks() if c.name == "max_position_error after 10 s"]
    assert len(reqs) == 4 and {c.variant for c in reqs} == {"adaptive"}  # variants = [...]
    assert all(c.verdict for c in reqs)
    assert all(c.verdict for c in ver.checks())


def test_the_adaptive_gain_is_the_analysed_choice_inside_the_stability_region(wind):
    """γ = 1.77 1/s³, the region ends at 11.97 (the study's numbers).

    Independent check of the region: the outer loop alone, s³ + k_d s² + k_p s + γ (the
    attitude loop taken as instantaneous), is stable for γ < k_d k_p = 12 (Routh); the
    attitude loop is fast, so the exact region ends close to it.
    """
    ad = wind.variants["adaptive"][1]["gains"].adaptive
    spec = wind.d.controllers["adaptive"]
    kp, kd = spec.kp_pos[0], spec.kd_pos[0]
    assert kd * kp == 12.0
    for a in ad["analysis"]:
        assert a["gamma"] == pytest.approx(1.77, abs=0.005) and a["stable"]
        assert a["gamma_max"] == pytest.approx(11.97, abs=0.005)
        assert a["gamma_max"] == pytest.approx(kd * kp, rel=0.01)
        assert 0 < a["gamma"] < a["gamma_max"] and a["decay_rate"] > 0
    for g, stable in ((11.0, True), (13.0, False)):
        assert (np.roots([1.0, kd, kp, g]).real.max() < 0) == stable
    np.testing.assert_allclose(ad["gamma"], [a["gamma"] for a in ad["analysis"]])
    assert ad["gamma_choice"] == "auto" and ad["injection"] == "acceleration"


def test_a_flight_does_not_depend_on_what_was_flown_before():
    """A variant's controller is flown in several scenarios and fidelities: no state leaks."""
    d = shortened("crazyflie_wind_pd", count=2, duration=1.5)
    only = with_changes(
        d,
        {
            "scenarios": {"hold": d.scenarios["hold"].to_plain()},
            "simulation.fidelity": ["realistic"],
            "requirements": [{**q.to_plain(), "fidelity": ["realistic"]} for q in d.requirements],
        },
    )
    v = build_vehicle(d)
    m = build_model(d, v)

    def fly(design):
        ctx = variant_context(design, "adaptive", v, m)
        return verify(design, v, m, {"adaptive": (ctx, run_variant(ctx))})

    both, alone = fly(d), fly(only)
    key = ("adaptive", "hold", "realistic")
    np.testing.assert_array_equal(both.results[key].x, alone.results[key].x)


# ------------------------------------------------------------------ the sensors of a design


def test_zero_position_and_velocity_noise_means_none():
    """``simulation.noise.position = velocity = 0`` flies without position or velocity noise.

    (Their defaults are the simulator's motion-capture-like 1 mm and 1 cm/s, stated in the
    resolved design; zero must mean zero.)"""
    d = with_changes(
        toy(),
        {
            "simulation.fidelity": ["realistic"],
            "requirements": [],
            "simulation.noise.position": 0.0,
            "simulation.noise.velocity": 0.0,
        },
    )
    v = build_vehicle(d)
    m = build_model(d, v)

    def fly(design):
        ctx = variant_context(design, "pd", v, m)
        return verify(design, v, m, {"pd": (ctx, run_variant(ctx))}).results[
            ("pd", "hold", "realistic")
        ]

    exact = fly(d)
    assert d.simulation.noise.position == 0.0 and d.simulation.noise.velocity == 0.0
    # a velocity noise of 1e-300 m/s changes nothing a float can hold
    tiny = fly(with_changes(d, {"simulation.noise.velocity": 1e-300}))
    np.testing.assert_allclose(exact.x, tiny.x, rtol=0, atol=1e-9)


def test_a_physics_rate_the_check_accepts_is_one_the_simulator_flies():
    """A physics rate that ``workbench check`` accepts is one the simulator can fly.

    Either the check refuses it (naming ``simulation.physics_hz``) or the flights run.
    """
    try:  # the controllers run at 500 Hz, a divisor of the physics rate
        d = with_changes(toy(), {"simulation.physics_hz": 500.0})
    except DesignErrors as exc:
        assert [e.path for e in exc.errors] == ["simulation.physics_hz"]
        return
    records, _, code = run_stages(d)
    errors = {r.name: r.error for r in records if r.status != "ok"}
    assert errors == {} and code == 0


# ------------------------------------------------------------------ scenario references


def _ref(reference, trim=(0.0, 0.0, 0.0)):
    return scen_mod.reference_function(_scenario(reference=reference), trim)


def test_min_jerk_legs_rest_at_every_waypoint_and_integrate_to_the_position():
    pts = [[0.0, 0.0, 1.0], [1.0, -0.5, 1.5], [1.0, 1.0, 0.5]]
    durs = [2.0, 1.5]
    stop = 0.5
    f = _ref({"kind": "min_jerk", "points": pts, "durations": durs, "stop": stop})
    t = np.linspace(0.0, 5.0, 50001)
    r = np.array([f(x) for x in t])
    p, v, a = r[:, :3], r[:, 3:6], r[:, 6:9]
    dt = t[1] - t[0]
    # continuous position: no jump between neighbouring samples beyond v dt
    assert np.abs(np.diff(p, axis=0)).max() <= np.abs(v).max() * dt * 1.01 + 1e-12
    # v is the derivative of p and a of v (central differences), everywhere
    np.testing.assert_allclose(np.gradient(p, dt, axis=0)[1:-1], v[1:-1], atol=1e-3)
    np.testing.assert_allclose(np.gradient(v, dt, axis=0)[1:-1], a[1:-1], atol=2e-2)
    # at rest with zero acceleration at each waypoint; the stop holds the waypoint
    ends = [0.0, 2.0, 2.0 + stop, 2.0 + stop + 1.5, 5.0]
    at = [pts[0], pts[1], pts[1], pts[2], pts[2]]
    for te, pe in zip(ends, at):
        re_ = f(te)
        np.testing.assert_allclose(re_[:3], pe, atol=1e-12)
        np.testing.assert_allclose(re_[3:9], 0.0, atol=1e-12)
    mid = np.array([f(x) for x in np.linspace(2.0, 2.0 + stop, 7)])
    np.testing.assert_allclose(mid[:, :3], np.tile(pts[1], (7, 1)), atol=1e-12)
    # the integral of the velocity over each leg is the leg's displacement (trapezoid rule)
    for t0, t1, pa, pb in ((0.0, 2.0, pts[0], pts[1]), (2.5, 4.0, pts[1], pts[2])):
        k = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
        disp = np.trapezoid(v[k], t[k], axis=0)
        np.testing.assert_allclose(disp, np.subtract(pb, pa), atol=1e-6)
        # and the minimum-jerk peak speed is 15/8 of the mean speed
        peak = np.linalg.norm(v[k], axis=1).max()
        mean = np.linalg.norm(np.subtract(pb, pa)) / (t1 - t0)
        assert peak == pytest.approx(15 / 8 * mean, rel=1e-4)


def test_waypoints_fly_straight_legs_at_constant_speed():
    pts = [[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [2.0, 3.0, 1.0]]
    f = _ref({"kind": "waypoints", "points": pts, "durations": [1.0, 2.0]})
    for t in (0.1, 0.5, 0.9):
        np.testing.assert_allclose(f(t)[:3], [2.0 * t, 0.0, 1.0])
        np.testing.assert_allclose(f(t)[3:6], [2.0, 0.0, 0.0])
    for t in (1.2, 2.0, 2.9):
        np.testing.assert_allclose(f(t)[:3], [2.0, 1.5 * (t - 1.0), 1.0])
        np.testing.assert_allclose(f(t)[3:6], [0.0, 1.5, 0.0])
    for t in (3.0, 4.0, 5.0):  # held at the last point
        np.testing.assert_allclose(f(t)[:3], pts[-1])
        np.testing.assert_allclose(f(t)[3:], 0.0)


def test_step_and_schedule_hold_their_values():
    f = _ref(
        {"kind": "step", "start": [0.0, 0.0, 1.0], "target": [1.0, 0.0, 1.0], "at": 1.0, "yaw": 0.3}
    )
    for t in (0.0, 0.5, 0.999):
        np.testing.assert_array_equal(f(t)[:3], [0.0, 0.0, 1.0])
        assert f(t)[9] == 0.0
    for t in (1.0, 3.0, 5.0):
        np.testing.assert_array_equal(f(t)[:3], [1.0, 0.0, 1.0])
        assert f(t)[9] == 0.3
    assert all(np.all(f(t)[3:9] == 0.0) for t in (0.5, 1.0, 4.0))
    g = _ref(
        {
            "kind": "schedule",
            "times": [0.0, 1.0, 2.5],
            "positions": [[0, 0, 1], [1, 0, 1], [1, 1, 2]],
            "yaws": [0.0, 0.5, -0.5],
        }
    )
    for t, p, yaw in (
        (0.0, [0, 0, 1], 0.0),
        (0.99, [0, 0, 1], 0.0),
        (1.0, [1, 0, 1], 0.5),
        (2.49, [1, 0, 1], 0.5),
        (2.5, [1, 1, 2], -0.5),
        (5.0, [1, 1, 2], -0.5),
    ):
        np.testing.assert_array_equal(g(t)[:3], p)
        assert g(t)[9] == yaw and np.all(g(t)[3:9] == 0.0)
    h = _ref({"kind": "hold"}, trim=(0.5, 0.25, 2.0))
    np.testing.assert_array_equal(h(3.0)[:3], [0.5, 0.25, 2.0])
    np.testing.assert_array_equal(_ref({"kind": "hold", "position": [1, 2, 3]})(0.0)[:3], [1, 2, 3])


# ------------------------------------------------------------------ metric definitions


def _metric(name, mutate=None, after=0.0):
    """The metric on two runs of 6 samples (0.1 s apart) at the trim, after ``mutate(args)``."""
    t = np.arange(6) * 0.1
    n = 2
    x = np.zeros((n, 6, 17))
    x[..., 6] = 1.0  # identity quaternion
    x[..., 12] = 50.0
    args = dict(
        t=t,
        x=x,
        u_cmd=np.zeros((n, 6, 4)),
        valid=np.ones((n, 6), bool),
        ok=np.ones(n, bool),
        u_max=np.full(4, 100.0),
        r_trim=50.0,
        working=np.array([True, True, True, False]),
    )
    if mutate is not None:
        mutate(args)
    return per_run_metric(name, after=after, **args)


def test_saturation_time_counts_samples_of_working_rotors_at_their_limit():
    def sat(a):
        a["u_cmd"][:] = 50.0  # inside (0, 100)
        a["u_cmd"][0, 1:4, 0] = 100.0  # 3 samples of rotor 1 at the limit
        a["u_cmd"][1, :, 3] = 150.0  # the lost rotor does not count

    np.testing.assert_allclose(_metric("max_saturation_time", sat), [0.3, 0.0])
    np.testing.assert_allclose(_metric("max_saturation_time", sat, after=0.25), [0.1, 0.0])


def test_saturation_time_counts_the_zero_floor_and_the_top_speed():
    """A synthetic history with a known time at each limit: 1 kHz log over 1 s, rotor 1 at
    its top speed on [0.1, 0.3), rotor 2 at zero on [0.2, 0.6) (overlapping rotor 1 on
    [0.2, 0.3)), the lost rotor 4 at zero all the time; run 2 only at the zero floor, with
    commands below it (clipped by the plant) counted too."""
    t = np.arange(1000) * 1e-3
    n = 2
    x = np.zeros((n, t.size, 17))
    x[..., 6] = 1.0
    u = np.full((n, t.size, 4), 500.0)
    u[..., 3] = 0.0  # lost
    u[0, (t >= 0.1 - 1e-9) & (t < 0.3 - 1e-9), 0] = 1000.0
    u[0, (t >= 0.2 - 1e-9) & (t < 0.6 - 1e-9), 1] = 0.0
    u[1, (t >= 0.5 - 1e-9) & (t < 0.75 - 1e-9), 2] = -3.0
    args = dict(
        t=t,
        x=x,
        u_cmd=u,
        valid=np.ones((n, t.size), bool),
        ok=np.ones(n, bool),
        u_max=np.full(4, 1000.0),
        u_min=np.zeros(4),
        r_trim=0.0,
        working=np.array([True, True, True, False]),
    )
    # time during which some working rotor is at a limit: [0.1, 0.6) and [0.5, 0.75)
    np.testing.assert_allclose(per_run_metric("max_saturation_time", **args), [0.5, 0.25])
    np.testing.assert_allclose(
        per_run_metric("max_saturation_time", after=0.25, **args), [0.35, 0.25]
    )
    # only the top speed counted (the old definition) would give [0.2, 0]
    sat = saturated_samples(u, args["u_min"], args["u_max"], args["working"])
    assert sat.shape == (n, t.size, 4) and not sat[..., 3].any()
    np.testing.assert_allclose(sat.sum(axis=1) * 1e-3, [[0.2, 0.4, 0, 0], [0, 0, 0.25, 0]])
    # a lower limit above zero (a rotor with an idle speed) counts at that limit
    args["u_min"] = np.full(4, 500.0)
    assert per_run_metric("max_saturation_time", **args)[0] == pytest.approx(1.0)


def test_trend_metrics_fail_while_the_error_still_grows():
    """|r − r̄| growing by 0.05 rad/s per s to the end gives a slope of 0.05 rad/s²; one that
    settled (exponential, time constant 2 s, over 30 s) gives about 0; noise on top of a
    constant error stays small."""
    t = np.arange(3001) * 0.01
    n = 3
    x = np.zeros((n, t.size, 17))
    x[..., 6] = 1.0
    rng = np.random.default_rng(0)
    r_bar = -48.9
    x[0, :, 12] = r_bar + 0.5 + 0.05 * t
    x[1, :, 12] = r_bar + 3.0 * np.exp(-t / 2.0)
    x[2, :, 12] = r_bar - 1.0 + 0.2 * rng.standard_normal(t.size)
    x[0, :, 2] = 0.01 * t  # altitude drifting at 1 cm/s
    args = dict(
        t=t,
        x=x,
        u_cmd=np.full((n, t.size, 4), 500.0),
        valid=np.ones((n, t.size), bool),
        ok=np.array([True, True, True]),
        u_max=np.full(4, 1000.0),
        r_trim=r_bar,
        working=np.ones(4, bool),
    )
    yaw = per_run_metric("yaw_rate_error_trend", **args)
    assert yaw[0] == pytest.approx(0.05, rel=0.02)
    assert abs(yaw[1]) < 1e-3
    # the peaks of white noise (σ 0.2 rad/s) per 1 s window scatter by about 0.1 rad/s:
    # over the last 10 s that leaves slopes of order 0.01 rad/s², well below the growth
    assert abs(yaw[2]) < 0.03
    alt = per_run_metric("altitude_error_trend", **args)
    assert alt[0] == pytest.approx(0.01, rel=0.05) and abs(alt[1]) < 1e-12
    args["ok"] = np.array([True, False, True])
    assert np.isinf(per_run_metric("yaw_rate_error_trend", **args)[1])


def test_max_metrics_respect_after_and_count_unfinished_runs_as_inf():
    def yaw(a):
        a["x"][0, :, 12] = 50.0 + np.array([9, 0, 1, 2, 0, 0])
        a["x"][1, :, 12] = 50.0 - 3.0
        a["ok"] = np.array([True, False])

    out = _metric("max_yaw_rate_error", yaw, after=0.2)
    assert out[0] == pytest.approx(2.0) and math.isinf(out[1])
    np.testing.assert_array_equal(_metric("diverged_fraction", yaw), [0.0, 1.0])


P_REF = np.column_stack([np.zeros(6), np.zeros(6), np.r_[0.0, 0.0, 1.0, 1.0, 1.0, 1.0]])
RUN0 = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.3, 0.4, 0.0],
        [0.0, 0.0, 0.5],
        [0.0, 0.1, 1.0],
        [0.0, 0.0, 1.2],
        [0.06, 0.08, 1.0],
    ]
)


def _positions(a):
    a["x"][0, :, :3] = RUN0
    a["x"][1, :, :3] = P_REF + [0.01, 0.0, 0.0]
    a["p_ref"] = P_REF


def test_position_metrics_against_a_hand_computation():
    # run 0: ‖p − p_ref‖ = 0, 0.5, 0.5, 0.1, 0.2, 0.1 at t = 0, 0.1, …, 0.5
    # run 1: 0.01 everywhere
    e0 = np.array([0.0, 0.5, 0.5, 0.1, 0.2, 0.1])
    np.testing.assert_allclose(np.linalg.norm(RUN0 - P_REF, axis=1), e0, atol=1e-15)
    np.testing.assert_allclose(_metric("max_position_error", _positions), [0.5, 0.01])
    np.testing.assert_allclose(_metric("max_position_error", _positions, after=0.25), [0.2, 0.01])
    np.testing.assert_allclose(_metric("final_position_error", _positions), [0.1, 0.01])
    rms_all = math.sqrt((0.25 + 0.25 + 0.01 + 0.04 + 0.01) / 6)
    rms_late = math.sqrt((0.01 + 0.04 + 0.01) / 3)
    np.testing.assert_allclose(_metric("rms_position_error", _positions), [rms_all, 0.01])
    np.testing.assert_allclose(
        _metric("rms_position_error", _positions, after=0.25), [rms_late, 0.01]
    )
    # the altitude error is |z − z_ref|: 0, 0, 0.5, 0, 0.2, 0
    np.testing.assert_allclose(_metric("max_altitude_error", _positions), [0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        _metric("max_altitude_error", _positions, after=0.35), [0.2, 0.0], atol=1e-15
    )


def test_position_metrics_count_an_unfinished_run_as_inf_and_default_to_the_start():
    def stopped(a):
        _positions(a)
        a["ok"] = np.array([True, False])
        a["valid"][1, 3:] = False

    for name in ("max_position_error", "final_position_error", "rms_position_error"):
        out = _metric(name, stopped)
        assert math.isfinite(out[0]) and math.isinf(out[1]), name

    def no_ref(a):
        _positions(a)
        del a["p_ref"]

    # without a reference the start position is the reference: run 1 is 0.01 off P_REF's
    # start and follows P_REF, so its largest distance from its own start is 1.0
    np.testing.assert_allclose(_metric("max_position_error", no_ref), [1.2, 1.0])


def test_envelope_quantiles_ignore_invalid_samples():
    sig = np.array([[1.0, 2.0], [3.0, 100.0]])
    valid = np.array([[True, True], [True, False]])
    env = envelope(sig, valid)
    np.testing.assert_allclose(env[:, 1], 2.0)
    np.testing.assert_allclose(env[[0, 2, 4], 0], [1.0, 2.0, 3.0])


def test_verification_notes_state_the_opposite_rotors_trim(flagship):
    from workbench.report._prose import verification_notes

    # designed on the as-built rotors, the opposite rotor carries thrust in the trim
    (note,) = verification_notes(flagship.d.to_plain(), flagship.m.to_dict())
    assert "(2) turns at 173 rad/s in the trim" in note
    # on the nominal rotors it carries none
    nominal = build_model(with_changes(flagship.d, {"model.geometry": "nominal"}), flagship.v)
    (note,) = verification_notes(flagship.d.to_plain(), nominal.to_dict())
    assert "(2) carries no thrust at the trim" in note


def test_geometry_and_rolloff_are_checked_where_they_apply():
    with pytest.raises(DesignErrors, match="only a rotor_failure model is designed"):
        with_changes(real("bebop2_hover_hinf"), {"model.geometry": "sil"})
    flag = real("flagship")
    with pytest.raises(DesignErrors, match="rolloff belongs to kind = 'pid' or 'lag'"):
        with_changes(
            flag,
            {
                "controllers.hinf.synthesis.target": {
                    "kind": "integrator",
                    "crossover": 10.0,
                    "rolloff": 50.0,
                }
            },
        )
    with pytest.raises(DesignErrors, match="corners belong to kind = 'pid'"):
        with_changes(flag, {"controllers.hinf.synthesis.target.corners": [1.0]})


def test_envelope_equals_nanquantile_over_valid_samples():
    # columns with every run valid take np.quantile, the others np.nanquantile: the same
    # numbers as np.nanquantile over the valid samples of every column (the former code)
    rng = np.random.default_rng(3)
    sig = rng.standard_normal((37, 400))
    valid = rng.random((37, 400)) > 0.02
    valid[:, 5] = False  # a column no run reached: zeros
    valid[:30, 9] = False
    got = envelope(sig, valid)
    ref = np.where(valid, sig, np.nan)
    ref[:, 5] = 0.0
    want = np.nanquantile(ref, (0.0, 0.05, 0.5, 0.95, 1.0), axis=0)
    np.testing.assert_array_equal(got, want)
    assert np.all(got[:, 5] == 0.0)
    assert got[0, 9] == sig[30:, 9].min() and got[4, 9] == sig[30:, 9].max()


def test_verification_in_threads_flies_the_same_numbers(flagship, flagship_flown, monkeypatch):
    # the flights of the stage overlap in threads, each on its own copy of the controller;
    # one after the other on the one controller they give the same arrays
    from workbench.errors import SpecError
    from workbench.pipeline._stages import flight_threads

    f = flagship
    monkeypatch.setenv("WORKBENCH_SIM_THREADS", "1")
    assert flight_threads(4) == 1
    serial = verify(f.d, f.v, f.m, {"hinf": (f.ctx, f.results)})
    monkeypatch.setenv("WORKBENCH_SIM_THREADS", "2")
    assert flight_threads(4) == 2 and flight_threads(1) == 1
    threaded = verify(f.d, f.v, f.m, {"hinf": (f.ctx, f.results)})
    assert len(serial.flights) >= 2
    assert set(serial.data) == set(threaded.data)
    for k, a in serial.data.items():
        np.testing.assert_array_equal(a, threaded.data[k], err_msg=k)
    assert [c.value for c in serial.checks()] == [c.value for c in threaded.checks()]
    monkeypatch.setenv("WORKBENCH_SIM_THREADS", "many")
    with pytest.raises(SpecError, match="WORKBENCH_SIM_THREADS.*'many'"):
        flight_threads(2)
