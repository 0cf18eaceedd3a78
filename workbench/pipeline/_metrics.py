"""Requirement metrics of a verification campaign, from a :class:`~workbench.sim.SimResult`.

Each metric is computed per run over the valid samples with ``t >= after``;
the campaign's value is the worst run.  A run that did not reach the end
(diverged or left its box) counts as ``inf`` for the max-type metrics, so a
divergence can never hide behind a small number measured before it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FlightSignals",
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
    # one threshold per rotor, NaN where that limit never counts (a lost rotor, a limit that
    # is not finite): a comparison with NaN is False, so two passes over the commands give
    # the samples at a limit
    top = np.where(np.isfinite(hi) & working, hi - tol, np.nan)
    bottom = np.where(np.isfinite(lo) & working, lo + tol, np.nan)
    cmd = np.asarray(u_cmd, float)[..., :nr]
    out = cmd >= top
    out |= cmd <= bottom
    return out


def _trend(sig, t, mask, window=TREND_WINDOW):
    """Slope (unit/s) of the running maximum of ``sig`` over the last third of each run's
    samples in ``mask``: a least-squares line through the peak of each window of ``window``
    s, placed at the time of that peak.

    Runs with the same mask share their samples and windows: the peak of a window is found
    for all of them at once (``np.argmax`` along the runs' rows: the first largest sample of
    each, as for one run), and each run's line is fitted by its own ``np.polyfit`` (the
    centres differ from run to run, so one fit cannot take several runs)."""
    n = sig.shape[0]
    out = np.zeros(n)
    groups: dict = {}
    for i in range(n):
        groups.setdefault(mask[i].tobytes(), []).append(i)
    for rows in groups.values():
        rows = np.asarray(rows)
        idx = np.flatnonzero(mask[rows[0]])
        if idx.size < 2:
            continue
        ti = t[idx]
        last = ti >= ti[0] + 2.0 * (ti[-1] - ti[0]) / 3.0
        idx, ti = idx[last], ti[last]
        si = sig[rows[:, None], idx[None, :]]
        edges = np.arange(ti[0], ti[-1] + window, window)
        k = np.clip(np.searchsorted(edges, ti, side="right") - 1, 0, None)
        windows = np.unique(k)
        if windows.size < 2:
            continue
        top = np.empty((rows.size, windows.size), np.intp)
        for c, j in enumerate(windows):
            sel = np.flatnonzero(k == j)
            top[:, c] = sel[np.argmax(si[:, sel], axis=1)]
        centres = ti[top]
        peaks = np.take_along_axis(si, top, axis=1)
        for r, i in enumerate(rows):
            out[i] = float(np.polyfit(centres[r], peaks[r], 1)[0])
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
    return FlightSignals(
        t=t,
        x=x,
        u_cmd=u_cmd,
        valid=valid,
        ok=ok,
        u_max=u_max,
        r_trim=r_trim,
        working=working,
        p_ref=p_ref,
        yaw_ref=yaw_ref,
        u_min=u_min,
    ).metric(metric, after)


class FlightSignals:
    """The signals of one flight that several metrics read, each computed once.

    :meth:`metric` is what :func:`per_run_metric` returns (that function builds one of these
    for a single metric): the Euler angles, the errors, the saturated samples and each
    ``after``'s mask are computed on first use and kept, so the metrics of a flight (and its
    summaries, which read the same signals) do not compute them again; about 3x less time
    for the seven metrics and summaries of a 100-run flight than one fresh computation each.
    The arithmetic is the former per-metric one; a sum over samples (``attitude_ise``) can
    differ from it in the last bit, since numpy's vectorised reductions round with the
    memory alignment of the array they sum (seen: 1.6e-15 relative on one design's check).
    Every array returned is shared with later calls: read it, do not write into it.

    Parameters
    ----------
    t, x, u_cmd, valid, ok, u_max, r_trim, working, p_ref, yaw_ref, u_min
        As for :func:`per_run_metric`.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.pipeline._metrics import FlightSignals, per_run_metric
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> x = np.zeros((2, 11, 17)); x[..., 6] = 1.0; x[1, 5:, 12] = 0.3
    >>> flight = dict(t=t, x=x, u_cmd=np.zeros((2, 11, 4)), valid=np.ones((2, 11), bool),
    ...     ok=np.ones(2, bool), u_max=np.full(4, 100.0), r_trim=0.0, working=np.ones(4, bool))
    >>> signals = FlightSignals(**flight)
    >>> signals.metric("max_yaw_rate_error", after=0.2).tolist()
    [0.0, 0.3]
    >>> np.array_equal(signals.metric("max_saturation_time"),
    ...     per_run_metric("max_saturation_time", **flight))
    True
    """

    def __init__(
        self,
        *,
        t: np.ndarray,
        x: np.ndarray,
        u_cmd: np.ndarray,
        valid: np.ndarray,
        ok: np.ndarray,
        u_max: np.ndarray,
        r_trim: float,
        working: np.ndarray,
        p_ref: np.ndarray | None = None,
        yaw_ref: np.ndarray | None = None,
        u_min: np.ndarray | None = None,
    ):
        self.t = np.asarray(t, float)
        self.x = x
        self.u_cmd = u_cmd
        self.valid = np.asarray(valid, bool)
        self.ok = np.asarray(ok, bool)
        self.u_max = u_max
        self.u_min = u_min
        self.r_trim = r_trim
        self.working = working
        self.p_ref = x[:, :1, :3] if p_ref is None else np.asarray(p_ref, float)[None, :, :]
        self.yaw_ref = yaw_ref
        self._memo: dict = {}

    def _once(self, key, compute):
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def mask(self, after: float = 0.0) -> np.ndarray:
        """(N, T) bool: the valid samples at ``t >= after``."""
        return self._once(("mask", after), lambda: self.valid & (self.t >= after - 1e-12)[None, :])

    def dt_log(self) -> float:
        """The log interval, s (the median step of ``t``; 0 for a single sample)."""
        t = self.t
        return self._once("dt", lambda: float(np.median(np.diff(t))) if t.size > 1 else 0.0)

    def euler(self) -> np.ndarray:
        """(N, T, 3) ZYX Euler angles of the logged attitude, rad."""
        from ..dynamics import quat_to_euler

        return self._once("euler", lambda: quat_to_euler(self.x[..., 6:10]))

    def euler_of(self, i: int) -> np.ndarray:
        """(T, 3) :meth:`euler` of run ``i`` alone (the same bits: the conversion is per
        sample), without converting every run when only a few are kept."""
        from ..dynamics import quat_to_euler

        if "euler" in self._memo:
            return self._memo["euler"][i]
        return quat_to_euler(self.x[i, :, 6:10])

    def tilt(self) -> np.ndarray:
        """(N, T) max(|φ|, |θ|), rad: the roll and pitch of :meth:`euler`, from
        ``quat_to_roll_pitch`` (the same bits, without the yaw) unless the angles are
        already there."""

        def compute():
            from ..dynamics import quat_to_roll_pitch

            if "euler" in self._memo:
                e = self._memo["euler"]
                phi, theta = e[..., 0], e[..., 1]
            else:
                phi, theta = quat_to_roll_pitch(self.x[..., 6:10])
            return np.maximum(np.abs(phi), np.abs(theta))

        return self._once("tilt", compute)

    def yaw_error(self) -> np.ndarray:
        """(N, T) yaw minus the reference yaw, wrapped to (-π, π], rad."""

        def compute():
            ref = 0.0 if self.yaw_ref is None else np.asarray(self.yaw_ref, float)[None, :]
            return np.angle(np.exp(1j * (self.euler()[..., 2] - ref)))

        return self._once("yaw_error", compute)

    def attitude_error(self) -> np.ndarray:
        """(N, T, 3) roll, pitch and the wrapped yaw error, rad."""

        def compute():
            e = self.euler().copy()
            e[..., 2] = self.yaw_error()
            return e

        return self._once("attitude_error", compute)

    def attitude_error_norm(self) -> np.ndarray:
        """(N, T) Euclidean norm of :meth:`attitude_error`, rad."""
        return self._once(
            "attitude_error_norm", lambda: np.linalg.norm(self.attitude_error(), axis=-1)
        )

    def yaw_rate_error(self) -> np.ndarray:
        """(N, T) r − r̄ (signed), rad/s."""
        return self._once("yaw_rate_error", lambda: self.x[..., 12] - self.r_trim)

    def altitude_error(self) -> np.ndarray:
        """(N, T) z − z_ref (signed), m."""
        return self._once("altitude_error", lambda: self.x[..., 2] - self.p_ref[..., 2])

    def position_error(self) -> np.ndarray:
        """(N, T) distance to the reference position, m."""
        return self._once(
            "position_error", lambda: np.linalg.norm(self.x[..., :3] - self.p_ref, axis=-1)
        )

    def saturated(self) -> np.ndarray:
        """(N, T, n_rotors) bool: :func:`saturated_samples` of the flight (the zero floor
        when no ``u_min`` is given)."""

        def compute():
            u_max = self.u_max
            lo = np.zeros_like(np.asarray(u_max, float)) if self.u_min is None else self.u_min
            return saturated_samples(self.u_cmd, lo, u_max, self.working)

        return self._once("saturated", compute)

    def saturated_any(self) -> np.ndarray:
        """(N, T) bool: some working rotor at a limit."""
        return self._once("saturated_any", lambda: self.saturated().any(axis=-1))

    def metric(self, metric: str, after: float = 0.0) -> np.ndarray:
        """One requirement metric per run: :func:`per_run_metric` of this flight.

        Parameters
        ----------
        metric : str
            A key of :data:`workbench.pipeline.METRICS`.
        after : float, s

        Returns
        -------
        (N,) array
            As :func:`per_run_metric` returns it (kept: a second call gives the same array).
        """
        return self._once(("metric", metric, after), lambda: self._metric(metric, after))

    def _metric(self, metric, after):
        t, x, ok = self.t, self.x, self.ok
        n = x.shape[0]
        if metric == "diverged_fraction":
            return (~ok).astype(float)
        mask = self.mask(after)
        if metric == "max_saturation_time":
            dt_log = self.dt_log() if x.shape[1] > 1 else 0.0
            return (self.saturated_any() & mask).sum(axis=1) * dt_log
        if metric in ("yaw_rate_error_trend", "altitude_error_trend"):
            if metric == "yaw_rate_error_trend":
                sig = self._abs("yaw_rate_error")
            else:
                sig = self._abs("altitude_error")
            return np.where(ok, _trend(sig, t, mask), np.inf)
        if metric == "max_rotor_command":
            nr = self.working.shape[0]
            cmd = np.where(mask[..., None], self.u_cmd[..., :nr], -np.inf).max(axis=(1, 2))
            return np.where(ok, np.where(mask.any(axis=1), cmd, 0.0), np.inf)
        if metric in ("attitude_settling_time", "attitude_overshoot", "attitude_ise"):
            if metric == "attitude_overshoot":
                e = self.attitude_error()
                sign = np.sign(e[:, :1, :])
                past = np.where(mask[..., None], -sign * e, 0.0).max(axis=(1, 2))
                return np.where(ok, np.maximum(past, 0.0), np.inf)
            en = self.attitude_error_norm()
            if metric == "attitude_ise":
                dt_log = self.dt_log()
                return np.where(ok, np.where(mask, en**2, 0.0).sum(axis=1) * dt_log, np.inf)
            out_band = (en > np.radians(2.0)) & mask
            last = np.where(
                out_band.any(axis=1), t.size - 1 - np.argmax(out_band[:, ::-1], axis=1), -1
            )
            settle = np.where(
                last >= 0, t[np.minimum(last + 1, t.size - 1)], t[0] if t.size else 0.0
            )
            return np.where(ok, settle, np.inf)
        if metric == "max_abs_roll_pitch":
            sig = self.tilt()
        elif metric == "max_yaw_rate_error":
            sig = self._abs("yaw_rate_error")
        elif metric == "max_yaw_error":
            sig = self._abs("yaw_error")
        elif metric == "max_altitude_error":
            sig = self._abs("altitude_error")
        elif metric in ("max_position_error", "final_position_error", "rms_position_error"):
            sig = self.position_error()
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

    def _abs(self, name):
        return self._once(("abs", name), lambda: np.abs(getattr(self, name)()))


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
