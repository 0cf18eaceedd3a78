"""Attitude conversions and rotor geometry shared by the linearisation room.

Quaternion <-> Euler conversions, the quaternion product and the rotor effectiveness come
from the dynamics room (:func:`workbench.dynamics.euler_to_quat`,
:func:`~workbench.dynamics.quat_to_euler`, :func:`~workbench.dynamics.quat_multiply`,
:func:`~workbench.dynamics.allocation.effectiveness`); this module only adds what the
linearisation needs on top of them.

Conventions (docs/interfaces.md): world z up, body x forward / y left / z up,
quaternion scalar first, body -> world; Euler angles ZYX (yaw ψ, pitch θ, roll φ).
"""

from __future__ import annotations

import numpy as np

from ..dynamics import quat_multiply, quat_to_euler
from ..dynamics.allocation import effectiveness

__all__ = [
    "euler_from_quat",
    "body_rates_from_quat_rate",
    "euler_rates",
    "wrench_matrix",
]


def euler_from_quat(q):
    """ZYX Euler angles [φ, θ, ψ] (rad) of a quaternion (scalar first, body -> world).

    :func:`workbench.dynamics.quat_to_euler` of the normalised quaternion.

    Parameters
    ----------
    q : (..., 4) array
        Need not be exactly unit; it is normalised first.

    Returns
    -------
    euler : (..., 3) array

    Examples
    --------
    >>> np.round(euler_from_quat([2.0, 0.0, 0.0, 0.0]), 12) + 0.0
    array([0., 0., 0.])
    """
    q = np.asarray(q, dtype=float)
    return quat_to_euler(q / np.linalg.norm(q, axis=-1, keepdims=True))


def body_rates_from_quat_rate(q, qdot):
    """Body rates ω = 2 vec(q* ⊗ q̇) (rad/s) of a unit quaternion and its derivative.

    Parameters
    ----------
    q, qdot : (..., 4) arrays

    Returns
    -------
    omega : (..., 3) array
    """
    q_conj = np.asarray(q, dtype=float) * [1.0, -1.0, -1.0, -1.0]
    return 2.0 * quat_multiply(q_conj, qdot)[..., 1:]


def euler_rates(euler, omega):
    """ZYX Euler-angle rates [φ̇, θ̇, ψ̇] (rad/s) from body rates ω = [p, q, r].

    Parameters
    ----------
    euler : (..., 3) array, rad
    omega : (..., 3) array, rad/s
    """
    e = np.asarray(euler)
    w = np.asarray(omega)
    phi, theta = e[..., 0], e[..., 1]
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    sf, cf, tt, ct = np.sin(phi), np.cos(phi), np.tan(theta), np.cos(theta)
    return np.stack([p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct], axis=-1)


def wrench_matrix(vehicle) -> np.ndarray:
    """Map from rotor thrusts to the body wrench [f, τx, τy, τz].

    Rotor i at position r_i (m) gives thrust F_i along +z_B, the moment r_i × F_i e_z
    and the reaction s_i (k_m,i / k_f,i) F_i about +z_B: the dynamics room's
    :func:`~workbench.dynamics.allocation.effectiveness` (squared speeds -> wrench) with
    column i divided by k_f,i.

    Returns
    -------
    M : (4, n_rotors) array
        Rows: total thrust (1), τx (m), τy (m), τz (m); wrench = M @ F.
    """
    rotors = vehicle.rotors
    return effectiveness(rotors) / np.array([r.k_f for r in rotors], dtype=float)
