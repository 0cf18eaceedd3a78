"""Vehicle and rotor data: frozen dataclasses and the preset loader."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

from ..errors import ModelError

__all__ = ["Rotor", "Flaps", "Vehicle", "load", "list_presets", "MIXERS"]

#: Mixer / layout names a vehicle can carry.
MIXERS = ("quad_plus", "quad_x", "coaxial", "paper_pairs", "coaxial_flap")

_ROTOR_FIELDS = ("k_f", "k_m", "omega_min", "omega_max", "tau_m", "rate_max", "inertia")


def _frozen_array(a, shape, name) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if arr.shape != shape:
        raise ModelError(
            f"{name}: expected an array of shape {shape}, got shape {arr.shape} ({a!r})"
        )
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name}: expected finite values, got {a!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Rotor:
    """One rotor and its motor.

    Attributes
    ----------
    position : (3,) array
        Rotor hub in the body frame (x forward, y left, z up), m.
    spin : int
        +1 or -1: the reaction torque is ``spin * k_m * Omega**2`` about +z_B; the rotor
        spins about ``-spin * z_B`` (angular momentum ``-spin * inertia * Omega * e_z``).
    k_f : float
        Thrust coefficient, N/(rad/s)^2 (thrust ``k_f Omega^2`` along +z_B).
    k_m : float
        Reaction-torque coefficient, N m/(rad/s)^2.
    omega_min, omega_max : float
        Speed limits, rad/s.
    tau_m : float
        First-order motor time constant, s (``tau_m dOmega/dt + Omega = Omega_cmd``).
    rate_max : float
        Largest ``|dOmega/dt|``, rad/s^2 (``inf`` = no rate limit).
    inertia : float
        Rotor (propeller + rotor bell) inertia J_r about its axis, kg m^2 (0 = no
        gyroscopic torque).

    Examples
    --------
    The Crazyflie's first rotor: thrust k_f Ω² along +z_B, at hover 1788.6 rad/s (m g / 4 each).

    >>> import workbench as wb
    >>> r = wb.vehicles.load("crazyflie21").rotors[0]
    >>> r.k_f, r.omega_max, r.position.tolist()
    (2.3e-08, 2500.0, [0.046, 0.0, 0.0])
    >>> round(r.k_f * 1788.6**2 * 4, 4)  # N, the Crazyflie's weight
    0.2943
    """

    position: np.ndarray
    spin: int
    k_f: float
    k_m: float
    omega_min: float = 0.0
    omega_max: float = math.inf
    tau_m: float = 0.0
    rate_max: float = math.inf
    inertia: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "position", _frozen_array(self.position, (3,), "rotor.position"))
        if self.spin not in (1, -1):
            raise ModelError(f"rotor.spin: expected +1 or -1, got {self.spin!r}")
        object.__setattr__(self, "spin", int(self.spin))
        for name in _ROTOR_FIELDS:
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ModelError(f"rotor.{name}: expected a number, got {v!r}") from None
            if math.isnan(v) or v < 0:
                raise ModelError(f"rotor.{name}: expected a number >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("k_f", "omega_max", "rate_max"):
            if getattr(self, name) <= 0:
                raise ModelError(
                    f"rotor.{name}: expected a number > 0, got {getattr(self, name)!r}"
                )
        for name in ("k_f", "k_m", "omega_min", "tau_m", "inertia"):
            if math.isinf(getattr(self, name)):
                raise ModelError(
                    f"rotor.{name}: expected a finite number, got {getattr(self, name)!r}"
                )
        if self.omega_min > self.omega_max:
            raise ModelError(
                f"rotor.omega_min: expected omega_min <= omega_max = {self.omega_max}, got {self.omega_min}"
            )


@dataclass(frozen=True, eq=False)
class Flaps:
    """Thrust-vectoring flaps (the spherical UAV, docs/studies/spherical_uav_nndob.md).

    Attributes
    ----------
    count : int
        Number of flap angles (2: alpha_1 tilts the thrust about x_B, alpha_2 about y_B).
    angle_min, angle_max : float
        Flap-angle range, rad.
    tau : float
        First-order flap time constant, s (0 = instantaneous).
    d_V : float
        Distance of the point where the vectored force acts below the body origin, m.

    Examples
    --------
    The spherical UAV's two flaps tilt the thrust by at most ±45°.

    >>> import math
    >>> import workbench as wb
    >>> flaps = wb.vehicles.load("spherical_uav").flaps
    >>> flaps.count, math.degrees(flaps.angle_max)
    (2, 45.0)
    """

    count: int = 2
    angle_min: float = -math.pi / 4
    angle_max: float = math.pi / 4
    tau: float = 0.0
    d_V: float = 0.0

    def __post_init__(self):
        if self.count != 2:
            raise ModelError(f"flaps.count: expected 2, got {self.count!r}")
        for name in ("angle_min", "angle_max", "tau", "d_V"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ModelError(f"flaps.{name}: expected a number, got {v!r}") from None
            if not math.isfinite(v):
                raise ModelError(f"flaps.{name}: expected a finite number, got {v!r}")
            object.__setattr__(self, name, v)
        if self.tau < 0:
            raise ModelError(f"flaps.tau: expected a number >= 0, got {self.tau!r}")
        if not (-math.pi / 2 < self.angle_min < self.angle_max < math.pi / 2):
            raise ModelError(
                f"flaps.angle_min/angle_max: expected -pi/2 < min < max < pi/2, "
                f"got [{self.angle_min}, {self.angle_max}]"
            )


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A multirotor: rigid body, rotors, optional flaps, with units and sources.

    Attributes
    ----------
    name : str
        Preset name (or a user's name).
    mass : float
        kg.
    inertia : (3, 3) array
        Inertia about the centre of mass in body axes, kg m^2 (symmetric positive definite).
    g : float
        Gravity, m/s^2.
    rotors : tuple of Rotor
        Rotor 1 .. n (1-based in the papers, index 0 .. n-1 here).
    k_r : (3,) array
        Body rotational drag, N m s per axis (torque ``-k_r * omega``).
    drag : (3,) array
        Translational drag in body axes, N s/m (force ``-drag * v_rel`` in body axes).
    thrust_cap : float or None
        Total-thrust limit of the allocation, N (Bebop 2: 18.6 N), or None.
    mixer : str
        Layout / mixer name, one of :data:`MIXERS`.
    flaps : Flaps or None
        Thrust-vectoring flaps (spherical UAV) or None.
    sil_rotors : tuple of Rotor or None
        Rotor geometry used at realistic fidelity (Bebop 2's asymmetric RotorS positions), or
        None when it is the nominal one.
    sources : dict
        ``{"dotted.name": {"value", "unit", "source", "guess"}}`` for the report.
    description : str

    Examples
    --------
    >>> import workbench as wb
    >>> v = wb.vehicles.load("crazyflie21")
    >>> v.mass, v.n_rotors, v.mixer, round(v.weight, 4)
    (0.03, 4, 'quad_plus', 0.2943)
    >>> v.sources["mass"]["unit"]
    'kg'
    """

    name: str
    mass: float
    inertia: np.ndarray
    rotors: tuple
    g: float = 9.81
    k_r: np.ndarray = field(default_factory=lambda: np.zeros(3))
    drag: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thrust_cap: float | None = None
    mixer: str = "quad_plus"
    flaps: Flaps | None = None
    sil_rotors: tuple | None = None
    sources: dict = field(default_factory=dict)
    description: str = ""

    def __post_init__(self):
        for name in ("mass", "g"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ModelError(f"{name}: expected a number > 0, got {v!r}") from None
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"{name}: expected a finite number > 0, got {v!r}")
            object.__setattr__(self, name, v)
        J = np.array(self.inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        J = _frozen_array(J, (3, 3), "inertia")
        if not np.allclose(J, J.T, rtol=0, atol=1e-12 * np.abs(J).max()):
            raise ModelError(f"inertia: expected a symmetric 3x3 matrix, got {J.tolist()}")
        if np.linalg.eigvalsh(J).min() <= 0:
            raise ModelError(f"inertia: expected a positive definite matrix, got {J.tolist()}")
        object.__setattr__(self, "inertia", J)
        for name in ("k_r", "drag"):
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim == 0:
                a = np.full(3, float(a))
            a = _frozen_array(a, (3,), name)
            if np.any(a < 0):
                raise ModelError(f"{name}: expected values >= 0, got {a.tolist()}")
            object.__setattr__(self, name, a)
        if self.thrust_cap is not None:
            try:
                cap = float(self.thrust_cap)
            except (TypeError, ValueError):
                raise ModelError(
                    f"thrust_cap: expected a number > 0 or None, got {self.thrust_cap!r}"
                ) from None
            if not cap > 0:
                raise ModelError(
                    f"thrust_cap: expected a number > 0 or None, got {self.thrust_cap!r}"
                )
            object.__setattr__(self, "thrust_cap", cap)
        if self.mixer not in MIXERS:
            raise ModelError(f"mixer: expected one of {MIXERS}, got {self.mixer!r}")
        rotors = tuple(self.rotors)
        if not rotors or not all(isinstance(r, Rotor) for r in rotors):
            raise ModelError(f"rotors: expected a non-empty sequence of Rotor, got {self.rotors!r}")
        object.__setattr__(self, "rotors", rotors)
        if self.sil_rotors is not None:
            sil = tuple(self.sil_rotors)
            if len(sil) != len(rotors) or not all(isinstance(r, Rotor) for r in sil):
                raise ModelError(
                    f"sil_rotors: expected {len(rotors)} Rotor objects or None, got {self.sil_rotors!r}"
                )
            object.__setattr__(self, "sil_rotors", sil)
        if (self.mixer == "coaxial_flap") != (self.flaps is not None):
            raise ModelError(
                f"flaps: the mixer 'coaxial_flap' needs flaps and only it has them; "
                f"got mixer={self.mixer!r}, flaps={self.flaps!r}"
            )
        if self.flaps is not None and len(rotors) != 2:
            raise ModelError(
                f"rotors: a flap-vectored vehicle needs 2 coaxial rotors, got {len(rotors)}"
            )

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def n_flaps(self) -> int:
        """Number of flap angles (0 without flaps)."""
        return 0 if self.flaps is None else self.flaps.count

    @property
    def weight(self) -> float:
        """m g, N."""
        return self.mass * self.g

    def replace(self, **changes) -> Vehicle:
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------------
# presets


def list_presets() -> list[str]:
    """Names of the vehicle presets shipped with the workbench.

    Returns
    -------
    list of str
        The preset names (file names of ``vehicles/presets/*.toml`` without the suffix),
        sorted.

    Examples
    --------
    >>> list_presets()
    ['bebop2', 'crazyflie21', 'octorotor', 'spherical_uav']
    """
    root = resources.files(__package__) / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _read_preset(name: str) -> dict:
    if not isinstance(name, str) or name not in list_presets():
        raise ModelError(f"vehicle: unknown preset {name!r}; expected one of {list_presets()}")
    text = (resources.files(__package__) / "presets" / f"{name}.toml").read_text()
    return tomllib.loads(text)


def _entry(table: dict, key: str, where: str) -> dict:
    try:
        e = table[key]
    except KeyError:
        raise ModelError(f"preset {where}.{key}: missing") from None
    if not isinstance(e, dict) or "value" not in e:
        raise ModelError(f"preset {where}.{key}: expected a table with value, unit, source")
    return e


def _record(sources: dict, dotted: str, e: dict) -> Any:
    sources[dotted] = {
        "value": copy.deepcopy(e["value"]),
        "unit": e.get("unit", ""),
        "source": e.get("source", ""),
        "guess": bool(e.get("guess", False)),
    }
    return e["value"]


#: Override names accepted by :func:`load` and what they mean.
OVERRIDES = {
    "mass": "body mass, kg (number > 0)",
    "g": "gravity, m/s^2 (number > 0)",
    "inertia": "inertia, kg m^2 ((3,) diagonal or (3, 3) SPD)",
    "k_r": "rotational drag, N m s (number or (3,) >= 0)",
    "drag": "translational drag, N s/m (number or (3,) >= 0)",
    "thrust_cap": "total thrust cap, N (number > 0 or None)",
    "mixer": "mixer name (octorotor: 'coaxial' or 'paper_pairs')",
    "k_f": "thrust coefficient of every rotor, N/(rad/s)^2",
    "k_m": "reaction-torque coefficient of every rotor, N m/(rad/s)^2",
    "omega_min": "lower speed limit of every rotor, rad/s",
    "omega_max": "upper speed limit of every rotor, rad/s",
    "tau_m": "motor time constant of every rotor, s",
    "rate_max": "motor rate limit of every rotor, rad/s^2 (inf = none)",
    "rotor_inertia": "rotor inertia J_r of every rotor, kg m^2",
    "flap_tau": "flap time constant, s",
    "flap_max": "flap angle limit (symmetric), rad",
    "d_V": "flap force offset below the centre, m",
    "name": "vehicle name",
}


#: An override adjusts a vehicle: a scalar may move this far from the preset's value.
OVERRIDE_RANGE = 100.0


def _check_override(key, value, preset, unit):
    """Refuse booleans and scalars more than :data:`OVERRIDE_RANGE`× from the preset's value."""
    if isinstance(value, bool):
        raise ModelError(f"{key}: got {value!r}; expected a number{f' ({unit})' if unit else ''}")
    try:
        v, p = float(value), float(preset)
    except (TypeError, ValueError):
        return  # arrays and tables are checked by the Vehicle itself
    if math.isfinite(v) and math.isfinite(p) and v > 0 and p > 0:
        if not (p / OVERRIDE_RANGE <= v <= p * OVERRIDE_RANGE):
            raise ModelError(
                f"{key}: got {v:g} {unit}, {v / p:.3g}× the preset's {p:g} {unit}; an override adjusts "
                f"a vehicle by at most {OVERRIDE_RANGE:g}× (define a preset for another vehicle)"
            )


def load(name: str, **overrides) -> Vehicle:
    """Load a vehicle preset, optionally overriding some of its values.

    Parameters
    ----------
    name : str
        One of :func:`list_presets`.
    **overrides
        Field overrides, see :data:`OVERRIDES` (e.g. ``mass=0.029``, ``omega_max=2600``
        applied to every rotor, ``k_r=2e-5``, ``mixer="paper_pairs"``).

    Returns
    -------
    Vehicle
        Frozen; ``vehicle.sources`` holds the unit, source and guess flag of every value
        (overridden values are marked ``source = "override"``).

    Raises
    ------
    ModelError
        Unknown preset or override name, or a bad value (the message names the field, the
        value and what was expected).

    Examples
    --------
    Hover speed of the Crazyflie 2.1 (docs/studies/crazyflie_wind_and_rotor_failure.md):

    >>> v = load("crazyflie21")
    >>> r = v.rotors[0]
    >>> round(float(np.sqrt(v.mass * v.g / (4 * r.k_f))), 1)
    1788.6
    """
    data = _read_preset(name)
    for key in overrides:
        if key not in OVERRIDES:
            raise ModelError(
                f"load({name!r}): unknown override {key!r}={overrides[key]!r}; expected one of "
                f"{sorted(OVERRIDES)}"
            )
    src: dict = {}
    body, rot = data["body"], data["rotors"]
    mixer = overrides.get("mixer", data["mixer"])
    mixers = data.get("mixers")
    if "mixer" in overrides:
        allowed = sorted(mixers) if mixers else [data["mixer"]]
        if mixer not in allowed:
            raise ModelError(f"mixer: expected one of {allowed} for {name!r}, got {mixer!r}")
    kw: dict = {}
    for key in ("mass", "g", "inertia", "k_r", "drag"):
        kw[key] = _record(src, key, _entry(body, key, "body"))
    kw["thrust_cap"] = (
        _record(src, "thrust_cap", body["thrust_cap"]) if "thrust_cap" in body else None
    )
    positions = _record(src, "rotors.positions", _entry(rot, "positions", "rotors"))
    if mixers:
        spin = _record(src, "rotors.spin", _entry(mixers[mixer], "spin", f"mixers.{mixer}"))
    else:
        spin = _record(src, "rotors.spin", _entry(rot, "spin", "rotors"))
    if "arm" in rot:
        _record(src, "rotors.arm", rot["arm"])
    n = len(positions)
    per: dict = {}
    for key in _ROTOR_FIELDS:
        v = _record(src, f"rotors.{key}", _entry(rot, key, "rotors"))
        per[key] = list(v) if isinstance(v, list) else [v] * n
    # overrides
    for key in ("mass", "g", "inertia", "k_r", "drag", "thrust_cap"):
        if key in overrides:
            _check_override(key, overrides[key], kw[key], src.get(key, {}).get("unit", ""))
            kw[key] = overrides[key]
            src[key] = {
                "value": overrides[key],
                "unit": src.get(key, {}).get("unit", ""),
                "source": "override",
                "guess": False,
            }
    for key in _ROTOR_FIELDS:
        okey = "rotor_inertia" if key == "inertia" else key
        if okey in overrides:
            v = overrides[okey]
            per[key] = [v] * n
            src[f"rotors.{key}"] = {
                "value": v,
                "unit": src[f"rotors.{key}"]["unit"],
                "source": "override",
                "guess": False,
            }
    if mixers:
        src["mixer"] = {
            "value": mixer,
            "unit": "",
            "source": "override" if "mixer" in overrides else "preset default",
            "guess": False,
        }

    def make_rotors(pos):
        out = []
        for i in range(n):
            try:
                out.append(
                    Rotor(position=pos[i], spin=spin[i], **{k: per[k][i] for k in _ROTOR_FIELDS})
                )
            except ModelError as exc:
                raise ModelError(f"{name} rotor {i + 1}: {exc}") from None
        return tuple(out)

    rotors = make_rotors(positions)
    sil = None
    if "sil_rotors" in data:
        sil = make_rotors(
            _record(
                src, "sil_rotors.positions", _entry(data["sil_rotors"], "positions", "sil_rotors")
            )
        )
    flaps = None
    if "flaps" in data:
        fl = data["flaps"]
        fkw = {
            k: _record(src, f"flaps.{k}", _entry(fl, k, "flaps"))
            for k in ("count", "angle_min", "angle_max", "tau", "d_V")
        }
        if "flap_tau" in overrides:
            fkw["tau"] = overrides["flap_tau"]
            src["flaps.tau"].update(value=overrides["flap_tau"], source="override", guess=False)
        if "flap_max" in overrides:
            fm = overrides["flap_max"]
            try:
                fm = float(fm)
            except (TypeError, ValueError):
                raise ModelError(f"flap_max: expected a number in (0, pi/2), got {fm!r}") from None
            fkw["angle_min"], fkw["angle_max"] = -fm, fm
            src["flaps.angle_max"].update(value=fm, source="override", guess=False)
            src["flaps.angle_min"].update(value=-fm, source="override", guess=False)
        if "d_V" in overrides:
            fkw["d_V"] = overrides["d_V"]
            src["flaps.d_V"].update(value=overrides["d_V"], source="override", guess=False)
        flaps = Flaps(**fkw)
    else:
        for key in ("flap_tau", "flap_max", "d_V"):
            if key in overrides:
                raise ModelError(f"{key}: {name!r} has no flaps; got {key}={overrides[key]!r}")
    return Vehicle(
        name=overrides.get("name", data["name"]),
        mixer=mixer,
        rotors=rotors,
        sil_rotors=sil,
        flaps=flaps,
        sources=src,
        description=data.get("description", ""),
        **kw,
    )
