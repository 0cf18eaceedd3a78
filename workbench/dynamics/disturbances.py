"""Disturbances: wind forces, gusts, Dryden turbulence and band-limited sensor noise.

Every disturbance is a small batched, seeded object with

* ``reset(n, rng)`` — start a batch of ``n`` vehicles. ``rng`` is one
  ``numpy.random.Generator`` for the batch, or a sequence of ``n`` generators, one per vehicle
  (vehicle i then sees the same history whatever n is); deterministic disturbances ignore it;
* ``sample(t, dt) -> {field: (n, 3) array}`` — the values to hold over ``[t, t + dt)``, keyed
  by the :class:`~workbench.dynamics.Env` field they add to (``"wind_force"`` N in W,
  ``"wind_velocity"`` m/s in W, ``"ext_torque"`` N m in B); the engine calls it once per
  interval, in time order; ``value(t, dt)`` returns the bare (n, 3) array;
* ``target`` — that field. :func:`apply_to_env` zeroes the three Env fields and adds every
  sample to its field.

:class:`SensorNoise` is measurement noise, not an Env disturbance: its ``sample(t, dt)``
returns the (n, dim) noise array to add to a measurement.

Dryden turbulence follows the MIL-F-8785C forming filters and is discretised *exactly*
(the filter state is propagated with ``expm(A dt)`` and the exact
discrete noise covariance, starting from the stationary distribution), so the output
standard deviation equals the requested sigma at any step size.

Examples
--------
A constant wind force is the same on every vehicle of a batch, at every time.

>>> import numpy as np
>>> from workbench.dynamics.disturbances import ConstantWind
>>> wind = ConstantWind([0.02, 0.01, 0.0])
>>> wind.reset(2, np.random.default_rng(0))
>>> wind.sample(0.0, 0.001)["wind_force"].tolist()
[[0.02, 0.01, 0.0], [0.02, 0.01, 0.0]]
"""

from __future__ import annotations

import math

import numba
import numpy as np
import scipy.linalg as sla

from ..errors import ModelError

__all__ = [
    "ConstantWind",
    "SinusoidalWind",
    "DiscreteGust",
    "DrydenTurbulence",
    "SensorNoise",
    "dryden_psd",
    "dryden_low_altitude",
    "apply_to_env",
    "TARGETS",
]

TARGETS = ("wind_force", "wind_velocity", "ext_torque", "measurement")


def _vec3(v, name, n=None):
    a = np.asarray(v, dtype=float)
    if a.shape not in ((3,),) and not (a.ndim == 2 and a.shape[1] == 3):
        raise ModelError(f"{name}: expected shape (3,) or (n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{name}: expected finite values, got {v!r}")
    return a


def _target(target):
    if target not in TARGETS[:3]:
        raise ModelError(f"target: expected one of {TARGETS[:3]}, got {target!r}")
    return target


class _Normals:
    """Standard normal draws (n, width) per call, from one generator or one per vehicle
    (drawn in blocks per vehicle, so per-vehicle streams stay cheap for large n)."""

    def __init__(self, n, rng, width, block=256):
        self.n, self.width, self.block = n, width, block
        if isinstance(rng, np.random.Generator):
            self.rngs = None
            self.rng = rng
        else:
            try:
                rngs = list(rng)
            except TypeError:
                rngs = None
            if (
                rngs is None
                or len(rngs) != n
                or not all(isinstance(r, np.random.Generator) for r in rngs)
            ):
                raise ModelError(
                    f"reset: rng: expected a numpy.random.Generator or a sequence of {n} of them, "
                    f"got {type(rng).__name__}"
                )
            self.rngs = rngs
            self.buf = np.empty((block, n, width))
            self.k = block

    def _refill(self):
        for i, r in enumerate(self.rngs):
            self.buf[:, i, :] = r.standard_normal((self.block, self.width))
        self.k = 0

    def __call__(self):
        if self.rngs is None:
            return self.rng.standard_normal((self.n, self.width))
        if self.k == self.block:
            self._refill()
        out = self.buf[self.k]
        self.k += 1
        return out

    def many(self, m):
        """m successive calls' draws as one (m, n, width) array: the same rows in the same
        order, and the streams left where m calls would leave them."""
        m = int(m)
        if self.rngs is None:
            rng = self.rng
            rows = getattr(rng, "standard_normal_rows", None)
            if rows is not None:  # a batch generator that hands out rows from its own blocks
                return rows(m, (self.n, self.width))
            if type(rng) is np.random.Generator:  # one fill draws the same values in order
                return rng.standard_normal((m, self.n, self.width))
            out = np.empty((m, self.n, self.width))
            for j in range(m):
                out[j] = rng.standard_normal((self.n, self.width))
            return out
        out = np.empty((m, self.n, self.width))
        j = 0
        while j < m:
            if self.k == self.block:
                self._refill()
            c = min(m - j, self.block - self.k)
            out[j : j + c] = self.buf[self.k : self.k + c]
            self.k += c
            j += c
        return out


