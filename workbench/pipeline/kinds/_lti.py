"""LTI helpers the kinds share: frequency grids, singular values, steps, diagonal weights."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["frequency_grid", "sigma", "step", "diag_tf"]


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
