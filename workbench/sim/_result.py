"""The frozen result of a simulation: histories, outcomes and metric helpers."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationDiverged
from ..results import Result, jsonable
from ._geometry import quat_to_euler

__all__ = ["Outcome", "SimResult"]


class Outcome(enum.Enum):
    """How one vehicle's run ended.

    ``str(outcome)`` is its short value; :meth:`message` builds the human
    message from a reason and a time, e.g. ``"attitude exceeded 90° at t = 3.21 s"``.

    Examples
    --------
    >>> Outcome.DIVERGED.message("attitude exceeded 90°", 3.2149)
    'diverged: attitude exceeded 90° at t = 3.21 s'
    """

    OK = "ok"
    DIVERGED = "diverged"
    LEFT_BOX = "left_box"

    def __str__(self) -> str:
        return self.value

    def message(self, reason: str = "", t: float | None = None) -> str:
        if self is Outcome.OK:
            return "ok: ran to the end"
        where = f" at t = {t:.2f} s" if t is not None else ""
        return f"{self.value.replace('_', ' ')}: {reason}{where}"

    @property
    def code(self) -> int:
        """Small integer for npz files: 0 ok, 1 diverged, 2 left the box."""
        return {Outcome.OK: 0, Outcome.DIVERGED: 1, Outcome.LEFT_BOX: 2}[self]


class _Handover:
    """An array the engine hands over to its result (a view of a buffer nobody else holds,
    such as the (N, T, nx) view of a time-major log): taken as it is, not copied."""

    __slots__ = ("array",)

    def __init__(self, array):
        self.array = array


def _frozen(a, take=False):
    """Read-only array of ``a``: a copy, or, with ``take``, ``a`` itself when it owns its
    data (the large histories the engine hands over, which nobody else holds) or comes
    wrapped in a :class:`_Handover`."""
    if a is None:
        return None
    if isinstance(a, _Handover):
        a = a.array
        if take:
            a.setflags(write=False)
            return a
    if not (take and isinstance(a, np.ndarray) and a.flags.owndata):
        a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SimResult(Result):
    """Time histories and per-vehicle outcomes of one batched simulation.

    Attributes
    ----------
    t : (T,) array
        Log times, s: ``k · decimate · dt`` for k = 0 … ⌊steps/decimate⌋ (the
        last one is the duration when ``decimate`` divides the number of steps).
    x : (N, T, nx) array
        Logged states (layout of docs/interfaces.md). After a vehicle stops,
        its last valid state is repeated and ``valid`` is False; never NaN.
    u : (N, T, nu) array
        Inputs applied to the plant (after delay and clipping), rad/s and rad.
    u_cmd : (N, T, nu) array
        Controller commands before clipping (held between controller samples).
    valid : (N, T) bool array
        True while the vehicle was still running.
    outcome : tuple of Outcome, length N
    reason : tuple of str, length N
        What stopped the vehicle ("" when ``outcome`` is OK).
    t_end : (N,) array
        Time the vehicle stopped, s (the duration when it ran to the end).
    ref : (N, T, nref) array or None
        The reference handed to the controller, at the log times.
    u_min, u_max : (nu,) arrays
        Actuator limits, for :meth:`saturated_fraction`.
    dt : float
        Physics step, s.
    decimate : int
        Physics steps per log sample.
    fidelity : dict
        The :class:`Fidelity` switches used.
    info : dict
        Provenance: vehicle, controller, seed, rates, physics steps.

    Examples
    --------
    Two Crazyflies at hover under the cascaded PD stay there.

    >>> import numpy as np
    >>> import workbench as wb
    >>> v = wb.vehicles.load("crazyflie21")
    >>> x0 = np.repeat(wb.linearize.trim(v).state[None], 2, axis=0)
    >>> res = wb.sim.simulate(v, wb.controllers.CascadedPD(v), x0, 0.2, seed=1)
    >>> res.x.shape, bool(res.ok.all()), bool(np.abs(res.x[:, -1, :3] - x0[:, :3]).max() < 1e-6)
    ((2, 201, 17), True, True)
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    valid: np.ndarray
    outcome: tuple
    reason: tuple
    t_end: np.ndarray
    ref: np.ndarray | None
    u_min: np.ndarray
    u_max: np.ndarray
    dt: float
    decimate: int
    fidelity: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        # the histories are taken over (made read-only in place) rather than copied: a
        # SimResult owns the arrays it is built from
        for name in ("t", "x", "u", "u_cmd", "valid", "t_end", "ref", "u_min", "u_max"):
            take = name in ("x", "u", "u_cmd", "valid")
            object.__setattr__(self, name, _frozen(getattr(self, name), take=take))
        object.__setattr__(self, "outcome", tuple(self.outcome))
        object.__setattr__(self, "reason", tuple(self.reason))

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of vehicles N."""
        return self.x.shape[0]

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool: vehicles that ran to the end."""
        return np.array([o is Outcome.OK for o in self.outcome])

    def messages(self) -> list[str]:
        """Human message per vehicle, e.g. ``"diverged: attitude exceeded 90° at t = 3.21 s"``."""
        return [
            o.message(r, None if o is Outcome.OK else float(te))
            for o, r, te in zip(self.outcome, self.reason, self.t_end)
        ]

    def raise_if_stopped(self) -> SimResult:
        """Raise :class:`~workbench.errors.SimulationDiverged` naming the first
        vehicles that did not run to the end; return ``self`` otherwise."""
        bad = [i for i, o in enumerate(self.outcome) if o is not Outcome.OK]
        if bad:
            msgs = self.messages()
            head = "; ".join(f"vehicle {i}: {msgs[i]}" for i in bad[:3])
            more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
            raise SimulationDiverged(
                f"simulation: {len(bad)} of {self.n} vehicles stopped: {head}{more}"
            )
        return self

    def euler(self) -> np.ndarray:
        """(N, T, 3) ZYX Euler angles ``[φ, θ, ψ]`` of the logged attitude, rad."""
        return quat_to_euler(self.x[..., 6:10])

    def vehicle(self, i: int) -> SimResult:
        """The result of vehicle i alone (N = 1)."""
        sl = slice(i, i + 1)
        return SimResult(
            t=self.t,
            x=self.x[sl],
            u=self.u[sl],
            u_cmd=self.u_cmd[sl],
            valid=self.valid[sl],
            outcome=self.outcome[sl],
            reason=self.reason[sl],
            t_end=self.t_end[sl],
            ref=None if self.ref is None else self.ref[sl],
            u_min=self.u_min,
            u_max=self.u_max,
            dt=self.dt,
            decimate=self.decimate,
            fidelity=self.fidelity,
            info=self.info,
        )

    # ----------------------------------------------------------------- metrics
    def _signal(self, idx) -> np.ndarray:
        return self.x[..., idx]

    def _target(self, target, sig):
        if target is None:
            if self.ref is None:
                raise ValueError("target: no reference was logged; pass target=")
            target = self.ref[..., : sig.shape[-1]] if sig.ndim == 3 else self.ref[..., 0]
        tgt = np.asarray(target, dtype=float)
        if (
            sig.ndim == 3
            and tgt.ndim == 2
            and tgt.shape[0] == self.n
            and tgt.shape[1] == sig.shape[-1]
        ):
            tgt = tgt[:, None, :]
        elif sig.ndim == 2 and tgt.ndim == 1 and tgt.shape[0] == self.n:
            tgt = tgt[:, None]
        try:
            return np.broadcast_to(tgt, sig.shape)
        except ValueError:
            raise ValueError(
                f"target: shape {np.shape(target)} does not broadcast to the signal shape {sig.shape}"
            ) from None

    def _mask(self, t0: float) -> np.ndarray:
        return self.valid & (self.t >= t0 - 1e-12)[None, :]

    def error(self, target=None, idx=slice(0, 3)) -> np.ndarray:
        """Error ``x[..., idx] − target``, shape (N, T[, k]).

        ``target`` broadcasts to the signal: a (k,) vector, an (N, k) array, an
        (N, T, k) history, or None for the logged reference.
        """
        sig = self._signal(idx)
        return sig - self._target(target, sig)

    def rms_error(self, target=None, idx=slice(0, 3), t0: float = 0.0) -> np.ndarray:
        """(N,) RMS over valid samples with t ≥ t0 of the error norm (units of the state)."""
        e = self.error(target, idx)
        e2 = e * e if e.ndim == 2 else np.sum(e * e, axis=-1)
        m = self._mask(t0)
        cnt = m.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(np.where(m, e2, 0.0).sum(axis=1) / cnt)

    def max_error(self, target=None, idx=slice(0, 3), t0: float = 0.0) -> np.ndarray:
        """(N,) largest error norm over valid samples with t ≥ t0."""
        e = self.error(target, idx)
        en = np.abs(e) if e.ndim == 2 else np.linalg.norm(e, axis=-1)
        m = self._mask(t0)
        out = np.where(m, en, -np.inf).max(axis=1)
        return np.where(m.any(axis=1), out, np.nan)

    def settling_time(
        self, idx: int, final, *, t_step: float = 0.0, tol: float = 0.02, initial=None
    ) -> np.ndarray:
        """(N,) time after ``t_step`` from which component ``idx`` stays within
        ``tol·|final − initial|`` of ``final``, s; ``inf`` if it never does
        (or the vehicle stopped early).

        ``initial`` defaults to the value at ``t_step``.
        """
        y = self.x[..., int(idx)]
        k0 = int(np.searchsorted(self.t, t_step - 1e-12))
        yf = np.broadcast_to(np.asarray(final, dtype=float), (self.n,))
        y0 = y[:, k0] if initial is None else np.broadcast_to(np.asarray(initial, float), (self.n,))
        band = tol * np.abs(yf - y0)
        out = np.full(self.n, np.inf)
        for i in range(self.n):
            if not self.valid[i, -1]:
                continue
            outside = np.abs(y[i, k0:] - yf[i]) > band[i]
            if not outside.any():
                out[i] = 0.0
            elif not outside[-1]:
                last = k0 + int(np.nonzero(outside)[0][-1])
                out[i] = self.t[last + 1] - t_step
        return out

    def overshoot(self, idx: int, final, *, t_step: float = 0.0, initial=None) -> np.ndarray:
        """(N,) overshoot of component ``idx`` past ``final`` as a fraction of
        the step ``final − initial`` (0 when it never passes the final value)."""
        y = self.x[..., int(idx)]
        k0 = int(np.searchsorted(self.t, t_step - 1e-12))
        yf = np.broadcast_to(np.asarray(final, dtype=float), (self.n,))
        y0 = y[:, k0] if initial is None else np.broadcast_to(np.asarray(initial, float), (self.n,))
        step = yf - y0
        m = self.valid[:, k0:]
        with np.errstate(invalid="ignore", divide="ignore"):
            past = (y[:, k0:] - yf[:, None]) * np.sign(step)[:, None]
            worst = np.where(m, past, -np.inf).max(axis=1)
            return np.maximum(worst, 0.0) / np.abs(step)

    def saturated_fraction(self, t0: float = 0.0, rtol: float = 1e-9) -> np.ndarray:
        """(N,) fraction of valid log samples where any command in ``u_cmd`` is
        outside [u_min, u_max] (so the applied input was, or at realistic
        fidelity would have been, clipped)."""
        span = np.maximum(self.u_max - self.u_min, 1.0)
        lo = self.u_cmd < (self.u_min - rtol * span)
        hi = self.u_cmd > (self.u_max + rtol * span)
        sat = (lo | hi).any(axis=-1)
        m = self._mask(t0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (sat & m).sum(axis=1) / m.sum(axis=1)

    # ------------------------------------------------------------ serialising
    def to_dict(self) -> dict:
        """JSON-able summary: outcomes, per-vehicle ends, a few metrics, provenance (one
        encoding: :func:`workbench.results.jsonable`)."""
        counts = {o.value: 0 for o in Outcome}
        for o in self.outcome:
            counts[o.value] += 1
        vehicles = [
            {"outcome": o.value, "reason": r, "t_end": float(te), "message": msg}
            for o, r, te, msg in zip(self.outcome, self.reason, self.t_end, self.messages())
        ]
        tilt_max = np.rad2deg(
            np.where(self.valid, np.abs(self.euler()[..., :2]).max(axis=-1), 0.0).max(axis=1)
        )
        metrics = {
            "saturated_fraction": [float(v) for v in self.saturated_fraction()],
            "max_tilt_deg": [float(v) for v in tilt_max],
        }
        if self.ref is not None and self.ref.shape[-1] >= 3:
            metrics["position_rms_error_m"] = [float(v) for v in self.rms_error()]
            metrics["position_max_error_m"] = [float(v) for v in self.max_error()]
        return jsonable(
            {
                "n": self.n,
                "duration": float(self.t[-1]),
                "dt": float(self.dt),
                "decimate": int(self.decimate),
                "fidelity": dict(self.fidelity),
                "outcomes": counts,
                "vehicles": vehicles,
                "metrics": metrics,
                "info": self.info,
            }
        )

    def arrays(self) -> dict:
        """Name → numpy array, for ``numpy.savez``."""
        out = {
            "t": self.t,
            "x": self.x,
            "u": self.u,
            "u_cmd": self.u_cmd,
            "valid": self.valid,
            "t_end": self.t_end,
            "outcome": np.array([o.code for o in self.outcome], dtype=np.int8),
            "u_min": self.u_min,
            "u_max": self.u_max,
        }
        if self.ref is not None:
            out["ref"] = self.ref
        return out