def _check_n(n):
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ModelError(f"reset: n: expected an integer >= 1, got {n!r}")
    return int(n)


class _Deterministic:
    target = "wind_force"
    n = 0

    def reset(self, n: int, rng=None) -> None:
        """Start a batch of ``n`` vehicles (``rng`` is ignored)."""
        self.n = _check_n(n)

    def _out(self, value):
        if self.n == 0:
            raise ModelError(f"{type(self).__name__}.sample: call reset(n, rng) first")
        return np.broadcast_to(value, (self.n, 3)).copy()

    def sample(self, t: float, dt: float) -> dict:
        """``{target: (n, 3) array}`` to hold over [t, t + dt)."""
        return {self.target: self.value_at(t, dt)}

    def value(self, t: float, dt: float) -> np.ndarray:
        """The (n, 3) value at time t."""
        return self.value_at(t, dt)


class ConstantWind(_Deterministic):
    """Constant vector (default: a wind force in W, N).

    Parameters
    ----------
    value : (3,) or (n, 3) array
        The vector, kept read-only as :attr:`vector` (``value(t, dt)`` is the method every
        disturbance has).
    target : str, default "wind_force"

    Examples
    --------
    >>> w = ConstantWind([1.0, 0.0, 0.0])
    >>> w.reset(2)
    >>> w.value(0.0, 0.001).tolist(), w.vector.tolist()
    ([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [1.0, 0.0, 0.0])
    """

    def __init__(self, value, target: str = "wind_force"):
        self.vector = np.array(_vec3(value, "ConstantWind.value"))
        self.vector.setflags(write=False)
        self.target = _target(target)
        self._held = None

    def reset(self, n: int, rng=None) -> None:
        """Start a batch of ``n`` vehicles (``rng`` is ignored)."""
        super().reset(n, rng)
        self._held = None

    def value_at(self, t: float, dt: float) -> np.ndarray:
        # one read-only (n, 3) array, built once per reset (the engine samples every interval)
        held = self._held
        if held is None or held[1] is not self.vector:
            a = self._out(self.vector)
            a.setflags(write=False)
            held = self._held = (a, self.vector)
        return held[0]

    def values(self, times, dt: float) -> np.ndarray:
        """The held (n, 3) value at each of m times: a read-only (m, n, 3) broadcast view."""
        a = self.value_at(0.0, dt)
        return np.broadcast_to(a, (len(times),) + a.shape)


