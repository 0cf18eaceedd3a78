"""The real stages on small versions of the designs, checked against independent numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import standins
from workbench.pipeline import (STAGES, build_model, build_vehicle, certify, reduce_order,
                                run_stages, synthesise, verify)
from workbench.pipeline._metrics import envelope, per_run_metric
from workbench.pipeline._stages import initial_states, sigma


@pytest.fixture(scope="module")
def flagship():
    d = standins.small("flagship", duration=2.5, count=4)
    v = build_vehicle(d)
    m = build_model(d, v)
    s = synthesise(d, m)
    r = reduce_order(d, m, s)
    return d, v, m, s, r


def test_spinning_hover_trim_matches_the_closed_form(flagship):
    d, v, m, *_ = flagship
    veh = v.vehicle
    k_f, k_m = veh.rotors[0].k_f, veh.rotors[0].k_m
    r_bar = veh.mass * veh.g * (k_m / k_f) / veh.k_r[2]          # r̄ = m g d / k_r
    assert abs(m.summary["r_bar"]) == pytest.approx(r_bar, rel=1e-9)
    assert abs(r_bar) == pytest.approx(54.55, abs=0.01)
    pair_speed = math.sqrt(veh.mass * veh.g / 2 / k_f)         # two rotors carry m g
    assert pair_speed == pytest.approx(535.6, abs=0.1)           # SEED_NOTES 003: about 535
    speeds = sorted(m.data["trim_speeds"])
    assert speeds[-1] == pytest.approx(pair_speed, rel=1e-9) and speeds[0] == 0.0
    (c,) = m.checks()
    assert c.passed and c.value == pytest.approx(pair_speed / 1475.0, rel=1e-9)


def test_crazyflie_trim_is_infeasible_with_the_seed_numbers():
    d = standins.small("crazyflie_rotor_failure")
    m = build_model(d, build_vehicle(d))
    (c,) = m.checks()
    need = math.sqrt(0.030 * 9.81 / 2 / 2.3e-8)                   # SEED_NOTES 001-(c): 2529
    assert not c.passed
    assert c.value == pytest.approx(need / 2500.0, rel=1e-6)
    assert "2529 rad/s" in c.detail and "2500 rad/s" in c.detail and "29.3 g" in c.detail
    assert m.summary["feasible"] is False


def test_paper_design_reports_ignored_limits_and_no_feasibility_check():
    d = standins.small("crazyflie_rotor_failure_paper")
    v = build_vehicle(d)
    m = build_model(d, v)
    assert m.checks() == ()
    assert m.summary["limits_ignored"] and not m.summary["feasible"]
    assert all(math.isinf(r.omega_max) for r in v.sim_vehicle.rotors)
    assert v.vehicle.rotors[0].omega_max == 2500.0


def test_synthesis_loop_is_stable_and_gamma_is_the_asked_factor(flagship):
    d, _, m, s, _ = flagship
    assert np.all(s.data["cl_poles"].real < 0)
    assert s.summary["gamma"] == pytest.approx(d.synthesis.gamma_factor * s.summary["gamma_min"],
                                               rel=1e-6)
    # the σ curves are those of G and G K: C (jωI − A)⁻¹ B + D solved here directly
    def response(sys, w):
        A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
        return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D

    w = s.data["omega"][100]
    G = m.design_plant
    np.testing.assert_allclose(s.data["sv_plant"][:, 100],
                               np.linalg.svd(response(G, w), compute_uv=False), rtol=1e-8)
    L = response(G, w) @ response(s.K, w)
    np.testing.assert_allclose(s.data["sv_loop"][:, 100], np.linalg.svd(L, compute_uv=False),
                               rtol=1e-7)


def test_reduction_is_certified_and_keeps_the_margin(flagship):
    d, _, m, s, r = flagship
    table = {row["order"]: row for row in r.summary["table"]}
    chosen = table[r.summary["order"]]
    assert chosen["certified"] and chosen["stable"]
    assert chosen["b_reduced"] >= d.reduction.margin_keep * r.summary["b_full"] * (1 - 1e-9)
    assert all(not table[k]["certified"] for k in table if k < r.summary["order"])
    assert r.K_reduced.nstates == r.summary["order"] < r.summary["full_order"]
    assert r.K_discrete.dt == pytest.approx(1 / d.verification.controller_hz)
    # Tustin keeps the low-frequency response
    w = 1.0
    Kc = np.asarray(r.K_reduced(1j * w))
    Kd = np.asarray(r.K_discrete(np.exp(1j * w * r.K_discrete.dt)))
    np.testing.assert_allclose(Kd, Kc, rtol=1e-4, atol=1e-9 * np.abs(Kc).max())


def test_fixed_and_no_reduction(flagship):
    from workbench.pipeline import with_changes

    d, _, m, s, r = flagship
    k = r.summary["order"] - 1
    fixed = reduce_order(with_changes(d, {"reduction.method": "fixed", "reduction.order": k}), m, s)
    assert fixed.K_reduced.nstates == fixed.summary["order"] == k
    row = next(x for x in fixed.summary["table"] if x["order"] == k)
    assert ("NOT certified" in fixed.summary["rule"]) == (not row["certified"])
    none = reduce_order(with_changes(d, {"reduction.method": "none"}), m, s)
    assert none.summary["order"] == none.summary["full_order"] == s.K.nstates


def test_certificates_agree_with_independent_computations(flagship):
    d, _, m, s, r = flagship
    c = certify(d, m, r)
    items = {i["name"].split(":")[0]: i for i in c.summary["items"]}
    rho = np.max(np.abs(c.data["cl_poles_discrete"]))
    lyap = items["Lyapunov LMI"]
    assert lyap["passed"] == bool(rho < 1) and lyap["value"] == pytest.approx(rho)
    # the certified M_s bound dominates the sampled peak of σ̄(S(jω)) and is close to it
    S = c.sensitivity
    w = np.logspace(-2, 4, 2000)
    peak = sigma(S, w)[0].max()
    bound = items["bounded-real LMI"]["value"]
    assert bound >= peak * (1 - 1e-6)
    assert bound <= peak * 1.02


def test_initial_states_are_seeded_and_within_their_ranges(flagship):
    d, _, m, *_ = flagship
    from workbench.dynamics import quat_to_euler

    x0 = initial_states(d, m.trim.state, m.summary["r_bar"])
    again = initial_states(d, m.trim.state, m.summary["r_bar"])
    np.testing.assert_array_equal(x0, again)
    ic = d.verification.initial_states
    e = quat_to_euler(x0[:, 6:10])
    assert np.all(np.abs(e[:, :2]) <= ic.attitude) and np.allclose(e[:, 2], 0.0)
    assert np.allclose(np.linalg.norm(x0[:, 6:10], axis=1), 1.0)
    assert np.all(np.abs(x0[:, 10:12]) <= ic.rates)
    assert np.all(np.abs(x0[:, 12] - m.summary["r_bar"]) <= ic.yaw_rate)
    np.testing.assert_array_equal(x0[:, 13:17], np.tile(m.trim.state[13:17], (ic.count, 1)))


def test_verification_checks_and_metrics_cross_checked(flagship):
    d, v, m, s, r = flagship
    ver = verify(d, v, m, r)
    n_checks = sum(len(set(q.fidelity) & set(d.verification.fidelity))
                   for q in d.verification.requirements)
    assert len(ver.checks()) == n_checks
    for fid, res in ver.results.items():
        # roll and pitch from the quaternion, written out independently
        q = res.x[..., 6:10]
        w, x, y, z = (q[..., i] for i in range(4))
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
        after = next(q.after for q in d.verification.requirements
                     if q.metric == "max_abs_roll_pitch")
        m_ = res.valid & (res.t >= after)[None]
        expect = np.where(m_, np.maximum(np.abs(roll), np.abs(pitch)), 0).max(axis=1)
        np.testing.assert_allclose(ver.data[f"{fid}/metric/max_abs_roll_pitch"], expect,
                                   rtol=1e-12)
        c = next(c for c in ver.checks() if c.fidelity == fid and c.name.startswith("max_abs"))
        assert c.value == pytest.approx(expect.max()) and c.passed == (expect.max() <= c.limit)
        # the envelope brackets every run
        env = ver.data[f"{fid}/env_tilt"]
        tilt = np.maximum(np.abs(roll), np.abs(pitch))
        assert np.all(env[0] <= tilt.min(axis=0) + 1e-12) and np.all(env[4] >= tilt.max(axis=0) - 1e-12)
    # seeded: the same campaign again gives the same numbers
    again = verify(d, v, m, r)
    for k, a in ver.data.items():
        np.testing.assert_array_equal(a, again.data[k], err_msg=k)


def test_an_extra_partial_fault_reaches_the_simulator(flagship):
    d, v, m, s, r = flagship
    raw = d.to_dict()
    raw["verification"]["faults"] = [{"kind": "partial", "rotor": 1, "effectiveness": 0.8,
                                      "at": 0.5}]
    raw["verification"]["fidelity"] = ["ideal"]
    for q in raw["verification"]["requirements"]:
        q["fidelity"] = ["ideal"]
    from workbench.pipeline import parse_design

    faulty = parse_design(raw)
    clean = parse_design({**raw, "verification": {**raw["verification"], "faults": []}})
    a, b = verify(faulty, v, m, r), verify(clean, v, m, r)
    ra, rb = a.results["ideal"], b.results["ideal"]
    k = int(np.searchsorted(ra.t, 0.5))
    np.testing.assert_array_equal(ra.x[:, :k], rb.x[:, :k])      # identical before the fault
    assert np.abs(ra.x[:, -1, 13] - rb.x[:, -1, 13]).max() > 1.0  # rotor 1 works harder after


def test_full_small_flagship_meets_every_requirement(flagship):
    d = flagship[0]
    records, checks, code = run_stages(d, STAGES)
    assert [rec.status for rec in records] == ["ok"] * 6, [rec.error for rec in records]
    assert code == 0, [c for c in checks if not c.passed]


# -------------------------------------------------------- metric definitions on known data

def _metric(name, mutate=None, after=0.0):
    """The metric on two runs of 6 samples (0.1 s apart) at the trim, after ``mutate(args)``."""
    t = np.arange(6) * 0.1
    n = 2
    x = np.zeros((n, 6, 17))
    x[..., 6] = 1.0  # identity quaternion
    x[..., 12] = 50.0
    args = dict(t=t, x=x, u_cmd=np.zeros((n, 6, 4)), valid=np.ones((n, 6), bool),
                ok=np.ones(n, bool), u_max=np.full(4, 100.0), r_trim=50.0,
                working=np.array([True, True, True, False]))
    if mutate is not None:
        mutate(args)
    return per_run_metric(name, after=after, **args)


def test_saturation_time_counts_samples_of_working_rotors_at_their_limit():
    def sat(a):
        a["u_cmd"][0, 1:4, 0] = 100.0   # 3 samples of rotor 1 at the limit
        a["u_cmd"][1, :, 3] = 150.0     # the lost rotor does not count
    np.testing.assert_allclose(_metric("max_saturation_time", sat), [0.3, 0.0])


def test_max_metrics_respect_after_and_count_unfinished_runs_as_inf():
    def yaw(a):
        a["x"][0, :, 12] = 50.0 + np.array([9, 0, 1, 2, 0, 0])
        a["x"][1, :, 12] = 50.0 - 3.0
        a["ok"] = np.array([True, False])
    out = _metric("max_yaw_rate_error", yaw, after=0.2)
    assert out[0] == pytest.approx(2.0) and math.isinf(out[1])
    np.testing.assert_array_equal(_metric("diverged_fraction", yaw), [0.0, 1.0])


def test_envelope_quantiles_ignore_invalid_samples():
    sig = np.array([[1.0, 2.0], [3.0, 100.0]])
    valid = np.array([[True, True], [True, False]])
    env = envelope(sig, valid)
    np.testing.assert_allclose(env[:, 1], 2.0)
    np.testing.assert_allclose(env[[0, 2, 4], 0], [1.0, 2.0, 3.0])


def test_actuated_design_plant_adds_motor_lag_and_pade_delay_per_input(flagship):
    d, v, m, s, r = flagship
    assert d.model.actuator
    G0, Ga = m.scaled, m.design_plant
    assert Ga.nstates == G0.nstates + 2 * G0.ninputs          # lag + first-order Padé per input
    assert (Ga.ninputs, Ga.noutputs) == (G0.ninputs, G0.noutputs) == (3, 3)
    assert s.G is Ga and s.K.ninputs == 3 and r.K_reduced.noutputs == 3
    tau_m = v.vehicle.rotors[0].tau_m
    T = 1.5 / d.verification.controller_hz
    assert tau_m == pytest.approx(0.0125) and T == pytest.approx(0.003)
    assert m.summary["actuator"]["tau_m"] == tau_m and m.summary["actuator"]["delay"] == T

    def resp(sys, w):
        A, B, C, D = (np.asarray(x) for x in (sys.A, sys.B, sys.C, sys.D))
        return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D

    # dc gain: the actuator has unit gain (the model has no pole at 0: 1e-6 rad/s suffices)
    np.testing.assert_allclose(resp(Ga, 1e-6), resp(G0, 1e-6), rtol=1e-6)
    for w in (3.0, 40.0, 400.0):   # G(jω) · 1/(τ_m jω + 1) · (1 − jωT/2)/(1 + jωT/2)
        a = (1 - 0.5j * w * T) / (1 + 0.5j * w * T) / (1j * w * tau_m + 1)
        np.testing.assert_allclose(resp(Ga, w), resp(G0, w) * a, rtol=1e-8, atol=1e-12)
    assert "motor lag" in m.summary["design_plant"] and "Padé" in m.summary["design_plant"]


def test_certificates_are_computed_on_the_actuated_plant(flagship):
    import control as ct

    from workbench.pipeline import with_changes

    d, _, m, s, r = flagship
    c = certify(d, m, r)
    items = {i["name"].split(":")[0]: i for i in c.summary["items"]}
    Kr, Ga, G0 = r.K_reduced, m.design_plant, m.scaled
    w = np.logspace(-2, 4, 3000)
    I3 = ct.ss([], [], [], np.eye(3))
    peak_act = sigma(ct.feedback(I3, Ga * Kr), w)[0].max()
    peak_bare = sigma(ct.feedback(I3, G0 * Kr), w)[0].max()
    bound = items["bounded-real LMI"]["value"]
    assert peak_act * (1 - 1e-6) <= bound <= peak_act * 1.02
    assert abs(peak_act - peak_bare) > 0.05 * peak_bare          # the lag and delay matter
    # input disk margins: α = 2/‖S_i − T_i‖∞ = 2/‖2 S_i − I‖∞ with S_i = (I + K_r G)⁻¹
    Si = ct.feedback(I3, Kr * Ga)
    alpha = 2.0 / sigma(2 * Si - I3, w)[0].max()
    multi = items["multiloop disk margin at the plant input"]
    assert alpha * 0.98 <= multi["value"] <= alpha * (1 + 1e-6)
    assert multi["limit"] == d.certificates.disk_margin_multiloop_min
    loops = []
    for i in range(3):   # loop i broken at input i, the others closed: L_i = −(K_r G)_ii seen
        Li = ct.feedback(Kr * Ga, np.delete(np.eye(3), i, 0).T @ np.delete(np.eye(3), i, 0))
        li = np.asarray(ct.ss(Li)[i, i](1j * w)).ravel()
        loops.append(2.0 / np.max(np.abs((1 - li) / (1 + li))))
    loop = items["loop-at-a-time disk margin at the plant input"]
    assert min(loops) * 0.98 <= loop["value"] <= min(loops) * (1 + 1e-6)
    b_s = items["b(G_s, K_s) of the shaped design"]["value"]
    assert b_s == pytest.approx(1.0 / s.result.gamma, rel=0.05) and b_s >= 1.0 / s.result.gamma
    # the same design without the actuator model has a different design plant
    d0 = with_changes(d, {"model.actuator": False})
    m0 = build_model(d0, build_vehicle(d0))
    assert m0.design_plant is m0.scaled and m0.design_plant.nstates == G0.nstates


def test_paper_design_as_in_the_paper_meets_its_requirements_at_ideal_fidelity():
    # "as in the paper": no speed limits and rotors that can pull. SEED_NOTES 001: the
    # paper's loop settles the tilt and holds the spin rate; with the zero-thrust floor it
    # does not (checked at realistic fidelity, which keeps the floor)
    d = standins.small("crazyflie_rotor_failure_paper", duration=3.0, count=6)
    assert d.vehicle.reversible_rotors and d.controller.clipping == "none"
    v = build_vehicle(d)
    m = build_model(d, v)
    s = synthesise(d, m)
    r = reduce_order(d, m, s)
    vr = verify(d, v, m, r)
    res = vr.results["ideal"]
    o = m.model.opposite_rotor - 1
    assert res.u_cmd[..., o].min() < 0.0  # the opposite rotor is commanded to pull
    checks = {c.name: c for c in vr.checks() if c.fidelity == "ideal"}
    assert len(checks) == 4 and all(c.passed for c in checks.values()), checks
    assert checks["max_abs_roll_pitch after 1 s"].value < 0.035
    assert checks["max_yaw_rate_error after 2 s"].value < 5.0
    # realistic fidelity keeps the zero-thrust floor: the opposite rotor only pushes there
    assert vr.results["realistic"].x[..., 13 + o].min() >= 0.0
    assert any("rotors that can pull (negative thrust)" in n and "physically impossible" in n
               for n in vr.summary["notes"])
