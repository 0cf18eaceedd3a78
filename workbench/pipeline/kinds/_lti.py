"""LTI helpers the kinds share: frequency grids, singular values, steps, diagonal weights."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["frequency_grid", "response", "sigma", "step", "diag_tf"]


def frequency_grid(center: float, n: int = 300) -> np.ndarray:
    """(n,) log-spaced frequencies, rad/s, three decades below to 2.5 above ``center``."""
    c = math.log10(center)
    return np.logspace(c - 3, c + 2.5, n)


def response(sys, omega: np.ndarray) -> np.ndarray:
    """(W, ny, nu) frequency response of a continuous LTI system at ``omega`` (rad/s).

    :func:`workbench.synthesis.freqresp`, every frequency in one stacked solve; python-control's
    ``StateSpace.__call__`` gives the same to rounding, one frequency at a time.
    """
    from ...synthesis import freqresp, ss_data

    A, B, C, D, _ = ss_data(sys)
    return freqresp(A, B, C, D, np.asarray(omega, float))


def sigma(sys, omega: np.ndarray) -> np.ndarray:
    """Singular values (min(ny, nu), W) of a continuous LTI system at ``omega`` (rad/s)."""
    return np.linalg.svd(response(sys, omega), compute_uv=False).T


def diag_tf(num, den, n: int):
    """``diag(num/den)`` with n equal channels, as a StateSpace."""
    import control as ct

    s = ct.ss(ct.tf(num, den))
    return ct.append(*([s] * n)) if n > 1 else s


def step(sys, t: np.ndarray) -> np.ndarray:
    """(T, ny, nu) step responses of a continuous system, from rest, on times ``t``.

    ``t`` is a uniform grid from 0 (as python-control's ``step_response`` asks). On it the
    state of a unit step on every input at once follows ``X_{k+1} = A_d X_k + B_d`` exactly
    (zero-order hold is exact for a constant input), with ``[[A_d, B_d], [0, I]] =
    expm([[A, B], [0, 0]] h)``: one recursion for all the inputs, where ``step_response``
    simulates one input after the other (the same responses to rounding).
    """
    import scipy.linalg as sla

    from ...errors import ModelError
    from ...synthesis import ss_data

    t = np.asarray(t, float)
    A, B, C, D, _ = ss_data(sys)
    n, nu = B.shape
    h = t[1] - t[0] if t.size > 1 else 0.0
    if (
        t.ndim != 1
        or t.size < 2
        or t[0] != 0.0
        or not h > 0
        or not np.allclose(np.diff(t), h, rtol=1e-9, atol=0)
    ):
        raise ModelError(
            f"step: expected a uniform time grid from 0, got {t.size} times from {t.flat[0] if t.size else None}"
        )
    M = np.zeros((n + nu, n + nu))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    Ad, Bd = E[:n, :n], E[:n, n:]
    X = np.empty((t.size, n, nu))
    X[0] = 0.0
    for k in range(1, t.size):
        X[k] = Ad @ X[k - 1] + Bd
    return C @ X + D