class SinusoidalWind(_Deterministic):
    """``offset + amplitude * sin(2 pi f (t - t0) + phase)`` for t >= t0 (zero before).

    Parameters
    ----------
    amplitude : (3,) or (n, 3) array
    frequency : float
        Hz.
    phase : float, default 0
        rad.
    offset : (3,) array, default 0
    t0 : float, default 0
        Start time, s.
    target : str, default "wind_force"

    Examples
    --------
    The Crazyflie study's Table I case 4, F_x = 0.002 sin t N:

    >>> d = SinusoidalWind([0.002, 0, 0], frequency=1 / (2 * np.pi)); d.reset(1)
    >>> round(float(d.sample(np.pi / 2, 1e-3)["wind_force"][0, 0]), 6)
    0.002
    """

    def __init__(
        self,
        amplitude,
        frequency: float,
        phase: float = 0.0,
        offset=(0.0, 0.0, 0.0),
        t0: float = 0.0,
        target: str = "wind_force",
    ):
        self.amplitude = _vec3(amplitude, "SinusoidalWind.amplitude")
        self.offset = _vec3(offset, "SinusoidalWind.offset")
        if not (math.isfinite(frequency) and frequency >= 0):
            raise ModelError(
                f"SinusoidalWind.frequency: expected a number >= 0 Hz, got {frequency!r}"
            )
        self.frequency, self.phase, self.t0 = float(frequency), float(phase), float(t0)
        self.target = _target(target)

    def value_at(self, t: float, dt: float) -> np.ndarray:
        if t < self.t0:
            return self._out(0.0)
        s = math.sin(2 * math.pi * self.frequency * (t - self.t0) + self.phase)
        return self._out(self.offset + self.amplitude * s)

    def values(self, times, dt: float) -> np.ndarray:
        """(m, n, 3), row j bit for bit ``value(times[j], dt)``: the same scalar sine per
        time (``math.sin``), then the same elementwise products and sums for all rows."""
        if self.n == 0:
            raise ModelError("SinusoidalWind.sample: call reset(n, rng) first")
        times = list(times)
        on = np.array([t >= self.t0 for t in times], dtype=bool)
        s = np.array(
            [
                math.sin(2 * math.pi * self.frequency * (t - self.t0) + self.phase) if o else 0.0
                for t, o in zip(times, on)
            ]
        )
        amp = np.broadcast_to(self.amplitude, (self.n, 3))
        off = np.broadcast_to(self.offset, (self.n, 3))
        out = off + amp * s[:, None, None]
        out[~on] = 0.0
        return out


class DiscreteGust(_Deterministic):
    """Discrete "1 - cos" gusts.

    ``shape="burst"`` (default): at each start time t_k, ``A/2 (1 - cos(2 pi (t - t_k)/d))``
    for ``t_k <= t <= t_k + d`` (a burst that returns to zero; the octorotor study's "small bursts at
    discrete times"). ``shape="ramp"`` (MIL-F-8785C discrete gust): ``A/2 (1 - cos(pi (t -
    t_k)/d))`` up to ``t_k + d``, then held at A.

    Parameters
    ----------
    amplitude : (3,) or (n, 3) array
        Peak value A.
    duration : float
        d, s (> 0).
    times : float or sequence of float
        Start times t_k, s.
    shape : {"burst", "ramp"}
    target : str, default "wind_force"

    Examples
    --------
    >>> g = DiscreteGust([0, 0, 1.0], duration=0.5, times=[1.0]); g.reset(1)
    >>> [round(float(g.value(t, 1e-3)[0, 2]), 6) for t in (0.9, 1.25, 1.5)]
    [0.0, 1.0, 0.0]
    """

    def __init__(
        self,
        amplitude,
        duration: float,
        times=0.0,
        shape: str = "burst",
        target: str = "wind_force",
    ):
        self.amplitude = _vec3(amplitude, "DiscreteGust.amplitude")
        if not (math.isfinite(duration) and duration > 0):
            raise ModelError(f"DiscreteGust.duration: expected a number > 0 s, got {duration!r}")
        if shape not in ("burst", "ramp"):
            raise ModelError(f"DiscreteGust.shape: expected 'burst' or 'ramp', got {shape!r}")
        self.duration = float(duration)
        self.times = np.atleast_1d(np.asarray(times, dtype=float))
        self.shape = shape
        self.target = _target(target)

    def profile(self, t: float) -> float:
        """The scalar gust profile in [0, 1] at time t."""
        tau = t - self.times
        d = self.duration
        if self.shape == "burst":
            on = (tau >= 0) & (tau <= d)
            return float(np.sum(np.where(on, 0.5 * (1 - np.cos(2 * np.pi * tau / d)), 0.0)))
        val = np.where(tau < 0, 0.0, np.where(tau <= d, 0.5 * (1 - np.cos(np.pi * tau / d)), 1.0))
        return float(np.sum(val))

    def value_at(self, t: float, dt: float) -> np.ndarray:
        return self._out(self.amplitude * self.profile(t))

    def values(self, times, dt: float) -> np.ndarray:
        """(m, n, 3), row j bit for bit ``value(times[j], dt)``: :meth:`profile` per time,
        then the same elementwise products for all rows."""
        if self.n == 0:
            raise ModelError("DiscreteGust.sample: call reset(n, rng) first")
        p = np.array([self.profile(t) for t in times], dtype=float)
        amp = np.broadcast_to(self.amplitude, (self.n, 3))
        return amp * p[:, None, None]


