"""FlightSignals: the metrics of a flight from signals computed once.

Oracles: each metric computed one run at a time by plain formulas written here (the
per-run loop of the trend fit, numpy's own max/argmax on one run's samples), and the
same FlightSignals asked in another order (the kept signals must not change an answer).
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.dynamics import euler_to_quat, quat_to_roll_pitch
from workbench.pipeline import METRICS
from workbench.pipeline._metrics import TREND_WINDOW, FlightSignals, per_run_metric


def _flight(seed=0, n=7, steps=301):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 6.0, steps)
    euler = rng.normal(0.0, 0.2, (n, steps, 3))
    x = np.zeros((n, steps, 21))
    x[..., :3] = rng.normal(0.0, 0.5, (n, steps, 3))
    x[..., 6:10] = euler_to_quat(euler)
    x[..., 12] = 0.4 + rng.normal(0.0, 0.3, (n, steps))
    valid = np.ones((n, steps), bool)
    valid[2, 200:] = False  # two runs that stop early, at different samples
    valid[5, 120:] = False
    ok = valid[:, -1].copy()
    working = np.array([True, True, False, True])
    flight = dict(
        t=t,
        x=x,
        u_cmd=rng.uniform(0.0, 110.0, (n, steps, 4)),
        valid=valid,
        ok=ok,
        u_max=np.full(4, 100.0),
        u_min=np.full(4, 5.0),
        r_trim=0.4,
        working=working,
        p_ref=np.zeros((steps, 3)),
        yaw_ref=np.linspace(0.0, 0.5, steps),
    )
    return flight


def _trend_one(sig, t, window=TREND_WINDOW):
    """The trend of one run, as the metric's docstring states it: a least-squares line
    through the peak of each window over the last third of the samples."""
    if t.size < 2:
        return 0.0
    last = t >= t[0] + 2.0 * (t[-1] - t[0]) / 3.0
    t, sig = t[last], sig[last]
    edges = np.arange(t[0], t[-1] + window, window)
    k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, None)
    centres, peaks = [], []
    for j in np.unique(k):
        sel = np.flatnonzero(k == j)
        top = sel[np.argmax(sig[sel])]
        centres.append(t[top])
        peaks.append(sig[top])
    if len(peaks) < 2:
        return 0.0
    return float(np.polyfit(centres, peaks, 1)[0])


def test_trend_of_runs_sharing_a_mask_equals_the_per_run_fit():
    f = _flight()
    after = 0.5
    got = per_run_metric("yaw_rate_error_trend", after=after, **f)
    mask = f["valid"] & (f["t"] >= after)[None, :]
    for i in range(f["x"].shape[0]):
        sig = np.abs(f["x"][i, mask[i], 12] - f["r_trim"])
        want = _trend_one(sig, f["t"][mask[i]]) if f["ok"][i] else np.inf
        assert got[i] == pytest.approx(want, rel=1e-12, abs=1e-15), i


def test_max_metrics_equal_one_run_at_a_time():
    f = _flight(seed=1)
    after = 1.0
    signals = FlightSignals(**f)
    mask = f["valid"] & (f["t"] >= after - 1e-12)[None, :]
    phi, theta = quat_to_roll_pitch(f["x"][..., 6:10])
    for name, sig in (
        ("max_abs_roll_pitch", np.maximum(np.abs(phi), np.abs(theta))),
        ("max_yaw_rate_error", np.abs(f["x"][..., 12] - f["r_trim"])),
        ("max_position_error", np.linalg.norm(f["x"][..., :3], axis=-1)),
        ("max_altitude_error", np.abs(f["x"][..., 2])),
    ):
        got = signals.metric(name, after)
        for i in range(sig.shape[0]):
            want = sig[i, mask[i]].max() if f["ok"][i] else np.inf
            assert got[i] == want, (name, i)


def test_saturation_counts_only_working_rotors_at_a_limit():
    f = _flight(seed=2)
    signals = FlightSignals(**f)
    sat = signals.saturated()
    cmd = f["u_cmd"]
    for i in range(cmd.shape[0]):
        for k, works in enumerate(f["working"]):
            tol = 1e-9 * 100.0
            want = works & ((cmd[i, :, k] >= 100.0 - tol) | (cmd[i, :, k] <= 5.0 + tol))
            np.testing.assert_array_equal(sat[i, :, k], want)
    dt = 6.0 / 300
    got = signals.metric("max_saturation_time")
    np.testing.assert_allclose(got, (sat.any(axis=-1) & f["valid"]).sum(axis=1) * dt, rtol=1e-12)


@pytest.mark.parametrize("order", [1, -1])
def test_every_metric_is_the_same_whatever_was_asked_before(order):
    f = _flight(seed=3)
    names = list(METRICS)[::order]
    shared = FlightSignals(**f)
    for after in (0.0, 2.0):
        for name in names:
            got = shared.metric(name, after)
            fresh = FlightSignals(**f).metric(name, after)
            np.testing.assert_array_equal(got, fresh, err_msg=f"{name} after {after}")
    # the summaries read the kept signals: asking for them leaves the metrics unchanged
    shared.tilt(), shared.position_error(), shared.saturated_any()
    np.testing.assert_array_equal(
        shared.metric("max_abs_roll_pitch", 2.0),
        FlightSignals(**f).metric("max_abs_roll_pitch", 2.0),
    )


def test_tilt_and_one_runs_angles_are_those_of_every_runs_euler_angles():
    # tilt() skips the yaw (quat_to_roll_pitch) and euler_of(i) converts one run: the same
    # bits as taking them from euler() of every run, whichever is asked first
    f = _flight(seed=4)
    full = FlightSignals(**f)
    e = full.euler()
    want_tilt = np.maximum(np.abs(e[..., 0]), np.abs(e[..., 1]))
    np.testing.assert_array_equal(full.tilt(), want_tilt)
    lazy = FlightSignals(**f)
    np.testing.assert_array_equal(lazy.tilt(), want_tilt)
    for i in (0, 2, 6):
        np.testing.assert_array_equal(lazy.euler_of(i), e[i])
        np.testing.assert_array_equal(full.euler_of(i), e[i])
    assert "euler" not in lazy._memo  # nothing converted every run's yaw
