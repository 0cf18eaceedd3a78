"""synthesis._lti.freqresp: against python-control's evaluation and the per-frequency solve."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

from workbench.synthesis import _lti


def _per_frequency(A, B, C, D, w, dt):
    """One solve per frequency on the Hessenberg form (the former loop, bit for bit)."""
    H, Q = sla.hessenberg(A, calc_q=True)
    Bq, Cq, eye = Q.T @ B, C @ Q, np.eye(A.shape[0])
    out = []
    for wk in w:
        s = np.exp(1j * wk * dt) if dt else 1j * wk
        out.append(Cq @ np.linalg.solve(s * eye - H, Bq) + D)
    return np.array(out)


@pytest.mark.parametrize("dt", [0.0, 0.002])
@pytest.mark.parametrize("seed", range(6))
def test_freqresp_is_the_transfer_function_on_the_grid(seed, dt):
    rng = np.random.default_rng(seed)
    n, ny, nu = int(rng.integers(1, 20)), int(rng.integers(1, 4)), int(rng.integers(1, 4))
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, nu))
    C, D = rng.standard_normal((ny, n)), rng.standard_normal((ny, nu))
    w = np.logspace(-2, 3, 57)
    got = _lti.freqresp(A, B, C, D, w, dt)
    assert got.shape == (w.size, ny, nu)
    # the stacked solves are LAPACK's gesv on each matrix, as the loop: the same bits
    assert np.array_equal(got, _per_frequency(A, B, C, D, w, dt))
    # and the transfer function python-control evaluates (its own method)
    sys = control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)
    z = np.exp(1j * w * dt) if dt else 1j * w
    ref = np.moveaxis(np.atleast_3d(sys(z)).reshape(ny, nu, w.size), -1, 0)
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10)


def test_freqresp_of_a_static_gain_is_d():
    D = np.array([[1.0, -2.0]])
    got = _lti.freqresp(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), D, [0.1, 10.0])
    assert np.array_equal(got, np.array([D, D], complex))