# ---------------------------------------------------------------------------------------------
# Dryden


def dryden_psd(omega, sigma, length, airspeed, component: str):
    """MIL-F-8785C Dryden spectra (one-sided in temporal frequency omega, rad/s).

    ``Phi_u = sigma^2 (2 L / (pi V)) / (1 + (L omega / V)^2)``,
    ``Phi_v = Phi_w = sigma^2 (L / (pi V)) (1 + 3 (L omega / V)^2) / (1 + (L omega / V)^2)^2``,
    each integrating to sigma^2 over ``omega`` in ``[0, inf)``.

    Parameters
    ----------
    omega : array
        rad/s.
    sigma : float
        m/s.
    length : float
        Scale length L, m.
    airspeed : float
        V, m/s.
    component : {"u", "v", "w"}

    Returns
    -------
    array
        (m/s)^2 per rad/s.
    """
    x = length * np.asarray(omega, dtype=float) / airspeed
    if component == "u":
        return sigma**2 * 2 * length / (np.pi * airspeed) / (1 + x**2)
    if component in ("v", "w"):
        return sigma**2 * length / (np.pi * airspeed) * (1 + 3 * x**2) / (1 + x**2) ** 2
    raise ModelError(f"component: expected 'u', 'v' or 'w', got {component!r}")


def dryden_low_altitude(h: float, w20: float):
    """MIL-F-8785C low-altitude (h < 1000 ft) intensities and scale lengths, SI units.

    Parameters
    ----------
    h : float
        Altitude above ground, m (> 0).
    w20 : float
        Wind speed at 20 ft, m/s (15 knots = light, 30 = moderate, 45 = severe).

    Returns
    -------
    sigma : (3,) array
        m/s, ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``
        (h in ft).
    length : (3,) array
        m, ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` (h in ft).
    """
    if not (h > 0):
        raise ModelError(f"h: expected an altitude > 0 m, got {h!r}")
    hf = h / 0.3048
    sw = 0.1 * w20
    su = sw / (0.177 + 0.000823 * hf) ** 0.4
    Lu = hf / (0.177 + 0.000823 * hf) ** 1.2 * 0.3048
    return np.array([su, su, sw]), np.array([Lu, Lu, h])


