"""IT2 fuzzy-neural network: type reduction, regressor, paper values, Lyapunov (28)."""

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from workbench.adaptive import (
    IT2Antecedents,
    IT2FNNLaw,
    firing_interval,
    it2_gaussian_mf,
    it2fnn_lyapunov,
    km_type_reduce,
    paper_networks,
    project_ball,
)
from workbench.certify.trajectory import (
    lyapunov_decrease,
    projection_invariance,
    tracking_convergence,
)
from workbench.errors import ModelError


def brute_force(f_lo, f_hi, w_l, w_r):
    """Independent oracle: extremes of the weighted average over all 2^n firing vertices."""
    n = f_lo.size
    best_r, best_l = -np.inf, np.inf
    for pick in itertools.product((0, 1), repeat=n):
        f = np.where(np.array(pick) == 1, f_hi, f_lo)
        best_r = max(best_r, f @ w_r / f.sum())
        best_l = min(best_l, f @ w_l / f.sum())
    return best_l, best_r


@pytest.mark.parametrize("n_rules", [3, 5])
def test_type_reduction_equals_brute_force(n_rules):
    rng = np.random.default_rng(11)
    nb = 300
    f_lo = rng.uniform(0.01, 1.0, size=(nb, n_rules))
    f_hi = np.minimum(f_lo + rng.uniform(0, 1.0, size=(nb, n_rules)), 1.0)
    w_l = rng.normal(size=(nb, n_rules))
    w_r = w_l + rng.uniform(0, 2, size=(nb, n_rules))
    tr = km_type_reduce(f_lo, f_hi, w_l, w_r)
    for b in range(nb):
        yl, yr = brute_force(f_lo[b], f_hi[b], w_l[b], w_r[b])
        assert tr.y_left[b] == pytest.approx(yl, abs=1e-13)
        assert tr.y_right[b] == pytest.approx(yr, abs=1e-13)
    assert np.all(tr.y_left <= tr.y_right + 1e-15)


def test_type_reduction_on_network_inputs_equals_brute_force():
    nets = paper_networks()
    rng = np.random.default_rng(12)
    x = rng.normal(scale=0.05, size=(200, 2))  # rad, rad/s
    for net in nets.values():
        fl, fu = firing_interval(x * net.input_scale, net.antecedents)
        tr = net.reduce(x)
        for b in range(x.shape[0]):
            yl, yr = brute_force(fl[b], fu[b], net.w_left0, net.w_right0)
            assert tr.y[b] == pytest.approx(0.5 * (yl + yr), abs=1e-13)


def test_regressor_reproduces_output_exactly():
    nets = paper_networks()
    rng = np.random.default_rng(13)
    x = rng.normal(scale=0.1, size=(500, 2))
    for net in nets.values():
        w = net.w0 + rng.normal(
            scale=0.3, size=(500, 6)
        )  # random weights, still w_L, w_R arbitrary
        tr = net.reduce(x, w)
        np.testing.assert_allclose(np.einsum("bi,bi->b", w, tr.regressor), tr.y, rtol=0, atol=1e-14)
        # switch points: φ_L, φ_R are normalised firing weights
        np.testing.assert_allclose(tr.phi_left.sum(axis=1), 1.0, atol=1e-14)
        np.testing.assert_allclose(tr.phi_right.sum(axis=1), 1.0, atol=1e-14)


def test_membership_functions():
    x = np.linspace(-5, 5, 1001)
    lo, up = it2_gaussian_mf(x, -0.5, 0.3, 1.2)
    assert np.all(lo <= up) and np.all(lo > 0)
    np.testing.assert_array_equal(up[(x >= -0.5) & (x <= 0.3)], 1.0)
    # at the mid-point both branches of the lower MF agree (continuity)
    mid = -0.1
    assert np.exp(-0.5 * ((mid - 0.3) / 1.2) ** 2) == pytest.approx(
        np.exp(-0.5 * ((mid + 0.5) / 1.2) ** 2)
    )


