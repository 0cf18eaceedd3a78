"""Projection operator: the recipe of docs/studies/octorotor_it2fnn.md (control law, adaptive law
and projection; findings of the workbench)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench.adaptive import project_ball, projection_step
from workbench.certify.trajectory import projection_invariance
from workbench.errors import ModelError

K = 5.0
CENTRES = np.linspace(-1.0, 1.0, 6)
SIGMA = 0.4


def phi(t):
    return np.exp(-0.5 * ((np.sin(3 * t) - CENTRES) / SIGMA) ** 2)


def ebar(t):
    return 0.4 + 0.5 * np.sin(2 * t) + 0.3 * np.cos(7 * t)


def y_of(t):
    return K * phi(t) * ebar(t)


@pytest.fixture
def w0():
    return np.random.default_rng(7).normal(size=6)


def test_interior_returns_y_exactly():
    rng = np.random.default_rng(1)
    w = rng.normal(size=6)
    y = rng.normal(size=6)
    M = 2 * np.linalg.norm(w)
    np.testing.assert_array_equal(project_ball(w, y, M), y)


def test_boundary_inward_returns_y():
    rng = np.random.default_rng(2)
    w = rng.normal(size=6)
    y = rng.normal(size=6)
    if w @ y > 0:
        y = -y
    np.testing.assert_array_equal(project_ball(w, y, np.linalg.norm(w)), y)


def test_boundary_outward_is_tangential():
    rng = np.random.default_rng(3)
    for _ in range(50):
        w = rng.normal(size=6)
        y = rng.normal(size=6)
        if w @ y <= 0:
            y = -y
        wd = project_ball(w, y, np.linalg.norm(w))
        assert abs(w @ wd) <= 1e-12 * np.linalg.norm(w) * np.linalg.norm(y)
        # the tangential part of y is untouched
        tang = y - (w @ y) / (w @ w) * w
        np.testing.assert_allclose(wd, tang, rtol=0, atol=1e-14 * np.linalg.norm(y))


def test_batched_mixed_cases_match_rowwise():
    rng = np.random.default_rng(4)
    w = rng.normal(size=(1000, 6))
    y = rng.normal(size=(1000, 6))
    M = np.linalg.norm(w, axis=1) * np.where(rng.random(1000) < 0.5, 1.0, 1.5)
    batch = project_ball(w, y, M)
    for i in (0, 17, 500, 999):
        np.testing.assert_array_equal(batch[i], project_ball(w[i], y[i], M[i]))
    stepped = projection_step(w, y, M, 0.01)
    for i in (0, 17, 500, 999):
        np.testing.assert_array_equal(
            stepped[i], projection_step(w[i : i + 1], y[i : i + 1], M[i : i + 1], 0.01)[0]
        )


@pytest.mark.parametrize("M", [0.0, -1.0, np.nan, [1.0, 0.0]])
def test_bound_must_be_positive(M):
    with pytest.raises(ModelError, match="projection bound M"):
        project_ball(np.ones((2, 3)), np.ones((2, 3)), M)


def test_continuous_trajectory_stays_in_ball(w0):
    M = np.linalg.norm(w0)
    sol = solve_ivp(
        lambda t, w: project_ball(w, y_of(t), M),
        (0, 20),
        w0,
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
        max_step=0.01,
    )
    assert sol.success
    t = np.linspace(0, 20, 4001)
    res = projection_invariance(t, sol.sol(t).T, M, tol=1e-6)
    assert res.verdict, res.explanation
    # the bias drives w outward, so the trajectory does ride the boundary
    assert res.max_ratio > 1 - 1e-6


def _discrete(w0, h, clamp):
    M = np.linalg.norm(w0)
    n = int(round(20 / h))
    w = w0.copy()
    hist = np.empty((n + 1, w0.size))
    hist[0] = w
    for k in range(n):
        w = projection_step(w, y_of(k * h), M, h, clamp=clamp)
        hist[k + 1] = w
    return np.arange(n + 1) * h, hist, M


@pytest.mark.parametrize("h", [0.01, 0.001])
def test_discrete_with_clamp_keeps_bound_exactly(w0, h):
    t, hist, M = _discrete(w0, h, clamp=True)
    res = projection_invariance(t, hist, M, tol=1e-12)
    assert res.verdict, res.explanation


def test_discrete_without_clamp_exceeds_bound(w0):
    """Regression guard: tangential Euler steps raise ‖w‖ by O(h²) per step."""
    t, hist, M = _discrete(w0, 0.01, clamp=False)
    res = projection_invariance(t, hist, M, tol=1e-6)
    assert not res.verdict
    assert res.max_ratio > 1.001
    assert "exceeds" in res.explanation