class DrydenTurbulence:
    """Dryden turbulence velocities (MIL-F-8785C forming filters), batched and seeded.

    Forming filters driven by unit-intensity white noise:
    ``H_u(s) = k_u / (1 + T_u s)``, ``H_{v,w}(s) = k (1 + sqrt(3) T s) / (1 + T s)^2`` with
    ``T = L / V`` and gains set so the stationary standard deviation is exactly ``sigma``
    (equivalently, the one-sided spectra of :func:`dryden_psd`). The filters are propagated
    with their exact discretisation for the step ``dt`` (state transition ``expm(A dt)`` and
    noise covariance ``int_0^dt e^{As} B B^T e^{A^T s} ds``, Van Loan), from the stationary
    initial distribution, so the output sigma is right at any step size.

    Parameters
    ----------
    sigma : (3,) array
        sigma_u, sigma_v, sigma_w, m/s (>= 0).
    length : (3,) array
        L_u, L_v, L_w, m (> 0).
    airspeed : float
        V, m/s (> 0): mean airspeed through the frozen turbulence field.
    heading : float, default 0
        Direction of the mean wind in W (rad about z_W): u along it, v to its left, w up.
    target : str, default "wind_velocity"
        Env field to feed. Use ``force_gain`` to turn the velocity into a force.
    force_gain : float or (3,) array, optional
        N per m/s; when given, ``sample`` returns ``force_gain * velocity`` (e.g. the
        translational drag coefficient) and the default target becomes ``"wind_force"``.

    Examples
    --------
    >>> d = DrydenTurbulence([1.0, 1.0, 0.5], [50.0, 50.0, 10.0], airspeed=5.0)
    >>> d.reset(1000, np.random.default_rng(0))
    >>> round(float(d.stationary_std()[2]), 12)
    0.5
    """

    def __init__(
        self,
        sigma,
        length,
        airspeed: float,
        heading: float = 0.0,
        target: str | None = None,
        force_gain=None,
    ):
        self.sigma = np.asarray(sigma, dtype=float)
        self.length = np.asarray(length, dtype=float)
        if self.sigma.shape != (3,) or np.any(~np.isfinite(self.sigma)) or np.any(self.sigma < 0):
            raise ModelError(f"DrydenTurbulence.sigma: expected 3 values >= 0 m/s, got {sigma!r}")
        if (
            self.length.shape != (3,)
            or np.any(~np.isfinite(self.length))
            or np.any(self.length <= 0)
        ):
            raise ModelError(f"DrydenTurbulence.length: expected 3 values > 0 m, got {length!r}")
        if not (math.isfinite(airspeed) and airspeed > 0):
            raise ModelError(
                f"DrydenTurbulence.airspeed: expected a number > 0 m/s, got {airspeed!r}"
            )
        self.airspeed = float(airspeed)
        self.heading = float(heading)
        self.force_gain = (
            None
            if force_gain is None
            else np.broadcast_to(np.asarray(force_gain, dtype=float), (3,)).copy()
        )
        if target is None:
            target = "wind_velocity" if force_gain is None else "wind_force"
        self.target = _target(target)
        self.A, self.B, self.C = self._forming_filter()
        self._P = sla.solve_continuous_lyapunov(self.A, -self.B @ self.B.T)
        self._P = 0.5 * (self._P + self._P.T)
        self._disc = {}
        c, s = math.cos(self.heading), math.sin(self.heading)
        self._Rw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.n = 0

    def _forming_filter(self):
        V = self.airspeed
        A = np.zeros((5, 5))
        B = np.zeros((5, 3))
        C = np.zeros((3, 5))
        # u: x' = -x/T + b w, y = x, var = b^2 T / 2
        Tu = self.length[0] / V
        A[0, 0] = -1.0 / Tu
        B[0, 0] = self.sigma[0] * math.sqrt(2.0 / Tu)
        C[0, 0] = 1.0
        # v, w: y = k (1 + sqrt3 T s)/(1 + T s)^2 w, controllable canonical form
        for j, (_comp, i0) in enumerate((("v", 1), ("w", 3)), start=1):
            T = self.length[j] / V
            A[i0, i0 + 1] = 1.0
            A[i0 + 1, i0] = -1.0 / T**2
            A[i0 + 1, i0 + 1] = -2.0 / T
            B[i0 + 1, j] = 1.0
            # unit-gain output row, scaled below to the requested sigma
            Cj = np.array([1.0 / T**2, math.sqrt(3.0) / T])
            Aj = A[i0 : i0 + 2, i0 : i0 + 2]
            Bj = B[i0 : i0 + 2, j : j + 1]
            Pj = sla.solve_continuous_lyapunov(Aj, -Bj @ Bj.T)
            var1 = float(Cj @ Pj @ Cj)
            C[j, i0 : i0 + 2] = self.sigma[j] / math.sqrt(var1) * Cj
        return A, B, C

    def stationary_std(self) -> np.ndarray:
        """Stationary standard deviation of (u, v, w) of the filters, m/s (= sigma)."""
        return np.sqrt(np.diag(self.C @ self._P @ self.C.T))

    def discretisation(self, dt: float):
        """Exact discrete model ``(Phi, Lq)``: ``x_{k+1} = Phi x_k + Lq n_k``, n_k ~ N(0, I)."""
        if dt not in self._disc:
            if not (math.isfinite(dt) and dt > 0):
                raise ModelError(f"dt: expected a step > 0 s, got {dt!r}")
            nx = self.A.shape[0]
            Mv = np.zeros((2 * nx, 2 * nx))
            Mv[:nx, :nx] = -self.A
            Mv[:nx, nx:] = self.B @ self.B.T
            Mv[nx:, nx:] = self.A.T
            E = sla.expm(Mv * dt)
            Phi = E[nx:, nx:].T
            Qd = Phi @ E[:nx, nx:]
            Qd = 0.5 * (Qd + Qd.T)
            w, V = np.linalg.eigh(Qd)
            Lq = V * np.sqrt(np.clip(w, 0.0, None))
            self._disc[dt] = (Phi, Lq)
        return self._disc[dt]

    def reset(self, n: int, rng) -> None:
        """Start ``n`` independent turbulence histories, from the stationary distribution.

        ``rng``: a ``numpy.random.Generator``, or a sequence of ``n`` (one per vehicle)."""
        self.n = _check_n(n)
        self._normals = _Normals(self.n, rng, 5)
        w, V = np.linalg.eigh(self._P)
        L0 = V * np.sqrt(np.clip(w, 0.0, None))
        self.x = np.ascontiguousarray(self._normals() @ L0.T)
        self._gain = np.ones(3) if self.force_gain is None else self.force_gain

    def value(self, t: float, dt: float) -> np.ndarray:
        """Turbulence (n, 3) to hold over [t, t + dt): velocity in W, m/s (or force, N).
        Advances the filters by ``dt``: call once per interval, in time order."""
        if self.n == 0:
            raise ModelError("DrydenTurbulence.sample: call reset(n, rng) first")
        Phi, Lq = self.discretisation(float(dt))
        y = np.empty((self.n, 3))
        _dryden_step(self.x, self._normals(), self.C, Phi, Lq, self._Rw, self._gain, y)
        return y

    def values(self, times, dt: float) -> np.ndarray:
        """Turbulence at each of m successive sample times, (m, n, 3): row j is bit for bit
        what the j-th of m :meth:`value` calls would return, and the filters and the random
        streams are left where those calls would leave them (one kernel call)."""
        if self.n == 0:
            raise ModelError("DrydenTurbulence.sample: call reset(n, rng) first")
        m = len(times)
        Phi, Lq = self.discretisation(float(dt))
        y = np.empty((m, self.n, 3))
        if m:
            nrm = self._normals.many(m)
            _dryden_steps(self.x, nrm, self.C, Phi, Lq, self._Rw, self._gain, y)
        return y

    def sample(self, t: float, dt: float) -> dict:
        """``{target: value(t, dt)}``."""
        return {self.target: self.value(t, dt)}