def test_paper_initial_values_load():
    nets = paper_networks()
    assert set(nets) == {"phi", "theta", "psi"}
    th = nets["theta"].antecedents
    np.testing.assert_array_equal(th.m_upper, [[0.3, 0.1, 0.6], [0.3, 0.1, 1.6]])
    np.testing.assert_array_equal(th.m_lower, [[-0.5, -0.2, -0.2], [-1.5, -0.2, -0.2]])
    np.testing.assert_array_equal(nets["psi"].antecedents.sigma, [[1.2, 2.2, 2.3], [1.8, 1.5, 3.1]])
    np.testing.assert_array_equal(nets["phi"].w_right0, [-0.55, -0.83, -0.59])
    np.testing.assert_array_equal(nets["theta"].w_left0, [-5.36, -6.53, -1.24])
    for net in nets.values():
        assert np.all(net.antecedents.m_lower <= net.antecedents.m_upper)  # 18 pairs
        assert np.all(net.w_left0 < net.w_right0)
    np.testing.assert_array_equal(paper_networks(psi_group=1)["psi"].w0, nets["theta"].w0)
    with pytest.raises(ModelError, match="psi_group"):
        paper_networks(psi_group=3)


def test_antecedents_validate():
    with pytest.raises(ModelError, match=r"m_lower\[0,0\]"):
        IT2Antecedents([[1.0]], [[0.0]], [[1.0]])
    with pytest.raises(ModelError, match="sigma"):
        IT2Antecedents([[0.0]], [[1.0]], [[0.0]])


# ---------------------------------------------------------------- closed loop, matched case
# Near-hover model M η̈ = τ + τ_d with a constant, normalised inertia (C_η = ½Ṁ_η = 0).
I_ETA = np.diag([1.0, 1.0, 1.6])
LAM = np.array([2.0, 2.0, 2.0])
KD = np.diag([5.0, 5.0, 7.5])
KGAIN = 5.0


def _matched_setup():
    nets = tuple(paper_networks()[c] for c in ("phi", "theta", "psi"))
    W0 = np.stack([n.w0 for n in nets])
    M = np.linalg.norm(W0, axis=1)
    rng = np.random.default_rng(21)
    W_star = 0.9 * W0 + 0.05 * M[:, None] * rng.uniform(-1, 1, size=W0.shape) / np.sqrt(
        6
    )  # inside Γ
    assert np.all(np.linalg.norm(W_star, axis=1) < M)
    return nets, W0, M, W_star


def _phis(nets, e, edot, W):
    return np.stack(
        [nets[i].reduce(np.array([[e[i], edot[i]]]), W[i]).regressor[0] for i in range(3)]
    )


def _rhs_factory(nets, M, W_star, project=True):
    def rhs(t, s):
        eta, etad, W = s[:3], s[3:6], s[6:].reshape(3, 6)
        e, edot = -eta, -etad
        ebar = edot + LAM * e
        Phi = _phis(nets, e, edot, W)
        tau = np.sum(W * Phi, axis=1) + KD @ ebar
        tau_d = I_ETA @ (LAM * edot) - np.sum(W_star * Phi, axis=1)  # matched: f = W*ᵀΦ
        etadd = np.linalg.solve(I_ETA, tau + tau_d)
        y = KGAIN * Phi * ebar[:, None]
        Wd = project_ball(W, y, M[:, None].squeeze(-1)) if project else y
        return np.concatenate([etad, etadd, Wd.ravel()])

    return rhs


def _V_and_Vdot(nets, M, W_star, s, rhs):
    eta, etad, W = s[:3], s[3:6], s[6:].reshape(3, 6)
    e, edot = -eta, -etad
    ebar = edot + LAM * e
    V = it2fnn_lyapunov(ebar[None], I_ETA, W[None], W_star, KGAIN)[0]
    Phi = _phis(nets, e, edot, W)
    Wd = rhs(0.0, s)[6:].reshape(3, 6)
    Vdot = (
        ebar @ (np.sum((W_star - W) * Phi, axis=1) - KD @ ebar) - np.sum((W_star - W) * Wd) / KGAIN
    )
    return V, Vdot


