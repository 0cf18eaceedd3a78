"""Faults as timed events that apply themselves to an :class:`~workbench.dynamics.Env`.

Rotor numbers are 1-based, as in the papers (rotor 1 .. n); ``vehicles`` selects a subset of
the batch (indices, a boolean mask or a slice; all vehicles when None).

Examples
--------
>>> from workbench.dynamics import Env
>>> env = Env(2, 4)
>>> sched = FaultSchedule([RotorLoss(1.0, rotor=2), InertiaChange(12.0, 0.3, vehicles=[1])])
>>> sched.update(1.0, env)
[RotorLoss(t=1.0, rotor=2, vehicles=None)]
>>> env.rotor_effectiveness[:, 1].tolist(), env.inertia_scale.tolist()
([0.0, 0.0], [1.0, 1.0])
>>> _ = sched.update(12.0, env); env.inertia_scale.tolist()
[1.0, 0.3]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ModelError

__all__ = ["RotorLoss", "RotorEffectiveness", "InertiaChange", "FaultSchedule"]


def _check_t(t, name):
    if not (isinstance(t, (int, float)) and math.isfinite(t)):
        raise ModelError(f"{name}.t: expected a finite time in s, got {t!r}")


def _rows(env, vehicles):
    if vehicles is None:
        return slice(None)
    if isinstance(vehicles, slice):
        return vehicles
    idx = np.asarray(vehicles)
    if idx.dtype == bool:
        if idx.shape != (env.n,):
            raise ModelError(
                f"vehicles: expected a boolean mask of shape ({env.n},), got {idx.shape}"
            )
        return idx
    idx = idx.astype(int).ravel()
    if idx.size and (idx.min() < -env.n or idx.max() >= env.n):
        raise ModelError(f"vehicles: expected indices in [0, {env.n}), got {vehicles!r}")
    return idx


def _rotor(env, rotor, name):
    if not (isinstance(rotor, (int, np.integer)) and 1 <= rotor <= env.n_rotors):
        raise ModelError(
            f"{name}.rotor: expected a rotor number in 1..{env.n_rotors}, got {rotor!r}"
        )
    return int(rotor) - 1


@dataclass(frozen=True)
class RotorLoss:
    """At time ``t`` rotor ``rotor`` (1-based) is lost: effectiveness 0, speed forced to 0."""

    t: float
    rotor: int
    vehicles: Any = None

    def __post_init__(self):
        _check_t(self.t, "RotorLoss")

    def apply(self, env) -> None:
        env.rotor_effectiveness[_rows(env, self.vehicles), _rotor(env, self.rotor, "RotorLoss")] = (
            0.0
        )


@dataclass(frozen=True)
class RotorEffectiveness:
    """At time ``t`` rotor ``rotor`` (1-based) keeps only ``factor`` in [0, 1] of its thrust
    and reaction torque."""

    t: float
    rotor: int
    factor: float
    vehicles: Any = None

    def __post_init__(self):
        _check_t(self.t, "RotorEffectiveness")
        if not (isinstance(self.factor, (int, float)) and 0.0 <= self.factor <= 1.0):
            raise ModelError(
                f"RotorEffectiveness.factor: expected a number in [0, 1], got {self.factor!r}"
            )

    def apply(self, env) -> None:
        env.rotor_effectiveness[
            _rows(env, self.vehicles), _rotor(env, self.rotor, "RotorEffectiveness")
        ] = float(self.factor)


@dataclass(frozen=True)
class InertiaChange:
    """At time ``t`` the plant inertia becomes ``factor`` times the nominal one (the
    spherical-UAV study's scenario 3: 0.3); the controller is not told."""

    t: float
    factor: float
    vehicles: Any = None

    def __post_init__(self):
        _check_t(self.t, "InertiaChange")
        if not (
            isinstance(self.factor, (int, float)) and math.isfinite(self.factor) and self.factor > 0
        ):
            raise ModelError(f"InertiaChange.factor: expected a number > 0, got {self.factor!r}")

    def apply(self, env) -> None:
        env.inertia_scale[_rows(env, self.vehicles)] = float(self.factor)


class FaultSchedule:
    """Applies each event once, at the first :meth:`update` with ``t >= event.t``.

    Parameters
    ----------
    events : sequence of RotorLoss, RotorEffectiveness, InertiaChange
        Applied in time order (ties in the given order).
    """

    def __init__(self, events=()):
        events = list(events)
        for e in events:
            if not hasattr(e, "apply") or not hasattr(e, "t"):
                raise ModelError(
                    f"FaultSchedule: expected fault events with t and apply(), got {e!r}"
                )
        self.events = sorted(events, key=lambda e: e.t)
        self.reset()

    def reset(self) -> None:
        """Forget which events have been applied (a new run)."""
        self._next = 0

    def update(self, t: float, env) -> list:
        """Apply the events due at time ``t`` (within 1e-9 s) to ``env``; returns them."""
        done = []
        while self._next < len(self.events) and self.events[self._next].t <= t + 1e-9:
            e = self.events[self._next]
            e.apply(env)
            done.append(e)
            self._next += 1
        return done