@numba.njit(cache=True, nogil=True)
def _dryden_steps(x, nrm, C, Phi, Lq, Rw, gain, y):
    """m successive :func:`_dryden_step` calls: nrm (m, n, 5), y (m, n, 3) written."""
    for j in range(nrm.shape[0]):
        _dryden_step(x, nrm[j], C, Phi, Lq, Rw, gain, y[j])


@numba.njit(cache=True, nogil=True)
def _dryden_step(x, nrm, C, Phi, Lq, Rw, gain, y):
    """Per vehicle i: ``y_i = gain * (Rw C x_i)``, then ``x_i <- Phi x_i + Lq n_i`` in place.
    x (n, 5) filter states, nrm (n, 5) standard normals, y (n, 3) written."""
    n, nx = x.shape
    yc = np.empty(3)
    xn = np.empty(nx)
    for i in range(n):
        for a in range(3):
            acc = 0.0
            for k in range(nx):
                acc += C[a, k] * x[i, k]
            yc[a] = acc
        for a in range(3):
            acc = 0.0
            for b in range(3):
                acc += Rw[a, b] * yc[b]
            y[i, a] = acc * gain[a]
        for a in range(nx):
            acc = 0.0
            for k in range(nx):
                acc += Phi[a, k] * x[i, k]
            acc2 = 0.0
            for k in range(nx):
                acc2 += Lq[a, k] * nrm[i, k]
            xn[a] = acc + acc2
        for a in range(nx):
            x[i, a] = xn[a]