def test_lyapunov_28_non_increasing_in_matched_case():
    nets, W0, M, W_star = _matched_setup()
    rhs = _rhs_factory(nets, M, W_star)
    s0 = np.concatenate([np.radians([-10.0, -30.0, -25.0]), np.zeros(3), W0.ravel()])
    sol = solve_ivp(rhs, (0, 4), s0, rtol=1e-10, atol=1e-12, dense_output=True, max_step=0.05)
    assert sol.success
    t = np.linspace(0, 4, 1601)
    S = sol.sol(t).T
    VV = np.array([_V_and_Vdot(nets, M, W_star, s, rhs) for s in S])
    res = lyapunov_decrease(t, VV[:, 0], VV[:, 1], rtol=1e-8, derivative_rtol=2e-2)
    assert res.verdict, res.explanation
    # every analytic V̇ ≤ −ēᵀK_dē ≤ 0 (projection only removes energy)
    assert np.all(VV[:, 1] <= 1e-12)
    W = S[:, 6:].reshape(-1, 3, 6)
    assert projection_invariance(t, W, M, tol=1e-6).verdict
    # Barbalat: ē → 0 hence e → 0
    conv = tracking_convergence(t, S[:, :3], tol=np.radians(2.0))  # from 30°
    assert conv.verdict, conv.explanation


def test_lyapunov_check_flags_an_unmatched_disturbance():
    """A disturbance outside the network's span (a constant torque) breaks the decrease of (28):
    the check must say so (it can fail)."""
    nets, W0, M, W_star = _matched_setup()
    good = _rhs_factory(nets, M, W_star)
    bias = np.array([2.0, -2.0, 1.0])  # N m, not of the form W*ᵀΦ

    def unmatched(t, s):
        out = good(t, s)
        out[3:6] += np.linalg.solve(I_ETA, bias)
        return out

    s0 = np.concatenate([np.radians([-10.0, -30.0, -25.0]), np.zeros(3), W0.ravel()])
    sol = solve_ivp(unmatched, (0, 1), s0, rtol=1e-8, atol=1e-10, dense_output=True, max_step=0.05)
    assert sol.success
    t = np.linspace(0, 1, 401)
    S = sol.sol(t).T
    V = np.array([_V_and_Vdot(nets, M, W_star, s, good)[0] for s in S])
    res = lyapunov_decrease(t, V)
    assert not res.verdict
    assert "does not hold" in res.explanation


def _law(residual="ebar"):
    nets = tuple(paper_networks()[c] for c in ("phi", "theta", "psi"))
    return IT2FNNLaw(
        nets,
        k=KGAIN,
        Kd=KD,
        Lam=LAM,
        M_eta=I_ETA if residual == "paper" else None,
        residual=residual,
    )


def test_law_batch_of_1000_equals_single():
    rng = np.random.default_rng(31)
    e = rng.normal(scale=0.2, size=(40, 1000, 3))
    ed = rng.normal(scale=0.5, size=(40, 1000, 3))
    big = _law()
    big.reset(1000)
    one = _law()
    one.reset(1)
    for k in range(40):
        tb = big.update(0.01, e[k], ed[k])
        t1 = one.update(0.01, e[k, 3:4], ed[k, 3:4])
        np.testing.assert_array_equal(tb[3:4], t1)
    np.testing.assert_array_equal(big.W[3:4], one.W)
    assert projection_invariance(np.arange(2), np.stack([big.W, big.W]), big.M, tol=1e-12).verdict


def test_law_paper_residual_equals_ebar_residual_for_identity_inertia():
    rng = np.random.default_rng(32)
    a, b = _law(), _law("paper")
    b.M_eta = np.eye(3)
    for L in (a, b):
        L.reset(5)
    for _ in range(10):
        e, ed = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
        np.testing.assert_array_equal(a.update(0.01, e, ed), b.update(0.01, e, ed))


def test_law_validates_gains():
    nets = tuple(paper_networks().values())
    with pytest.raises(ModelError, match="k = "):
        IT2FNNLaw(nets, k=0.0, Kd=KD, Lam=LAM)
    with pytest.raises(ModelError, match="Kd"):
        IT2FNNLaw(nets, k=1.0, Kd=-KD, Lam=LAM)
    with pytest.raises(ModelError, match="projection bound"):
        IT2FNNLaw(nets, k=1.0, Kd=KD, Lam=LAM, M=[1.0, 0.0, 1.0])
