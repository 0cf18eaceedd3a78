"""Fidelity levels, sensor models and divergence bounds of a simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from ..errors import SpecError
from ..results import Result

__all__ = ["Fidelity", "Sensors", "Bounds", "CLIPPING_STRATEGIES"]

#: Rotor-speed clipping strategies the engine applies to the commanded speeds
#: at ``saturation=True`` (the names of ``workbench.dynamics.STRATEGIES``):
#:
#: * ``"naive"`` — clip each Ω_i to [ω_min, ω_max] (the Bebop 2 SIL study's baseline);
#: * ``"compensate"`` — Algorithm 1 of docs/studies/bebop2_sil.md on the squared
#:   commands: shift
#:   them along the mixer's thrust-only direction (all ones when the torque
#:   rows sum to zero) until the lowest meets ω_min² (or else the highest meets
#:   ω_max²), then clip; the torques are kept and only the thrust changes.
CLIPPING_STRATEGIES = ("naive", "compensate")


@dataclass(frozen=True)
class Fidelity(Result):
    """What the simulator models (docs/interfaces.md, "Fidelity levels").

    Every switch is independent; the two presets are :meth:`ideal`
    (model-in-the-loop) and :meth:`realistic` (software-in-the-loop-like).

    Parameters
    ----------
    name : str
        Label carried into results.
    controller_rates : bool
        True: controllers run at their own ``rate_hz`` with zero-order hold.
        False: every physics step (through ``at_rate(1/dt)`` when the
        controller offers it).
    controller_delay : bool
        One-sample computation delay: the command computed at sample k is
        applied from sample k+1 on (the first sample applies the hover input).
    motor_lag : bool
        First-order motor lag and rate limits of each rotor (``Rotor.tau_m``,
        ``Rotor.rate_max``); False makes the motors instantaneous.
    saturation : bool
        Rotor-speed saturation: commands are clipped with ``clipping`` and the
        plant keeps Ω in [ω_min, ω_max].
    clipping : str
        One of :data:`CLIPPING_STRATEGIES`.
    sensor_noise : bool
        Add the sensor model's white noise to the measurement.
    sensor_rates : bool
        Sample each sensor group at its own rate (held in between); False
        samples every physics step.
    asymmetric_geometry : bool
        Use ``Vehicle.sil_rotors`` for the plant when the vehicle has them
        (the controller keeps the nominal vehicle).
    reversible_rotors : bool
        Rotors that can pull: thrust ``k_f Ω|Ω|`` and reaction torque
        ``k_m Ω|Ω|``, speeds in [−ω_max, ω_max] (``Env.reversible``). Physically
        impossible for fixed-pitch rotors; only for reproducing "as in the paper"
        runs without a zero-thrust floor. Left out of :meth:`to_dict` when False.

    Examples
    --------
    >>> from workbench.sim import Fidelity
    >>> f = Fidelity.realistic()
    >>> f.name, f.motor_lag, f.saturation, Fidelity.ideal().motor_lag
    ('realistic', True, True, False)
    """

    name: str = "custom"
    controller_rates: bool = False
    controller_delay: bool = False
    motor_lag: bool = False
    saturation: bool = False
    clipping: str = "naive"
    sensor_noise: bool = False
    sensor_rates: bool = False
    asymmetric_geometry: bool = False
    reversible_rotors: bool = False

    def __post_init__(self):
        if self.clipping not in CLIPPING_STRATEGIES:
            raise SpecError(
                "fidelity.clipping",
                f"unknown clipping strategy {self.clipping!r}; expected one of {CLIPPING_STRATEGIES}",
            )
        for f in fields(self):
            if f.type == "bool" and not isinstance(getattr(self, f.name), (bool, np.bool_)):
                raise SpecError(
                    f"fidelity.{f.name}", f"expected a bool, got {getattr(self, f.name)!r}"
                )

    @classmethod
    def ideal(cls, **overrides) -> Fidelity:
        """Controller every physics step, instantaneous motors, no saturation,
        perfect sensors."""
        return replace(cls(name="ideal"), **overrides)

    @classmethod
    def realistic(cls, **overrides) -> Fidelity:
        """Own controller rates with ZOH, motor lag and rate limits, speed
        saturation (``clipping="naive"``), sampled noisy sensors, asymmetric rotor
        geometry where the vehicle has it. The one-sample computation delay is
        off unless ``controller_delay=True`` is passed."""
        base = cls(
            name="realistic",
            controller_rates=True,
            controller_delay=False,
            motor_lag=True,
            saturation=True,
            clipping="naive",
            sensor_noise=True,
            sensor_rates=True,
            asymmetric_geometry=True,
        )
        return replace(base, **overrides)

    @classmethod
    def resolve(cls, fidelity) -> Fidelity:
        """A :class:`Fidelity` from a preset name or an instance."""
        if isinstance(fidelity, Fidelity):
            return fidelity
        if isinstance(fidelity, str):
            if fidelity == "ideal":
                return cls.ideal()
            if fidelity == "realistic":
                return cls.realistic()
        raise SpecError(
            "fidelity",
            f"got {fidelity!r}; expected 'ideal', 'realistic' or a Fidelity(...)",
        )

    def to_dict(self) -> dict:
        """JSON-able copy of the switches (``reversible_rotors`` only when True)."""
        d = super().to_dict()
        if not self.reversible_rotors:
            d.pop("reversible_rotors")
        return d


def _period_steps(rate_hz: float, dt: float, what: str) -> int:
    """Number of physics steps per sample of a rate; the sample period must be
    a whole number of physics steps."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise SpecError(what, f"rate must be a number in Hz, got {rate_hz!r}") from None
    if not math.isfinite(rate) or rate <= 0.0:
        raise SpecError(what, f"rate must be a positive number of Hz, got {rate_hz!r}")
    k = 1.0 / (rate * dt)
    kr = int(round(k))
    if kr < 1 or abs(k - kr) > 1e-6 * max(1.0, k):
        raise SpecError(
            what,
            f"rate {rate:g} Hz is not the physics rate {1.0 / dt:g} Hz divided by a whole "
            f"number (period = {k:.6g} physics steps)",
        )
    return kr