class SensorNoise:
    """Band-limited white Gaussian measurement noise.

    With a bandwidth B, a fresh N(0, sigma^2) value is drawn every ``1 / (2 B)`` s and held
    (sample-and-hold at the Nyquist rate of B; any engine step); without one, a fresh value is
    drawn at every call (white up to the sampling rate).

    Parameters
    ----------
    dim : int
        Components per vehicle (e.g. the measurement size).
    sigma : float or (dim,) array, optional
        Standard deviation (units of the measurement).
    psd : float or (dim,) array, optional
        One-sided power spectral density, units^2 / Hz (needs ``bandwidth``):
        ``sigma = sqrt(psd * bandwidth)``.
    bandwidth : float, optional
        B, Hz.
    first : int, default 0
        The measurement component the first noise component is added to: the noise goes to
        ``y[:, first:first + dim]`` (``first = 10, dim = 3``: the body rates alone, three
        normals a sample instead of thirteen).
    """

    target = "measurement"

    def __init__(
        self, dim: int, sigma=None, psd=None, bandwidth: float | None = None, *, first: int = 0
    ):
        if not (isinstance(dim, (int, np.integer)) and dim >= 1):
            raise ModelError(f"SensorNoise.dim: expected an integer >= 1, got {dim!r}")
        if not (isinstance(first, (int, np.integer)) and first >= 0):
            raise ModelError(f"SensorNoise.first: expected an integer >= 0, got {first!r}")
        if (sigma is None) == (psd is None):
            raise ModelError("SensorNoise: give exactly one of sigma and psd")
        if bandwidth is not None and not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ModelError(f"SensorNoise.bandwidth: expected a number > 0 Hz, got {bandwidth!r}")
        if psd is not None:
            if bandwidth is None:
                raise ModelError("SensorNoise: psd needs a bandwidth (Hz)")
            p = np.broadcast_to(np.asarray(psd, dtype=float), (dim,))
            if np.any(p < 0):
                raise ModelError(f"SensorNoise.psd: expected values >= 0, got {psd!r}")
            sigma = np.sqrt(p * bandwidth)
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (dim,)).copy()
        if np.any(~np.isfinite(s)) or np.any(s < 0):
            raise ModelError(f"SensorNoise.sigma: expected values >= 0, got {sigma!r}")
        self.dim = int(dim)
        self.first = int(first)
        self.sigma = s
        self.bandwidth = bandwidth
        self.hold = None if bandwidth is None else 1.0 / (2.0 * bandwidth)
        self.n = 0

    def reset(self, n: int, rng) -> None:
        """Start ``n`` vehicles; ``rng``: a Generator or a sequence of ``n`` (one per vehicle)."""
        self.n = _check_n(n)
        self._normals = _Normals(self.n, rng, self.dim)
        self._k = None
        self._value = np.zeros((self.n, self.dim))

    def _hold_index(self, t):
        """The hold interval a measurement at ``t`` falls in (a new draw at each change)."""
        return math.floor(t / self.hold + 1e-9)

    def sample(self, t: float, dt: float) -> np.ndarray:
        """Noise (n, dim) for a measurement taken at time t."""
        if self.n == 0:
            raise ModelError("SensorNoise.sample: call reset(n, rng) first")
        if self.hold is None:
            return self.sigma * self._normals()
        k = self._hold_index(t)
        if k != self._k:
            self._k = k
            self._value = self.sigma * self._normals()
        return self._value.copy()

    def values(self, times, dt: float) -> np.ndarray:
        """Noise at each of m successive measurement times, (m, n, dim): row j is bit for
        bit what the j-th of m :meth:`sample` calls would return, and the held value and the
        random streams are left where those calls would leave them."""
        if self.n == 0:
            raise ModelError("SensorNoise.sample: call reset(n, rng) first")
        m = len(times)
        if self.hold is None:
            return self.sigma * self._normals.many(m)
        # the sample each time holds: the value held before (-1) or the j-th fresh draw
        which = np.empty(m, dtype=np.int64)
        fresh = 0
        for j, t in enumerate(times):
            k = self._hold_index(t)
            if k != self._k:
                self._k = k
                fresh += 1
            which[j] = fresh - 1
        out = np.empty((m, self.n, self.dim))
        out[which < 0] = self._value
        if fresh:
            drawn = self.sigma * self._normals.many(fresh)
            out[which >= 0] = drawn[which[which >= 0]]
            self._value = drawn[-1].copy()
        return out


def apply_to_env(env, disturbances, t: float, dt: float) -> None:
    """Zero ``env``'s wind force, wind velocity and external torque, then add every
    disturbance's ``sample(t, dt)`` to its ``target`` field (sensor noise is skipped)."""
    env.wind_force[...] = 0.0
    env.wind_velocity[...] = 0.0
    env.ext_torque[...] = 0.0
    for d in disturbances:
        if getattr(d, "target", None) == "measurement":
            continue
        for key, val in d.sample(t, dt).items():
            getattr(env, key)[...] += val
