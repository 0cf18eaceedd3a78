"""Cascaded PID: the cascaded PD of :mod:`workbench.controllers.pd` with integral action.

The outer loop becomes ``r̈_des = r̈_T − K_d (ṙ − ṙ_T) − K_p (r − r_T) + K_i ∫(r_T − r) dt``:
the integral enters through the PD law's acceleration feed-forward, so the attitude
map, thrust and allocation are exactly those of :class:`CascadedPD`.  The integral
advances by forward Euler at the controller rate and is clamped to
``|K_i ∫e| <= a_max`` per axis (anti-windup by clamping).
"""

from __future__ import annotations

import copy

import numpy as np

from ..errors import ModelError, SpecError
from .pd import CascadedPD, fill_reference11

__all__ = ["CascadedPID"]


class CascadedPID:
    """Cascaded position PID / attitude PD, following the controller protocol.

    Parameters
    ----------
    vehicle : Vehicle
    ki_pos : (3,) array, 1/s³
        Integral gains on the x, y, z position errors.
    a_max : float, m/s²
        Largest acceleration the integral may command per axis.
    **pd_kwargs
        Gains and options of :class:`CascadedPD` (kp_pos, kd_pos, kp_att, kd_att, rate_hz).

    Examples
    --------
    >>> from workbench.vehicles import load
    >>> c = CascadedPID(load("crazyflie21"), ki_pos=(1.0, 1.0, 2.0)); c.reset(2)
    >>> c.integral.shape
    (2, 3)
    """

    def __init__(self, vehicle, *, ki_pos=(1.0, 1.0, 1.0), a_max: float = 3.0, **pd_kwargs):
        self.pd = CascadedPD(vehicle, **pd_kwargs)
        ki = np.asarray(ki_pos, dtype=float)
        if ki.shape != (3,) or not np.all(np.isfinite(ki)) or np.any(ki < 0):
            raise SpecError("CascadedPID.ki_pos", f"expected three gains >= 0, got {ki_pos!r}")
        if not (np.isfinite(a_max) and a_max > 0):
            raise SpecError("CascadedPID.a_max", f"expected a positive m/s², got {a_max!r}")
        self.ki_pos = ki
        self.a_max = float(a_max)
        self.rate_hz = self.pd.rate_hz
        self.vehicle = vehicle
        self.reset(0)

    def at_rate(self, hz: float) -> CascadedPID:
        c = copy.copy(self)
        c.pd = self.pd.at_rate(hz)
        c.rate_hz = float(hz)
        c.reset(0)
        return c

    def reset(self, n: int) -> None:
        self.pd.reset(n)
        self.integral = np.zeros((int(n), 3))
        self._ref11 = np.zeros((int(n), 11))

    def update(self, t: float, y: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
        """Rotor-speed commands (N, n_rotors), rad/s; ``ref`` as for CascadedPD."""
        n = y.shape[0]
        r11 = self._ref11
        if r11.shape[0] != n:
            raise ModelError(
                f"CascadedPID.update: reset({r11.shape[0]}) was called, got y for N = {n}"
            )
        fill_reference11(ref, r11)
        a_i = np.clip(self.ki_pos * self.integral, -self.a_max, self.a_max)
        r11[:, 6:9] += a_i
        u = self.pd.update(t, y, r11)
        e = r11[:, :3] - y[:, :3]
        self.integral += e / self.rate_hz
        # clamp: the integral never asks for more than a_max
        with np.errstate(divide="ignore"):
            lim = np.where(
                self.ki_pos > 0, self.a_max / np.where(self.ki_pos > 0, self.ki_pos, 1), np.inf
            )
        np.clip(self.integral, -lim, lim, out=self.integral)
        return u
