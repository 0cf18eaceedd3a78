"""Vehicles: rigid-body and rotor data, and presets with units and sources.

Data classes
    :class:`Vehicle`, :class:`Rotor`, :class:`Flaps` — frozen, validated on construction.
Presets
    :func:`load` (``load("crazyflie21", mass=0.029)``), :func:`list_presets`; the preset data
    files live in ``workbench/vehicles/presets/*.toml``, every value with its unit, source and a
    ``guess`` flag, kept in ``Vehicle.sources``.

Examples
--------
>>> from workbench import vehicles
>>> v = vehicles.load("crazyflie21", mass=0.029)  # a preset with an override
>>> v.mass, v.sources["mass"]["value"], "crazyflie21" in vehicles.list_presets()
(0.029, 0.029, True)
"""

from ._vehicle import MIXERS, OVERRIDES, Flaps, Rotor, Vehicle, list_presets, load  # data + presets

__all__ = ["Vehicle", "Rotor", "Flaps", "load", "list_presets", "MIXERS", "OVERRIDES"]
