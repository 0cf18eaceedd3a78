"""The spherical-UAV design (designs/spherical_uav_nndob.toml): kinds nndob and pi, the
attitude reference, the validity box (docs/studies/spherical_uav_nndob.md)."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from workbench.dynamics import quat_to_euler
from workbench.pipeline import load_design, parse_design
from workbench.pipeline._scenarios import reference_function
from workbench.pipeline._stages import (
    build_model,
    build_vehicle,
    run_variant,
    variant_context,
    verify,
)
from workbench.pipeline.kinds.nndob import FIG4_ALPHA, FIG4_ETA, applied_torque, attitude_errors

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "spherical_uav_nndob.toml"


def _small(scenarios=("disturbance",), duration=10.0, fidelity=("ideal",)):
    raw = tomllib.loads(DESIGN.read_text())
    raw["scenarios"] = {k: {**raw["scenarios"][k], "duration": duration} for k in scenarios}
    raw["simulation"]["fidelity"] = list(fidelity)
    return parse_design(raw, name="small")


def test_design_loads_with_the_papers_parameters():
    d = load_design(DESIGN)
    si, mimo, pi = d.controllers["nndob_si"], d.controllers["nndob_mimo"], d.controllers["pi"]
    assert (si.law, mimo.law) == ("single_integrator", "nl_mimo")
    assert si.alpha == (5.0, 6.0, 6.0, 6.0) and si.eta == 2.0 and si.neurons == 9
    assert si.width == 0.25 and si.k_outer == (2.0, 2.0, 4.0)
    assert pi.kp is None and pi.ki is None  # K_P = α, K_I = α²/4
    ref = d.scenarios["nominal"].reference
    f = reference_function(d.scenarios["nominal"], [0.0, 0.0, 0.0])
    deg = math.radians
    for t, (phi, psi) in ((0.0, (10, 5)), (5.9, (10, 5)), (6.1, (0, 5)), (12.5, (0, 10))):
        r = f(t)
        assert r.shape == (13,)
        assert r[11] == pytest.approx(deg(phi)) and r[9] == pytest.approx(deg(psi)) and r[12] == 0
    assert ref.times == (0.0, 6.0, 12.0)
    tq = applied_torque(d.scenarios["disturbance"], np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(tq[:, 0], [0.005, 0.010, 0.005], atol=1e-15)
    assert d.simulation.box == 1000.0


def test_attitude_reference_lengths_are_checked():
    raw = tomllib.loads(DESIGN.read_text())
    raw["scenarios"]["nominal"]["reference"]["roll"] = [0.1, 0.0]
    with pytest.raises(Exception, match="scenarios.nominal.reference"):
        parse_design(raw, name="bad")


def test_stages_observer_and_flights():
    d = _small()
    v = build_vehicle(d)
    m = build_model(d, v)
    assert m.feasible and m.kind == "hover"
    variants = {}
    for name in d.controllers:
        ctx = variant_context(d, name, v, m)
        variants[name] = (ctx, run_variant(ctx))
    obs = variants["nndob_si"][1]["observer"]
    # V₂ with a constant disturbance: non-increasing (eq. (30)); with the time-varying one
    # it need not be, and is not
    assert obs.constant["verdict"] and all(c.verdict for c in obs.checks())
    assert not obs.time_varying["verdict"]
    # Fig. 4: larger α and larger η give faster responses (smaller ∫|e|)
    iae = {(r["alpha"], r["eta"]): r["iae"] for r in obs.fig4}
    for a in FIG4_ALPHA:
        assert iae[a, 0.2] > iae[a, 2.0] > iae[a, 6.0]
    for e in FIG4_ETA:
        assert iae[6.0, e] > iae[15.0, e]
    # the PI yaw cascade is stable without the actuator lag and unstable with it
    ch = {c["channel"]: c for c in variants["pi"][1]["gains"].channels}
    assert ch["psi"]["stable_ideal"] and not ch["psi"]["stable_lag"]
    ver = verify(d, v, m, variants)
    for name in d.controllers:
        res = ver.results[(name, "disturbance", "ideal")]
        assert res.ok.all()  # the box is 1000 m: the uncontrolled position drift is allowed
        eul = quat_to_euler(res.x[0, :, 6:10])
        cmd = np.array([[0.0, 0.0, math.radians(5.0)]] * res.t.size)
        cmd[res.t < 6.0, 0] = math.radians(10.0)
        peak, settled = attitude_errors(res.t, eul[None], cmd, [6.0])
        assert np.all(settled < math.radians(8.0)) and np.all(settled <= peak)


def test_the_controllers_state_is_recorded_and_the_estimate_checked():
    """The controller's log() reaches the flight's arrays; the estimate check uses it."""
    d = _small(duration=8.0)
    v = build_vehicle(d)
    m = build_model(d, v)
    ctx = variant_context(d, "nndob_si", v, m)
    ver = verify(d, v, m, {"nndob_si": (ctx, run_variant(ctx))})
    pre = "nndob_si/disturbance/ideal"
    t = ver.data[f"{pre}/t"]
    est = ver.data[f"{pre}/first/log/torque_estimate"]
    cmd = ver.data[f"{pre}/first/log/command"]
    assert est.shape == (t.size, 3) and cmd.shape == (t.size, 6)
    np.testing.assert_allclose(cmd[t > 6.5, 0], 0.0)  # φ_C after 6 s
    np.testing.assert_allclose(cmd[(t > 0.5) & (t < 5.5), 0], math.radians(10.0))
    # the estimate against the applied torque, independently of the kind's own check
    Td = applied_torque(d.scenarios["disturbance"], t)
    tail = t >= 4.0
    rel = np.sqrt(((est[tail] - Td[tail]) ** 2).mean()) / np.sqrt((Td[tail] ** 2).mean())
    assert rel < 0.5
    (chk,) = [c for c in ver.checks() if c.name.startswith("disturbance estimate")]
    assert chk.verdict and chk.value < 0.5
    frac = ver.data[f"{pre}/first/log/clipped_fraction"][-1, 0]
    assert 0.0 <= frac < 0.1


def test_a_vehicle_without_flaps_is_refused_by_name():
    raw = tomllib.loads(DESIGN.read_text())
    raw["vehicle"]["preset"] = "bebop2"
    with pytest.raises(Exception) as exc:
        parse_design(raw, name="noflaps")
    msg = str(exc.value)
    assert "controllers.nndob_si.kind" in msg and "controllers.pi.kind" in msg
    assert "has no flaps" in msg
