"""Protocols shared by the rooms (neutral, like ``errors`` and ``results``: imports none of them).

Controller
    What :func:`workbench.sim.simulate` calls and every class in
    :mod:`workbench.controllers` implements (docs/interfaces.md, "Controller protocol").
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller"]


@runtime_checkable
class Controller(Protocol):
    """A batched, sampled controller: the simulator's side of the closed loop.

    One object runs a batch of ``N`` vehicles; its internal state (integrators,
    adaptive weights, filter states) lives inside and has one row per vehicle.

    Attributes
    ----------
    rate_hz : float
        How often :meth:`update` is called, Hz. The simulator samples the
        controller every ``1 / rate_hz`` s (a whole number of physics steps) and
        holds its output in between (zero-order hold).

    Methods
    -------
    reset(n)
        Start a batch of ``n`` vehicles: clear the internal state and size it for
        ``n`` rows. Called once per simulation, before the first :meth:`update`.
    update(t, y, ref) -> u
        One sample.

        ``t`` : float, s — simulation time of the sample.

        ``y`` : ndarray ``(N, nx)`` — the measurement; by default the full state
        in the simulator's layout (sampled, and noisy at realistic fidelity):

        ==========================  =====  ==============================================
        slice                       size   content
        ==========================  =====  ==============================================
        ``0:3``                     3      position in the world frame W (z up), m
        ``3:6``                     3      velocity in W, m/s
        ``6:10``                    4      attitude quaternion, scalar first, body → world
        ``10:13``                   3      body rates p, q, r, rad/s
        ``13:13+n_rotors``          n_r    rotor speeds Ω_i, rad/s
        then                        n_f    flap angles, rad (vehicles with flaps only)
        ==========================  =====  ==============================================

        so ``nx = 13 + n_rotors + n_flaps``.

        ``ref`` : ndarray ``(N, nref)`` or None — the reference at ``t``; its
        layout is the controller's own (e.g. positions in W, m, and a yaw, rad);
        None asks for the controller's default set point.

        Returns ``u`` : ndarray ``(N, nu)``, ``nu = n_rotors + n_flaps`` —
        rotor-speed commands Ω_cmd (rad/s), then flap commands (rad). The caller
        does not keep the array past the next call, so a controller may return
        a buffer it reuses.

    Notes
    -----
    A controller whose discrete dynamics depend on its sample time may also
    offer ``at_rate(hz) -> Controller``, a copy for another rate; at ideal
    fidelity the simulator calls it with the physics rate when it exists. It is
    optional and not part of this protocol's ``isinstance`` check.

    Examples
    --------
    The protocol is runtime-checkable: a controller is anything with its three members.

    >>> import workbench as wb
    >>> from workbench.protocols import Controller
    >>> isinstance(wb.controllers.CascadedPD(wb.vehicles.load("crazyflie21")), Controller)
    True
    >>> isinstance(object(), Controller)
    False
    """

    rate_hz: float

    def reset(self, n: int) -> None:
        """Start a batch of ``n`` vehicles."""
        ...

    def update(self, t: float, y: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
        """Actuator commands ``(N, nu)`` from the measurement ``y (N, nx)`` at time ``t``."""
        ...
