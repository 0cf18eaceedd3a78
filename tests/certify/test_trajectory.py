"""Trajectory checks and the LMI decay certificate."""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from scipy.linalg import solve_continuous_lyapunov  # noqa: E402

from workbench.certify.lmi import lyapunov_certificate  # noqa: E402
from workbench.certify.trajectory import (  # noqa: E402
    lmi_decay_certificate,
    lyapunov_decrease,
    max_lmi_decay_rate,
    pd_integral_lmi,
    projection_invariance,
    tracking_convergence,
)
from workbench.errors import CertificateFailed, ModelError  # noqa: E402


def stable_matrix(seed, n):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    return A - (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)  # spectral abscissa −0.5


def test_projection_invariance_finds_worst_sample():
    t = np.linspace(0, 1, 11)
    w = np.zeros((11, 4, 3))
    w[..., 0] = 1.0
    w[7, 2, 0] = 1.3
    r = projection_invariance(t, w, 1.0, tol=1e-6)
    assert not r.verdict
    assert r.max_ratio == pytest.approx(1.3)
    assert r.t_worst == pytest.approx(0.7) and r.index_worst == (2,)
    json.dumps(r.to_dict())
    fig, ax = plt.subplots()
    assert len(r.plot(ax)) == 2
    plt.close(fig)
    with pytest.raises(ModelError, match="M = "):
        projection_invariance(t, w, 0.0)


def test_lyapunov_decrease_detects_an_increase_and_a_wrong_derivative():
    t = np.linspace(0, 2, 401)
    V = np.exp(-t)
    assert lyapunov_decrease(t, V, -V).verdict
    bumped = V.copy()
    bumped[200] += 1e-2
    r = lyapunov_decrease(t, bumped)
    assert not r.verdict and r.t_max_increase == pytest.approx(t[200])
    r2 = lyapunov_decrease(t, V, -2 * V)  # wrong analytic V̇
    assert not r2.verdict and r2.derivative_error > 0.4
    json.dumps(r2.to_dict())
    with pytest.raises(ModelError, match="t has"):
        lyapunov_decrease(t[:-1], V)


def test_tracking_convergence():
    t = np.linspace(0, 10, 1001)
    e = np.stack([np.exp(-t) * np.cos(3 * t), 0.5 * np.exp(-2 * t)], axis=1)
    r = tracking_convergence(t, e, tol=1e-3)
    assert r.verdict and r.tail_ise_fraction < 1e-6
    sustained = tracking_convergence(t, 0.1 * np.sin(t), tol=1e-3)
    assert not sustained.verdict and "does not settle" in sustained.explanation
    div = tracking_convergence(t, np.exp(3 * t), tol=1.0, bound=1e6)
    assert not div.verdict and "diverges" in div.explanation
    json.dumps(div.to_dict())


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lmi_decay_rate_equals_spectral_abscissa(seed):
    A = stable_matrix(seed, 4)
    assert max_lmi_decay_rate(A, tol=1e-4) == pytest.approx(0.5, abs=2e-3)


def test_lmi_agrees_with_lyapunov_equation():
    A = stable_matrix(4, 5)
    P = solve_continuous_lyapunov(A.T, -np.eye(5))  # AᵀP + PA = −I, independent certificate
    assert np.all(np.linalg.eigvalsh(P) > 0)
    r = lmi_decay_certificate(A, 0.0)
    assert r.verdict
    lhs = A.T @ r.P + r.P @ A
    assert np.max(np.linalg.eigvalsh(0.5 * (lhs + lhs.T))) < 0
    unstable = A + 1.0 * np.eye(5)
    assert not lmi_decay_certificate(unstable, 0.0).verdict
    json.dumps(r.to_dict())
    fig, ax = plt.subplots()
    assert len(r.plot(ax)) == 2
    plt.close(fig)


def test_pd_integral_routh_boundary():
    # s³ + k_d s² + k_p s + k_i: stable iff k_i < k_p k_d
    for kp, kd in [(4.0, 3.0), (9.0, 1.0)]:
        assert pd_integral_lmi(kp, kd, 0.95 * kp * kd).verdict
        assert not pd_integral_lmi(kp, kd, 1.05 * kp * kd).verdict
    r = pd_integral_lmi(4.0, 3.0, 2.0, alpha=0.95)  # poles −1, −1 ± j
    assert r.verdict and r.eig_decay == pytest.approx(1.0)
    assert not pd_integral_lmi(4.0, 3.0, 2.0, alpha=1.05).verdict


def test_agrees_with_the_lmi_room_lyapunov_certificate():
    for seed in (5, 6):
        A = stable_matrix(seed, 4)
        for M in (A, A + 0.7 * np.eye(4)):
            assert lmi_decay_certificate(M).verdict == lyapunov_certificate(M).verdict


def test_require_and_arrays():
    t = np.linspace(0, 1, 3)
    r = projection_invariance(t, np.array([[2.0, 0.0]] * 3), 1.0)
    with pytest.raises(CertificateFailed, match="exceeds"):
        r.require()
    assert set(r.arrays()) == {"t", "ratio"}
