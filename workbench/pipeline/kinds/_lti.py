"""LTI helpers the kinds share: frequency grids, singular values, steps, actuator models."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["frequency_grid", "sigma", "step", "actuator_dynamics", "diag_tf"]


def frequency_grid(center: float, n: int = 300) -> np.ndarray:
    """(n,) log-spaced frequencies, rad/s, three decades below to 2.5 above ``center``."""
    c = math.log10(center)
    return np.logspace(c - 3, c + 2.5, n)


def sigma(sys, omega: np.ndarray) -> np.ndarray:
    """Singular values (min(ny, nu), W) of a continuous LTI system at ``omega`` (rad/s)."""
    import control as ct

    G = np.asarray(ct.ss(sys)(1j * np.asarray(omega, float), squeeze=False))  # (ny, nu, W)
    return np.linalg.svd(np.moveaxis(G, -1, 0), compute_uv=False).T


def diag_tf(num, den, n: int):
    """``diag(num/den)`` with n equal channels, as a StateSpace."""
    import control as ct

    s = ct.ss(ct.tf(num, den))
    return ct.append(*([s] * n)) if n > 1 else s


def step(sys, t: np.ndarray) -> np.ndarray:
    """(T, ny, nu) step responses of a continuous system."""
    import control as ct

    r = ct.step_response(sys, T=t)
    y = np.asarray(r.outputs)  # (ny, nu, T) for MIMO
    if y.ndim == 1:
        y = y[None, None, :]
    elif y.ndim == 2:
        y = y[:, None, :]
    return np.moveaxis(y, -1, 0)


def actuator_dynamics(n: int, tau_m: float, delay: float):
    """(n × n) diagonal actuator model: motor lag times a first-order Padé delay per input.

    Parameters
    ----------
    n : int
        Number of plant inputs.
    tau_m : float
        Motor time constant, s; 0 leaves the lag out.
    delay : float
        Input delay, s, approximated by (1 − s·delay/2)/(1 + s·delay/2); 0 leaves it out.

    Returns
    -------
    StateSpace
        ``diag(1/(tau_m s + 1) · Padé₁(delay))``: unit DC gain, up to 2 n states.

    Examples
    --------
    >>> G = actuator_dynamics(3, 0.0125, 0.003)
    >>> G.nstates, float(abs(G(0.0)[0, 0]))
    (6, 1.0)
    """
    import control as ct

    lag = ct.tf([1.0], [1.0])
    if tau_m > 0:
        lag = lag * ct.tf([1.0], [float(tau_m), 1.0])
    if delay > 0:
        num, den = ct.pade(float(delay), 1)
        lag = lag * ct.tf(num, den)
    one = ct.ss(lag)
    return ct.append(*([one] * n)) if n > 1 else one
