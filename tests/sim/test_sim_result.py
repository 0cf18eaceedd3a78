"""SimResult metric helpers against closed forms, and serialisation."""

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from workbench.sim import Outcome, SimResult


def make_result(t, pos_x, *, valid=None, u_cmd=None, ref=None):
    n, T = pos_x.shape
    x = np.zeros((n, T, 17))
    x[..., 0] = pos_x
    x[..., 6] = 1.0
    u = np.full((n, T, 4), 1000.0) if u_cmd is None else u_cmd
    return SimResult(
        t=t,
        x=x,
        u=u,
        u_cmd=u,
        valid=np.ones((n, T), bool) if valid is None else valid,
        outcome=[Outcome.OK] * n,
        reason=[""] * n,
        t_end=np.full(n, t[-1]),
        ref=ref,
        u_min=np.zeros(4),
        u_max=np.full(4, 2500.0),
        dt=t[1] - t[0],
        decimate=1,
    )


ZETA, WN = 0.5, 2.0
WD = WN * math.sqrt(1 - ZETA**2)


def step2(t):
    """Unit step response of ωn²/(s² + 2ζωn s + ωn²)."""
    phi = math.acos(ZETA)
    return 1 - np.exp(-ZETA * WN * t) * np.sin(WD * t + phi) / math.sqrt(1 - ZETA**2)


def test_overshoot_and_settling_time_of_a_second_order_step():
    t = np.arange(0, 10, 1e-4)
    r = make_result(t, step2(t)[None])
    mp = math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2))  # 16.30 %
    assert r.overshoot(0, 1.0)[0] == pytest.approx(mp, rel=1e-6)

    # 2 % settling: the last time |y − 1| = 0.02, found by root finding on the closed form
    def f(s):
        return abs(step2(np.array([s]))[0] - 1) - 0.02

    grid = np.arange(0.5, 10, 1e-3)
    last = grid[np.nonzero(np.abs(step2(grid) - 1) > 0.02)[0][-1]]
    ts = brentq(f, last, last + 1e-3)
    assert r.settling_time(0, 1.0)[0] == pytest.approx(ts, abs=2e-4)
    assert 3.5 < ts < 4.5  # the textbook 4/(ζ ωn) = 4 s estimate


def test_step_at_a_later_time_and_never_settling():
    t = np.arange(0, 10, 1e-3)
    y = np.where(t >= 2.0, step2(np.maximum(t - 2.0, 0)), 0.0)
    r = make_result(t, np.stack([y, np.sin(t)]))
    st = r.settling_time(0, 1.0, t_step=2.0, initial=0.0)
    assert st[1] == math.inf
    assert st[0] == pytest.approx(make_result(t, step2(t)[None]).settling_time(0, 1.0)[0], abs=2e-3)


def test_rms_and_max_error_of_a_sine():
    t = np.linspace(0, 2 * np.pi, 200001)
    r = make_result(t, 0.3 * np.sin(3 * t)[None])
    assert r.rms_error(np.zeros(3))[0] == pytest.approx(0.3 / math.sqrt(2), rel=1e-4)
    assert r.max_error(np.zeros(3))[0] == pytest.approx(0.3, rel=1e-8)
    # from t0 on, against the logged reference
    ref = np.zeros((1, t.size, 3))
    r2 = make_result(t, 0.3 * np.sin(3 * t)[None], ref=ref)
    assert r2.rms_error(t0=np.pi)[0] == pytest.approx(0.3 / math.sqrt(2), rel=1e-4)


def test_metrics_use_valid_samples_only():
    t = np.arange(0, 1, 0.01)
    y = np.ones((1, 100))
    y[0, 50:] = 7.0
    valid = np.ones((1, 100), bool)
    valid[0, 50:] = False
    r = make_result(t, y, valid=valid)
    assert r.rms_error(np.zeros(3))[0] == pytest.approx(1.0)
    assert r.max_error(np.zeros(3))[0] == pytest.approx(1.0)


def test_saturated_fraction():
    t = np.arange(0, 1, 0.1)
    u = np.full((2, 10, 4), 1000.0)
    u[0, :3, 2] = 2600.0  # 3 of 10 samples above ω_max
    u[1, 5, 0] = -1.0  # 1 of 10 below ω_min
    r = make_result(t, np.zeros((2, 10)), u_cmd=u)
    np.testing.assert_allclose(r.saturated_fraction(), [0.3, 0.1])


def test_frozen_and_serialisable():
    t = np.arange(0, 1, 0.1)
    r = make_result(t, np.zeros((2, 10)), ref=np.zeros((2, 10, 3)))
    with pytest.raises(ValueError):
        r.x[0, 0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.t = t
    d = json.loads(json.dumps(r.to_dict()))
    assert d["outcomes"]["ok"] == 2 and len(d["vehicles"]) == 2
    assert "position_rms_error_m" in d["metrics"]
    # the package's one encoding: numpy values and non-finite floats become strict JSON
    r2 = dataclasses.replace(r, info={"rate_hz": np.float64(np.inf), "seeds": np.arange(2)})
    d2 = json.loads(json.dumps(r2.to_dict(), allow_nan=False))
    assert d2["info"] == {"rate_hz": "inf", "seeds": [0, 1]}
    a = r.arrays()
    assert set(a) >= {"t", "x", "u", "u_cmd", "valid", "t_end", "outcome", "ref"}
    assert a["x"].shape == (2, 10, 17)
    one = r.vehicle(1)
    assert one.n == 1 and np.array_equal(one.x[0], r.x[1])


def test_outcome_messages():
    assert Outcome.LEFT_BOX.message("position left the box", 1.234) == (
        "left box: position left the box at t = 1.23 s"
    )
    assert str(Outcome.DIVERGED) == "diverged" and Outcome.DIVERGED.code == 1
