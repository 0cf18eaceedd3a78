"""Attitude helpers for logged states (quaternion scalar first, body→world)."""

from __future__ import annotations

import numpy as np

__all__ = ["quat_to_euler", "tilt_angle"]


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles of body→world quaternions.

    Parameters
    ----------
    q : (..., 4) array
        Unit quaternions ``[w, x, y, z]`` (scalar first), body→world.

    Returns
    -------
    (..., 3) array
        ``[roll φ, pitch θ, yaw ψ]`` in rad, with ``R = Rz(ψ) Ry(θ) Rx(φ)``.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.deg2rad(30.0)
    >>> q = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])   # 30° about x
    >>> np.rad2deg(quat_to_euler(q)).round(6).tolist()
    [30.0, 0.0, 0.0]
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
    pitch = np.arcsin(s)
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def tilt_angle(q: np.ndarray) -> np.ndarray:
    """Angle between body z and world z, rad, for (..., 4) quaternions.

    ``cos(tilt) = R[2, 2] = 1 − 2 (x² + y²)`` for a unit quaternion; the
    quaternion is normalised first.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.deg2rad(100.0)
    >>> float(np.rad2deg(tilt_angle(np.array([np.cos(a / 2), 0, np.sin(a / 2), 0]))).round(9))
    100.0
    """
    q = np.asarray(q, dtype=float)
    n2 = np.sum(q * q, axis=-1)
    c = 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2) / n2
    return np.arccos(np.clip(c, -1.0, 1.0))
