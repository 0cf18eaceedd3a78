"""The engine's side of the plant: model construction, environment,
disturbances and faults (the boundary with ``workbench.dynamics``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ModelError, SpecError

__all__ = ["build_model", "make_env", "Disturbances", "schedule_faults", "apply_fault", "input_limits"]


def _is_model(obj) -> bool:
    return all(hasattr(obj, a) for a in ("nx", "nu", "n_rotors", "step", "hover_state", "hover_input"))


def build_model(vehicle_or_model, fid):
    """(plant model, nominal vehicle). At ``asymmetric_geometry`` the plant
    uses ``vehicle.sil_rotors`` when the vehicle has them."""
    if _is_model(vehicle_or_model):
        model = vehicle_or_model
        vehicle = getattr(model, "vehicle", None)
        if fid.asymmetric_geometry and getattr(vehicle, "sil_rotors", None) is not None:
            model = type(model)(vehicle.replace(rotors=vehicle.sil_rotors))
        return model, vehicle
    vehicle = vehicle_or_model
    if not hasattr(vehicle, "rotors"):
        raise SpecError(
            "vehicle_or_model",
            f"expected a workbench Vehicle or a dynamics Model, got {type(vehicle).__name__}",
        )
    from ..dynamics import Model

    plant_vehicle = vehicle
    if fid.asymmetric_geometry and getattr(vehicle, "sil_rotors", None) is not None:
        plant_vehicle = vehicle.replace(rotors=vehicle.sil_rotors)
    return Model(plant_vehicle), vehicle


def make_env(model, n, fid):
    """A per-vehicle environment for n vehicles with the fidelity's actuator flags."""
    kw = dict(instant_motors=not fid.motor_lag, saturate=fid.saturation)
    if hasattr(model, "make_env"):
        return model.make_env(n, **kw)
    from ..dynamics import Env

    return Env.nominal(n, model.n_rotors, **kw)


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
        self.base = {k: np.array(getattr(env, k)) for k in ("wind_force", "wind_velocity", "torque")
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
    if v is None:
        raise ModelError(f"{type(model).__name__}: no vehicle or u_min/u_max to take input limits from")
    lo = [r.omega_min for r in v.rotors]
    hi = [r.omega_max for r in v.rotors]
    if getattr(v, "flaps", None) is not None:
        lo += [v.flaps.angle_min] * v.flaps.count
        hi += [v.flaps.angle_max] * v.flaps.count
    return np.array(lo, float), np.array(hi, float)
