"""Attitude conversions and rotor geometry shared by the linearisation room.

Conventions (docs/interfaces.md): world z up, body x forward / y left / z up,
quaternion scalar first, body -> world; Euler angles ZYX (yaw ψ, pitch θ, roll φ).
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError

__all__ = [
    "quat_from_euler",
    "euler_from_quat",
    "body_rates_from_quat_rate",
    "euler_rates",
    "wrench_matrix",
    "vehicle_inertia",
    "vehicle_k_r",
]


def quat_from_euler(euler):
    """Quaternion (scalar first, body -> world) of ZYX Euler angles.

    Parameters
    ----------
    euler : (..., 3) array
        [φ, θ, ψ] in rad.

    Returns
    -------
    q : (..., 4) array
    """
    e = np.asarray(euler)
    hr, hp, hy = e[..., 0] / 2, e[..., 1] / 2, e[..., 2] / 2
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def euler_from_quat(q):
    """ZYX Euler angles [φ, θ, ψ] (rad) of a quaternion (scalar first, body -> world).

    Parameters
    ----------
    q : (..., 4) array
        Need not be exactly unit; it is normalised first.

    Returns
    -------
    euler : (..., 3) array
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([phi, theta, psi], axis=-1)


def body_rates_from_quat_rate(q, qdot):
    """Body rates ω = 2 vec(q* ⊗ q̇) (rad/s) of a unit quaternion and its derivative.

    Parameters
    ----------
    q, qdot : (..., 4) arrays

    Returns
    -------
    omega : (..., 3) array
    """
    q = np.asarray(q)
    qd = np.asarray(qdot)
    w, v = q[..., :1], -q[..., 1:]  # conjugate
    wd, vd = qd[..., :1], qd[..., 1:]
    vec = w * vd + wd * v + np.cross(v, vd)
    return 2.0 * vec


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
    return np.stack(
        [p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct], axis=-1
    )


def vehicle_inertia(vehicle) -> np.ndarray:
    """The (3, 3) body inertia (kg m²) of a vehicle (diagonal given as (3,) accepted)."""
    inertia = np.asarray(vehicle.inertia, dtype=float)
    if inertia.shape == (3,):
        inertia = np.diag(inertia)
    if inertia.shape != (3, 3):
        raise ModelError(
            f"vehicle {vehicle.name!r}: inertia has shape {inertia.shape}, expected (3, 3) or (3,)"
        )
    return inertia


def vehicle_k_r(vehicle) -> np.ndarray:
    """The (3,) linear rotational-drag coefficients (N m s) of a vehicle."""
    k_r = np.asarray(getattr(vehicle, "k_r", np.zeros(3)), dtype=float)
    if k_r.shape == ():
        k_r = np.full(3, float(k_r))
    if k_r.shape != (3,):
        raise ModelError(f"vehicle {vehicle.name!r}: k_r has shape {k_r.shape}, expected (3,)")
    return k_r


def wrench_matrix(vehicle) -> np.ndarray:
    """Map from rotor thrusts to the body wrench [f, τx, τy, τz].

    Rotor i at position r_i (m) gives thrust F_i along +z_B, the moment r_i × F_i e_z
    and the reaction s_i (k_m,i / k_f,i) F_i about +z_B.

    Returns
    -------
    M : (4, n_rotors) array
        Rows: total thrust (1), τx (m), τy (m), τz (m); wrench = M @ F.
    """
    cols = []
    for rotor in vehicle.rotors:
        px, py, _ = np.asarray(rotor.position, dtype=float)
        cols.append([1.0, py, -px, rotor.spin * rotor.k_m / rotor.k_f])
    return np.array(cols).T
