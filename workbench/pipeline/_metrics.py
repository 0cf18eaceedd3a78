"""Requirement metrics of a verification campaign, from a :class:`~workbench.sim.SimResult`.

Each metric is computed per run over the valid samples with ``t >= after``;
the campaign's value is the worst run.  A run that did not reach the end
(diverged or left its box) counts as ``inf`` for the max-type metrics, so a
divergence can never hide behind a small number measured before it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "per_run_metric",
    "envelope",
    "saturated_samples",
    "steady_checks",
    "QUANTILES",
    "TREND_WINDOW",
]

#: Quantiles of a Monte-Carlo envelope: min, 5 %, median, 95 %, max.
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)

#: Window of the running maximum whose slope the trend metrics fit, s.
TREND_WINDOW = 1.0


def saturated_samples(u_cmd, u_min, u_max, working) -> np.ndarray:
    """Samples at which a working rotor is commanded at one of its speed limits.

    Both limits count: the zero floor (``u_min``, a fixed-pitch rotor cannot push down) and
    the top speed (``u_max``). A lost rotor does not count (its speed is zero by the fault).

    Parameters
    ----------
    u_cmd : (..., nu) array
        Commanded inputs, rotor speeds first (rad/s).
    u_min, u_max : (nu,) arrays
        Input limits, rad/s for rotors (non-finite limits never count).
    working : (n_rotors,) bool array
        Rotors that are not lost.

    Returns
    -------
    (..., n_rotors) bool array
        True where that rotor's command is at or beyond a limit (to 1e-9 of its range).

    Examples
    --------
    Rotor 1 at its top speed, rotor 2 at zero, rotor 4 lost (zero, not counted):

    >>> import numpy as np
    >>> from workbench.pipeline._metrics import saturated_samples
    >>> cmd = np.array([[100.0, 0.0, 50.0, 0.0]])
    >>> working = np.array([True, True, True, False])
    >>> saturated_samples(cmd, np.zeros(4), np.full(4, 100.0), working).tolist()
    [[True, True, False, False]]
    """
    working = np.asarray(working, bool)
    nr = working.shape[0]
    lo = np.asarray(u_min, float)[:nr]
    hi = np.asarray(u_max, float)[:nr]
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    tol = 1e-9 * np.maximum(span, 1.0)
    cmd = np.asarray(u_cmd, float)[..., :nr]
    at_hi = np.isfinite(hi) & (cmd >= hi - tol)
    at_lo = np.isfinite(lo) & (cmd <= lo + tol)
    return (at_hi | at_lo) & working


def _trend(sig, t, mask, window=TREND_WINDOW):
    """Slope (unit/s) of the running maximum of ``sig`` over the last third of each run's
    samples in ``mask``: a least-squares line through the peak of each window of ``window``
    s, placed at the time of that peak."""
    n = sig.shape[0]
    out = np.zeros(n)
    for i in range(n):
        ti = t[mask[i]]
        si = sig[i, mask[i]]
        if ti.size < 2:
            continue
        last = ti >= ti[0] + 2.0 * (ti[-1] - ti[0]) / 3.0
        ti, si = ti[last], si[last]
        edges = np.arange(ti[0], ti[-1] + window, window)
        k = np.clip(np.searchsorted(edges, ti, side="right") - 1, 0, None)
        centres, peaks = [], []
        for j in np.unique(k):
            sel = np.flatnonzero(k == j)
            top = sel[np.argmax(si[sel])]
            centres.append(ti[top])
            peaks.append(si[top])
        if len(peaks) < 2:
            continue
        out[i] = float(np.polyfit(np.asarray(centres), np.asarray(peaks), 1)[0])
    return out


def per_run_metric(
    metric: str,
    *,
    t: np.ndarray,
    x: np.ndarray,
    u_cmd: np.ndarray,
    valid: np.ndarray,
    ok: np.ndarray,
    u_max: np.ndarray,
    r_trim: float,
    working: np.ndarray,
    after: float = 0.0,
    p_ref: np.ndarray | None = None,
    yaw_ref: np.ndarray | None = None,
    u_min: np.ndarray | None = None,
) -> np.ndarray:
    """One requirement metric per run.

    Parameters
    ----------
    metric : str
        A key of :data:`workbench.pipeline.METRICS`.
    t : (T,) array, s
    x : (N, T, nx) array
        Logged states (docs/interfaces.md layout).
    u_cmd : (N, T, nu) array
        Commanded inputs, rad/s for rotors.
    valid : (N, T) bool array
    ok : (N,) bool array
        Runs that reached the end.
    u_max : (nu,) array
        Upper input limits, rad/s.
    r_trim : float, rad/s
        Trim yaw rate r̄ of the plant flown (its own spinning equilibrium).
    working : (n_rotors,) bool array
        Rotors that are not lost.
    after : float, s
    p_ref : (T, 3) array, m, optional
        The reference position at the log times (default: each run's start position).
    yaw_ref : (T,) array, rad, optional
        The reference yaw at the log times (default 0).
    u_min : (nu,) array, optional
        Lower input limits, rad/s (default 0: the zero floor of a fixed-pitch rotor).

    Returns
    -------
    (N,) array
        The metric of each run (``inf`` for max-type metrics of runs that did not
        reach the end; for ``diverged_fraction`` every entry is 0 or 1).
    """
    t = np.asarray(t, float)
    if p_ref is None:
        p_ref = x[:, :1, :3]
    else:
        p_ref = np.asarray(p_ref, float)[None, :, :]
    valid = np.asarray(valid, bool)
    ok = np.asarray(ok, bool)
    mask = valid & (t >= after - 1e-12)[None, :]
    n = x.shape[0]
    if metric == "diverged_fraction":
        return (~ok).astype(float)
    if metric == "max_saturation_time":
        if x.shape[1] > 1:
            dt_log = float(np.median(np.diff(t)))
        else:
            dt_log = 0.0
        lo = np.zeros_like(np.asarray(u_max, float)) if u_min is None else u_min
        sat = saturated_samples(u_cmd, lo, u_max, working)
        return (sat.any(axis=-1) & mask).sum(axis=1) * dt_log
    if metric in ("yaw_rate_error_trend", "altitude_error_trend"):
        if metric == "yaw_rate_error_trend":
            sig = np.abs(x[..., 12] - r_trim)
        else:
            sig = np.abs(x[..., 2] - p_ref[..., 2])
        return np.where(ok, _trend(sig, t, mask), np.inf)
    if metric == "max_rotor_command":
        nr = working.shape[0]
        cmd = np.where(mask[..., None], u_cmd[..., :nr], -np.inf).max(axis=(1, 2))
        return np.where(ok, np.where(mask.any(axis=1), cmd, 0.0), np.inf)
    if metric in ("attitude_settling_time", "attitude_overshoot", "attitude_ise"):
        from ..dynamics import quat_to_euler

        e = quat_to_euler(x[..., 6:10])
        ref = 0.0 if yaw_ref is None else np.asarray(yaw_ref, float)[None, :]
        e[..., 2] = np.angle(np.exp(1j * (e[..., 2] - ref)))
        if metric == "attitude_overshoot":
            sign = np.sign(e[:, :1, :])
            past = np.where(mask[..., None], -sign * e, 0.0).max(axis=(1, 2))
            return np.where(ok, np.maximum(past, 0.0), np.inf)
        en = np.linalg.norm(e, axis=-1)
        if metric == "attitude_ise":
            dt_log = float(np.median(np.diff(t))) if t.size > 1 else 0.0
            return np.where(ok, np.where(mask, en**2, 0.0).sum(axis=1) * dt_log, np.inf)
        out_band = (en > np.radians(2.0)) & mask
        last = np.where(out_band.any(axis=1), t.size - 1 - np.argmax(out_band[:, ::-1], axis=1), -1)
        settle = np.where(last >= 0, t[np.minimum(last + 1, t.size - 1)], t[0] if t.size else 0.0)
        return np.where(ok, settle, np.inf)
    if metric == "max_abs_roll_pitch":
        from ..dynamics import quat_to_roll_pitch

        phi, theta = quat_to_roll_pitch(x[..., 6:10])
        sig = np.maximum(np.abs(phi), np.abs(theta))
    elif metric == "max_yaw_rate_error":
        sig = np.abs(x[..., 12] - r_trim)
    elif metric == "max_yaw_error":
        from ..dynamics import quat_to_euler

        psi = quat_to_euler(x[..., 6:10])[..., 2]
        ref = 0.0 if yaw_ref is None else np.asarray(yaw_ref, float)[None, :]
        sig = np.abs(np.angle(np.exp(1j * (psi - ref))))
    elif metric == "max_altitude_error":
        sig = np.abs(x[..., 2] - p_ref[..., 2])
    elif metric in ("max_position_error", "final_position_error", "rms_position_error"):
        sig = np.linalg.norm(x[..., :3] - p_ref, axis=-1)
        if metric == "final_position_error":
            last = np.where(
                mask.any(axis=1), mask.shape[1] - 1 - np.argmax(mask[:, ::-1], axis=1), 0
            )
            out = sig[np.arange(n), last]
            return np.where(ok, out, np.inf)
        if metric == "rms_position_error":
            cnt = np.maximum(mask.sum(axis=1), 1)
            out = np.sqrt(np.where(mask, sig**2, 0.0).sum(axis=1) / cnt)
            return np.where(ok, out, np.inf)
    else:
        raise KeyError(metric)
    out = np.where(mask, sig, -np.inf).max(axis=1) if sig.shape[1] else np.zeros(n)
    out = np.where(mask.any(axis=1), out, 0.0)
    return np.where(ok, out, np.inf)


def envelope(signal: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(5, T) quantiles :data:`QUANTILES` over runs of ``signal`` (N, T), valid samples only."""
    s = np.where(np.asarray(valid, bool), np.asarray(signal, float), np.nan)
    gaps = np.isnan(s)
    all_nan = gaps.all(axis=0)
    s[:, all_nan] = 0.0
    # np.nanquantile goes column by column in Python (about 60 µs a column: 3.4 s for the
    # flagship's 8 envelopes of 6001 samples); the columns without a gap, nearly all of
    # them, take the vectorised np.quantile, which gives the same numbers
    out = np.empty((len(QUANTILES), s.shape[1]))
    part = gaps.any(axis=0) & ~all_nan
    full = ~part
    if full.any():
        out[:, full] = np.quantile(s[:, full], QUANTILES, axis=0)
    if part.any():
        out[:, part] = np.nanquantile(s[:, part], QUANTILES, axis=0)
    return out


def steady_checks(
    sim, signal, predicted, *, axes, name, unit, slack, fidelity, variant, scenario, explain
) -> list:
    """``prediction`` checks of a steady value: each axis's mean over the runs that reached
    the end and over the last quarter of the flight against its linear prediction.

    Parameters
    ----------
    sim : SimResult
        The flights (``t``, ``ok``).
    signal : ndarray, shape (n_runs, n_samples, k)
        The logged value per run and sample.
    predicted : array_like, shape (k,)
        The prediction per axis; an axis predicted exactly 0 gets no check.
    axes : str
        One letter per axis, for the names.
    name : str
        Check name with ``{axis}`` in it.
    unit : str
        Unit of the value.
    slack : float
        Allowed difference: 10 % of the prediction plus this.
    fidelity, variant, scenario : str
        Where the check belongs.
    explain : callable
        ``explain(i, measured, tol)`` -> the check's explanation for axis ``i``.

    Returns
    -------
    list of Check

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> sim = SimpleNamespace(t=np.linspace(0, 4, 5), ok=np.array([True, False]))
    >>> sig = np.zeros((2, 5, 2)); sig[0, :, 0] = 0.16; sig[1] = 9.0
    >>> (c,) = steady_checks(sim, sig, [0.1667, 0.0], axes="xy", name="offset {axis}",
    ...     unit="m", slack=0.005, fidelity="ideal", variant="pd", scenario="hold",
    ...     explain=lambda i, v, tol: f"{v:.3g} against 0.1667 ± {tol:.3g}")
    >>> c.name, c.verdict, c.value
    ('offset x', True, 0.16)
    """
    from ..results import Check

    tail = sim.t >= 0.75 * sim.t[-1]
    measured = np.asarray(signal)[sim.ok][:, tail].mean(axis=(0, 1))
    out = []
    for i, axis in enumerate(axes):
        pred = float(predicted[i])
        if pred == 0:
            continue
        tol = 0.1 * abs(pred) + slack
        out.append(
            Check(
                name.format(axis=axis),
                "prediction",
                bool(abs(measured[i] - pred) <= tol),
                float(measured[i]),
                pred,
                unit,
                "==",
                fidelity,
                variant,
                scenario,
                explain(i, float(measured[i]), tol),
            )
        )
    return out
