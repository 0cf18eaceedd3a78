"""Requirement metrics of a verification campaign, from a :class:`~workbench.sim.SimResult`.

Each metric is computed per run over the valid samples with ``t >= after``;
the campaign's value is the worst run.  A run that did not reach the end
(diverged or left its box) counts as ``inf`` for the max-type metrics, so a
divergence can never hide behind a small number measured before it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["per_run_metric", "envelope", "QUANTILES"]

#: Quantiles of a Monte-Carlo envelope: min, 5 %, median, 95 %, max.
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)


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
        Trim yaw rate r̄.
    working : (n_rotors,) bool array
        Rotors that are not lost.
    after : float, s
    p_ref : (T, 3) array, m, optional
        The reference position at the log times (default: each run's start position).
    yaw_ref : (T,) array, rad, optional
        The reference yaw at the log times (default 0).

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
        nr = working.shape[0]
        hi = np.asarray(u_max, float)[:nr]
        cmd = u_cmd[..., :nr]
        sat = ((cmd >= hi * (1 - 1e-9)) & np.isfinite(hi)) & working[None, None, :]
        return (sat.any(axis=-1) & mask).sum(axis=1) * dt_log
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
        from ..dynamics import quat_to_euler

        e = quat_to_euler(x[..., 6:10])
        sig = np.abs(e[..., :2]).max(axis=-1)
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
    all_nan = np.isnan(s).all(axis=0)
    s[:, all_nan] = 0.0
    return np.nanquantile(s, QUANTILES, axis=0)
