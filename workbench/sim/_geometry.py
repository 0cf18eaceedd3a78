"""Attitude helpers for logged states (quaternion scalar first, body→world)."""

from __future__ import annotations

import numpy as np

from ..dynamics import quat_to_euler

__all__ = ["quat_to_euler", "tilt_angle"]


def tilt_angle(q: np.ndarray) -> np.ndarray:
    """Angle between body z and world z, rad, for (..., 4) quaternions.

    ``cos(tilt) = R[2, 2] = 1 − 2 (x² + y²)`` for a unit quaternion; the
    quaternion is normalised first.

    Parameters
    ----------
    q : (..., 4) array
        Attitude quaternions, scalar first (need not be unit).

    Returns
    -------
    (...,) array
        Tilt angles, rad, in [0, π].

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
