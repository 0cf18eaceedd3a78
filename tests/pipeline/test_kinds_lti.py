"""The kinds' LTI helpers against python-control's own evaluations: frequency responses and
singular values (``StateSpace.__call__``) and step responses (``step_response``), on random
systems frozen by seed."""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "synthesis"))
from syn_systems import stable_ss  # noqa: E402

from workbench.pipeline.kinds._lti import response, sigma, step  # noqa: E402


@pytest.mark.parametrize(
    "seed, n, m, p", [(1, 1, 1, 1), (2, 6, 2, 3), (3, 11, 3, 3), (4, 19, 3, 2)]
)
def test_response_and_sigma_match_python_control(seed, n, m, p):
    G = stable_ss(seed, n, m, p, with_d=True)
    w = np.geomspace(1e-3, 1e4, 300)
    ref = np.moveaxis(np.asarray(G(1j * w, squeeze=False)), -1, 0)  # (W, p, m)
    got = response(G, w)
    assert got.shape == (w.size, p, m)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    sv = np.linalg.svd(ref, compute_uv=False).T
    np.testing.assert_allclose(sigma(G, w), sv, rtol=1e-10, atol=1e-12 * sv.max())


@pytest.mark.parametrize("seed, n, m, p", [(5, 1, 1, 1), (6, 5, 2, 2), (7, 12, 3, 3)])
def test_step_matches_python_control_on_every_input(seed, n, m, p):
    G = stable_ss(seed, n, m, p, with_d=True)
    t = np.linspace(0.0, 8.0, 801)
    y = step(G, t)
    assert y.shape == (t.size, p, m)
    ref = np.asarray(control.step_response(G, T=t).outputs).reshape(p, m, t.size)
    ref = np.moveaxis(ref, -1, 0)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-10 * np.abs(ref).max())
    # from rest: the first sample is the feedthrough, the last near the DC gain of a stable G
    np.testing.assert_allclose(y[0], G.D, atol=1e-14)
    dc = np.asarray(G.C @ np.linalg.solve(-G.A, G.B) + G.D)
    np.testing.assert_allclose(
        step(G, np.linspace(0.0, 400.0, 4001))[-1], dc, atol=1e-6 * np.abs(dc).max()
    )


def test_step_asks_for_a_uniform_grid_from_zero():
    from workbench.errors import ModelError

    G = stable_ss(8, 4, 2, 1)
    for t in (np.concatenate([np.linspace(0.0, 1.0, 11), [1.5, 3.0]]), np.linspace(1.0, 2.0, 5)):
        with pytest.raises(ModelError, match="uniform time grid from 0"):
            step(G, t)
