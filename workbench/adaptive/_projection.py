"""Projection operator onto a ball ‖w‖ ≤ M (octorotor study, eqs. (25)–(27), Theorem 1).

The continuous form removes the outward radial component of an update on the
boundary; the discrete form takes an explicit Euler step with that projection and
then clamps radially, which keeps the bound exactly (docs/studies/octorotor_it2fnn.md,
control law, adaptive law and projection).
"""

from __future__ import annotations

import numpy as np

from workbench.errors import ModelError

__all__ = ["project_ball", "projection_step", "check_bound"]


def check_bound(M, name: str = "M") -> np.ndarray:
    """Validate a ball radius (scalar or per row) and return it as a float array.

    Raises
    ------
    ModelError
        If any radius is not finite and strictly positive.
    """
    M_arr = np.asarray(M, dtype=float)
    if M_arr.size == 0 or not np.all(np.isfinite(M_arr)) or np.any(M_arr <= 0.0):
        raise ModelError(
            f"projection bound {name} = {np.asarray(M).tolist()!r}: expected a finite radius > 0 "
            "(with M = ||w(0)|| = 0 the weights would be frozen; pass a separate bound M >= ||w(0)||)"
        )
    return M_arr


def project_ball(w, y, M, eps: float = 1e-9) -> np.ndarray:
    """Continuous projection law (27): the weight derivative that keeps ‖w‖ ≤ M.

    .. math::

        \\dot w = \\begin{cases} y & \\|w\\| < M(1-\\varepsilon)
        \\text{ or } w^T y \\le 0 \\\\
        (I - w w^T/\\|w\\|^2)\\, y & \\|w\\| \\ge M(1-\\varepsilon),\\ w^T y > 0
        \\end{cases}

    Parameters
    ----------
    w : (..., n) array
        Current weights (a batch of vectors along the last axis).
    y : (..., n) array
        Unprojected update k Φ r, same shape as ``w``.
    M : float or (...,) array
        Ball radius, > 0 (per vector, broadcast against ``w[..., 0]``).
    eps : float
        Relative boundary tolerance: the boundary test is ‖w‖ ≥ M(1 − eps).

    Returns
    -------
    (..., n) array
        The projected derivative ẇ.

    Examples
    --------
    On the boundary an outward update loses its radial part:

    >>> import numpy as np
    >>> project_ball(np.array([1.0, 0.0]), np.array([2.0, 3.0]), 1.0)
    array([0., 3.])
    """
    w = np.asarray(w, dtype=float)
    y = np.asarray(y, dtype=float)
    if w.shape != y.shape:
        raise ModelError(
            f"project_ball: w has shape {w.shape} but y has shape {y.shape}; expected equal shapes"
        )
    M_arr = check_bound(M)
    nrm2 = np.einsum("...i,...i->...", w, w)
    wy = np.einsum("...i,...i->...", w, y)
    on_bd = (np.sqrt(nrm2) >= M_arr * (1.0 - eps)) & (wy > 0.0)
    safe = np.where(nrm2 > 0.0, nrm2, 1.0)
    radial = (wy / safe)[..., None] * w
    return np.where(on_bd[..., None], y - radial, y)


def projection_step(w, y, M, dt: float, clamp: bool = True, eps: float = 1e-9) -> np.ndarray:
    """One discrete-time step of the projection law: Euler with (27), then the radial clamp.

    Parameters
    ----------
    w, y : (..., n) arrays
        Weights and unprojected update (per second).
    M : float or (...,) array
        Ball radius, > 0.
    dt : float
        Step, s.
    clamp : bool
        Apply w ← w M/‖w‖ when ‖w‖ > M after the step (default).  Without it the
        tangential Euler step raises the norm by O(dt²) each step and the bound is
        lost (kept only as a regression guard).
    eps : float
        Relative boundary tolerance of :func:`project_ball`: the boundary test is
        ‖w‖ ≥ M(1 − eps).

    Returns
    -------
    (..., n) array
        The weights after the step.

    Examples
    --------
    >>> import numpy as np
    >>> w = projection_step(np.array([1.0, 0.0]), np.array([0.0, 1.0]), 1.0, 0.1)
    >>> float(np.linalg.norm(w))
    1.0
    """
    M_arr = check_bound(M)
    w_new = np.asarray(w, dtype=float) + dt * project_ball(w, y, M_arr, eps)
    if clamp:
        nrm = np.sqrt(np.einsum("...i,...i->...", w_new, w_new))
        scale = np.where(nrm > M_arr, M_arr / np.where(nrm > 0, nrm, 1.0), 1.0)
        w_new = w_new * scale[..., None]
    return w_new