@dataclass(frozen=True)
class Sensors(Result):
    """Sampled, noisy measurement of the full state (layout of docs/interfaces.md).

    Each group is sampled at its own rate and held in between (at
    ``sensor_rates=True``) and gets zero-mean white Gaussian noise of the
    given standard deviation (at ``sensor_noise=True``). Rotor speeds and flap
    angles pass through at the physics rate without noise.

    Parameters
    ----------
    position_hz, position_std : float
        Position sensor (motion capture): Hz and m per axis.
    velocity_hz, velocity_std : float
        Velocity estimate: Hz and m/s per axis.
    attitude_hz, attitude_std : float
        Attitude estimate: Hz and rad per axis (a small rotation applied in the
        body frame, then the quaternion is renormalised).
    rate_hz, rate_std : float
        Gyro: Hz and rad/s per axis.

    Notes
    -----
    The defaults are an indoor motion-capture Crazyflie setting (order of
    magnitude, not a datasheet): 100 Hz positions to 1 mm, 100 Hz velocities
    to 1 cm/s, 500 Hz attitude to 0.3°, 1 kHz gyro to 0.01 rad/s.

    Examples
    --------
    >>> from workbench.sim import Sensors
    >>> s = Sensors()
    >>> s.position_hz, s.attitude_hz, s.rate_hz
    (100.0, 500.0, 1000.0)
    """

    position_hz: float = 100.0
    position_std: float = 1e-3
    velocity_hz: float = 100.0
    velocity_std: float = 1e-2
    attitude_hz: float = 500.0
    attitude_std: float = 5e-3
    rate_hz: float = 1000.0
    rate_std: float = 1e-2

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            ok = isinstance(v, (int, float)) and math.isfinite(v)
            ok = ok and (v > 0 if f.name.endswith("_hz") else v >= 0)
            if not ok:
                raise SpecError(
                    f"sensors.{f.name}",
                    f"expected a finite {'positive' if f.name.endswith('_hz') else 'non-negative'} number, got {v!r}",
                )


@dataclass(frozen=True)
class Bounds(Result):
    """Per-vehicle validity bounds; leaving them stops that vehicle.

    Parameters
    ----------
    max_tilt : float
        Largest angle between body z and world z, rad (default 90°).
    max_rate : float
        Largest body-rate norm ‖ω‖, rad/s (default 200 rad/s, above the
        ≈ 91 rad/s spinning hover of the Crazyflie after a rotor loss).
    box_lo, box_hi : (3,) tuple of float
        Position box in W, m (default ±100 m on each axis).

    Examples
    --------
    A vehicle that tilts past 90° or spins faster than 200 rad/s is flagged as diverged.

    >>> import math
    >>> from workbench.sim import Bounds
    >>> b = Bounds()
    >>> b.max_tilt == math.pi / 2, b.max_rate
    (True, 200.0)
    """

    max_tilt: float = math.pi / 2
    max_rate: float = 200.0
    box_lo: tuple = (-100.0, -100.0, -100.0)
    box_hi: tuple = (100.0, 100.0, 100.0)

    def __post_init__(self):
        for name in ("max_tilt", "max_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise SpecError(f"bounds.{name}", f"expected a positive number, got {v!r}")
        lo = np.asarray(self.box_lo, dtype=float)
        hi = np.asarray(self.box_hi, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise SpecError(
                "bounds.box_lo/box_hi",
                f"expected two 3-vectors with box_lo < box_hi, got {self.box_lo!r}, {self.box_hi!r}",
            )
        object.__setattr__(self, "box_lo", tuple(float(v) for v in lo))
        object.__setattr__(self, "box_hi", tuple(float(v) for v in hi))
