"""RBF-NN disturbance observer on the single integrator of Matassini et al., and the NL-MIMO form
(docs/studies/spherical_uav_nndob.md)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench.adaptive import (
    NLMIMONNDOB,
    NNDOB,
    RBFLayer,
    nndob_lyapunov,
    nndob_lyapunov_rate,
    right_inverse,
)
from workbench.certify.trajectory import lyapunov_decrease, tracking_convergence
from workbench.errors import ModelError, NumericalError

XC = 1.5  # rad/s, r-channel step (the paper's Fig. 4 axis; not given)


def closed_loop(alpha, eta, D, T=20.0, k=1.0, n_t=4001, W_star=None):
    """Continuous closed loop ẋ = k u + D(t, e) with the law (27)–(29); returns t, e, W, δ̂, D."""
    dob = NNDOB(k=k, alpha=alpha, eta1=eta, eta2=eta, m=1)
    dob.reset(1)
    n = dob.layer.n

    def rhs(t, s):
        x, W, d = s[0], s[1 : 1 + n], s[1 + n]
        dob.W[0, 0] = W
        dob.delta[0, 0] = d
        e = np.array([[XC - x]])
        u = dob.control(e)[0, 0]
        dW, dd = dob.derivatives(e)
        return np.concatenate([[k * u + D(t, e[0, 0])], dW[0, 0], dd[0]])

    sol = solve_ivp(
        rhs, (0, T), np.zeros(n + 2), rtol=1e-10, atol=1e-12, dense_output=True, max_step=0.05
    )
    assert sol.success
    t = np.linspace(0, T, n_t)
    S = sol.sol(t).T
    e = XC - S[:, 0]
    W, dh = S[:, 1 : 1 + n], S[:, 1 + n]
    Dhat = np.einsum("tp,tp->t", W, dob.layer(e)) + dh
    Dv = np.array([D(tt, ee) for tt, ee in zip(t, e)])
    return t, e, W, dh, Dhat, Dv, dob


def test_constant_disturbance_matched_V2_non_increasing_and_convergence():
    c = 3.0
    t, e, W, dh, Dhat, Dv, dob = closed_loop(5.0, 2.0, lambda t, e: c)
    # matched: D = W*ᵀΦ + δ with W* = 0, δ = c
    V = nndob_lyapunov(e[:, None], W[:, None, :], dh[:, None], np.zeros((1, 9)), [c], 2.0, 2.0)
    Vd = nndob_lyapunov_rate(e[:, None], dh[:, None], [c], [0.0], 5.0, 2.0)
    np.testing.assert_allclose(Vd, -5.0 * e**2)  # eq. (30)
    res = lyapunov_decrease(t, V, Vd, rtol=1e-9, derivative_rtol=1e-2)
    assert res.verdict, res.explanation
    conv = tracking_convergence(t, e, tol=1e-4)
    assert conv.verdict, conv.explanation
    assert abs(Dhat[-1] - c) < 1e-4  # D̂ → D


def test_state_dependent_matched_disturbance_V2_non_increasing():
    rng = np.random.default_rng(41)
    W_star = rng.normal(scale=1.0, size=9)
    layer = RBFLayer()
    delta = -1.0
    D = lambda t, e: float(W_star @ layer(e) + delta)  # noqa: E731
    t, e, W, dh, Dhat, Dv, dob = closed_loop(5.0, 2.0, D)
    V = nndob_lyapunov(e[:, None], W[:, None, :], dh[:, None], W_star[None], [delta], 2.0, 2.0)
    Vd = -5.0 * e**2
    res = lyapunov_decrease(t, V, Vd, rtol=1e-9, derivative_rtol=1e-2)
    assert res.verdict, res.explanation
    assert tracking_convergence(t, e, tol=1e-3).verdict


def test_constant_plus_sinusoid_converges_to_the_linear_prediction():
    c, a, w = 3.0, 1.0, 0.2
    alpha, eta = 5.0, 2.0
    t, e, W, dh, Dhat, Dv, dob = closed_loop(
        alpha, eta, lambda t, e: c + a * np.sin(w * t), T=60.0, n_t=6001
    )
    tail = t > 40
    # linearisation about e = 0: e = −s/(s² + αs + η_eff) D, η_eff = η₂ + η₁‖Φ(0)‖²
    eta_eff = eta + eta * float(np.sum(dob.layer(0.0) ** 2))
    G = lambda s: s / (s**2 + alpha * s + eta_eff)  # noqa: E731
    amp_e = abs(G(1j * w)) * a
    amp_d = abs((1j * w + alpha) * G(1j * w)) * a  # D̂ − D = ė + αe
    assert np.max(np.abs(e[tail])) == pytest.approx(amp_e, rel=0.15)
    assert np.max(np.abs(Dhat[tail] - Dv[tail])) <= 1.15 * amp_d
    assert np.max(np.abs(Dhat[tail] - Dv[tail])) <= 0.25 * a  # the estimate follows D
    # with a time-varying δ = D(t), V₂ is not a Lyapunov function; its analytic rate
    # −αe² + (δ − δ̂) δ̇/η₂ still matches the numerical derivative
    V = nndob_lyapunov(
        e[:, None], W[:, None, :], dh[:, None], np.zeros((1, 9)), Dv[:, None], eta, eta
    )
    Vd = nndob_lyapunov_rate(
        e[:, None],
        dh[:, None],
        Dv[:, None],
        (a * w * np.cos(w * t))[:, None],
        alpha,
        eta,
        W=W[:, None, :],
        W_star=np.zeros((1, 9)),
        W_star_dot=np.zeros((1, 9)),
        eta1=eta,
    )
    res = lyapunov_decrease(t, V, Vd, derivative_rtol=1e-2)
    assert res.derivative_error < 1e-2
    assert not res.verdict  # V₂ increases at times: the check says so


def test_fig4_trends_faster_with_larger_alpha_and_eta():
    """Matassini et al. Fig. 4: step responses faster (here: smaller ∫|e|) with larger α and η."""
    iae = {}
    for alpha in (6.0, 15.0):
        for eta in (0.2, 2.0, 6.0):
            t, e, *_ = closed_loop(alpha, eta, lambda t, e: 3.0, T=20.0, n_t=2001)
            iae[alpha, eta] = np.trapezoid(np.abs(e), t)
    for alpha in (6.0, 15.0):
        assert iae[alpha, 0.2] > iae[alpha, 2.0] > iae[alpha, 6.0]
    for eta in (0.2, 2.0, 6.0):
        assert iae[6.0, eta] > iae[15.0, eta]


def test_batch_of_1000_equals_single():
    rng = np.random.default_rng(42)
    big = NNDOB(k=[1.0, 2.0], alpha=[5.0, 6.0], m=2)
    one = NNDOB(k=[1.0, 2.0], alpha=[5.0, 6.0], m=2)
    big.reset(1000)
    one.reset(1)
    for _ in range(50):
        e = rng.normal(scale=0.5, size=(1000, 2))
        ub = big.step(1e-3, e, 0.1)
        u1 = one.step(1e-3, e[500:501], 0.1)
        np.testing.assert_array_equal(ub[500:501], u1)
    np.testing.assert_array_equal(big.W[500:501], one.W)


def test_discrete_step_tracks_continuous_law():
    """The sampled stepper at 1 kHz against the continuous closed loop (cross-check)."""
    t, e_c, *_ = closed_loop(5.0, 2.0, lambda t, e: 3.0, T=5.0, n_t=5001)
    dob = NNDOB(alpha=5.0, eta1=2.0, eta2=2.0)
    dob.reset(1)
    x, h = 0.0, 1e-3
    e_d = []
    for _ in range(5001):
        e = XC - x
        e_d.append(e)
        u = dob.step(h, np.array([[e]]))[0, 0]
        x = x + h * (u + 3.0)  # exact ZOH for the integrator with u held is this Euler step
    assert np.max(np.abs(np.array(e_d) - e_c)) < 0.02


def test_nl_mimo_right_inverse_and_convergence():
    rng = np.random.default_rng(43)
    g = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 2.0]])  # N = 2 states, M = 3 inputs
    np.testing.assert_allclose(g @ right_inverse(g), np.eye(2), atol=1e-14)
    with pytest.raises(NumericalError, match="rank deficient"):
        right_inverse(np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]]))
    with pytest.raises(ModelError, match="at least as many inputs"):
        right_inverse(np.ones((3, 2)))
    law = NLMIMONNDOB(n=2, alpha=[5.0, 6.0])
    law.reset(3)
    D = np.array([1.0, -2.0])
    xc = np.array([0.5, -0.3])
    x = rng.normal(scale=0.1, size=(3, 2))
    h = 1e-3
    f = lambda x: np.stack([-x[:, 0] + x[:, 1] ** 2, np.sin(x[:, 0])], axis=1)  # noqa: E731
    for _ in range(20000):
        u = law.step(h, xc - x, f(x), g)
        x = x + h * (f(x) + u @ g.T + D)
    np.testing.assert_allclose(x, np.broadcast_to(xc, x.shape), atol=1e-4)
    np.testing.assert_allclose(
        law.delta + np.einsum("nip,nip->ni", law.W, law.dob.layer(xc - x)),
        np.broadcast_to(D, (3, 2)),
        atol=1e-3,
    )


def test_validation():
    with pytest.raises(ModelError, match="alpha"):
        NNDOB(alpha=0.0)
    with pytest.raises(ModelError, match="k = "):
        NNDOB(k=0.0)
    with pytest.raises(ModelError, match="widths"):
        RBFLayer(widths=np.zeros(9))


def test_nl_mimo_batch_of_1000_equals_single():
    rng = np.random.default_rng(44)
    g = rng.normal(size=(1000, 2, 3))
    big, one = NLMIMONNDOB(n=2), NLMIMONNDOB(n=2)
    big.reset(1000)
    one.reset(1)
    for _ in range(20):
        e, f = rng.normal(size=(1000, 2)), rng.normal(size=(1000, 2))
        ub = big.step(1e-3, e, f, g)
        u1 = one.step(1e-3, e[7:8], f[7:8], g[7:8])
        np.testing.assert_allclose(ub[7:8], u1, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(big.W[7:8], one.W)
