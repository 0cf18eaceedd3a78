"""The engine's side of the plant: model construction, environment,
disturbances and faults (the boundary with ``workbench.dynamics``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ModelError, SpecError

__all__ = ["build_model", "make_env", "Disturbances", "schedule_faults", "apply_fault", "input_limits",
           "shift_direction"]


def _is_model(obj) -> bool:
    return all(hasattr(obj, a) for a in ("nx", "nu", "n_rotors", "step", "hover_state", "hover_input"))


def build_model(vehicle_or_model, fid):
    """(plant model, nominal vehicle). The plant is ``Model(vehicle, geometry)``
    with geometry ``"sil"`` at ``asymmetric_geometry=True`` (``vehicle.sil_rotors``
    when the vehicle has them) and ``"nominal"`` otherwise. Any other object
    with the model protocol is used as it is."""
    from ..dynamics import Model

    geometry = "sil" if fid.asymmetric_geometry else "nominal"
    if isinstance(vehicle_or_model, Model):
        vehicle = vehicle_or_model.vehicle
        if vehicle_or_model.geometry == geometry:
            return vehicle_or_model, vehicle
        return Model(vehicle, geometry=geometry), vehicle
    if _is_model(vehicle_or_model):
        return vehicle_or_model, getattr(vehicle_or_model, "vehicle", None)
    if not hasattr(vehicle_or_model, "rotors"):
        raise SpecError(
            "vehicle_or_model",
            f"expected a workbench Vehicle or a dynamics Model, got {type(vehicle_or_model).__name__}",
        )
    return Model(vehicle_or_model, geometry=geometry), vehicle_or_model


def make_env(model, n, fid):
    """A per-vehicle environment for n vehicles with the fidelity's actuator flags
    (``Env.saturate`` covers the speed limits and the motor rate limit)."""
    return model.env(n, instant_motors=not fid.motor_lag, saturate=fid.saturation)


class Disturbances:
    """Resets the disturbance objects with the per-vehicle generators and, for
    each event interval, writes the sum of their samples into the environment."""

    def __init__(self, items, n, rngs, model, env):
        self.items = tuple(items)
        self.env = env
        for d in self.items:
            if not (hasattr(d, "reset") and hasattr(d, "sample")):
                raise SpecError("disturbances", f"{type(d).__name__} has no reset(n, rng)/sample(t, dt)")
            d.reset(n, rngs)
        self.base = {k: np.array(getattr(env, k)) for k in ("wind_force", "wind_velocity", "ext_torque")
                     if hasattr(env, k)}

    def apply(self, t, interval, dt, k):
        if not self.items:
            return
        acc = {k: v.copy() for k, v in self.base.items()}
        for d in self.items:
            s = d.sample(t, interval)
            for key, val in s.items():
                acc[key] += val
        for key, val in acc.items():
            getattr(self.env, key)[...] = val


def schedule_faults(faults, dt, n_steps):
    """[(physics step index, fault)] sorted by time; a fault at time t acts from
    the first physics step at or after t."""
    out = []
    for f in faults:
        t = getattr(f, "t", None)
        if t is None or not math.isfinite(float(t)) or float(t) < 0:
            raise SpecError("faults", f"{f!r}: expected a fault event with a time t >= 0 s")
        k = int(math.ceil(float(t) / dt - 1e-9))
        if k <= n_steps:
            out.append((k, f))
    out.sort(key=lambda kf: kf[0])
    return out


def apply_fault(fault, env, t):
    fault.apply(env)


def input_limits(model):
    """(u_min, u_max), (nu,) each: rotor speed limits then flap angle limits."""
    if hasattr(model, "u_min") and hasattr(model, "u_max"):
        return np.asarray(model.u_min, float).copy(), np.asarray(model.u_max, float).copy()
    v = getattr(model, "vehicle", None)
    rotors = getattr(model, "rotors", None) or getattr(v, "rotors", None)
    if rotors is None:
        raise ModelError(f"{type(model).__name__}: no rotors or u_min/u_max to take input limits from")
    lo = [r.omega_min for r in rotors]
    hi = [r.omega_max for r in rotors]
    if getattr(v, "flaps", None) is not None:
        lo += [v.flaps.angle_min] * v.flaps.count
        hi += [v.flaps.angle_max] * v.flaps.count
    return np.array(lo, float), np.array(hi, float)


def shift_direction(model, vehicle, nr):
    """Thrust-only shift direction of the squared speeds for "compensate"
    clipping: ``Mixer(vehicle).shift`` of the nominal vehicle (the flight
    software's mixer); all ones for a plant without a vehicle."""
    if vehicle is None:
        return np.ones(nr)
    from ..dynamics import Mixer

    v = Mixer(vehicle).shift
    if v is None:
        raise SpecError(
            "fidelity.clipping",
            f"'compensate' needs a thrust-only shift of the squared speeds; the torque rows of "
            f"{vehicle.name!r} admit none",
        )
    return np.ascontiguousarray(v, dtype=float)
