"""hsvd, balred, ncfmr, reduce_controller: SLICOT AB09AD example, properties, cross-checks."""

import control
import numpy as np
import pytest
import slycot
from hypothesis import given, settings, strategies as st
from syn_systems import closed_loop_poles, stable_ss

from workbench.errors import ModelError
from workbench.synthesis import (
    balancing_projections,
    balred,
    hinfnorm,
    hsvd,
    ncfmargin,
    ncfmr,
    ncfsyn,
    nugap,
    reduce_controller,
)
from workbench.synthesis._lti import d2c_bilinear, ss_data

AB09_A = np.array(
    [
        [-0.04165, 0, 4.92, -4.92, 0, 0, 0],
        [-5.21, -12.5, 0, 0, 0, 0, 0],
        [0, 3.33, -3.33, 0, 0, 0, 0],
        [0.545, 0, 0, 0, -0.545, 0, 0],
        [0, 0, 0, 4.92, -0.04165, 0, 4.92],
        [0, 0, 0, 0, -5.21, -12.5, 0],
        [0, 0, 0, 0, 0, 3.33, -3.33],
    ]
)
AB09_B = np.zeros((7, 2))
AB09_B[1, 0] = AB09_B[5, 1] = 12.5
AB09_C = np.eye(7)[[0, 3, 4]]
AB09_HSV = [2.5139, 2.0846, 1.9178, 0.7666, 0.5473, 0.0253, 0.0246]


def ab09():
    return control.ss(AB09_A, AB09_B, AB09_C, np.zeros((3, 2)))


def err_norm(G, Gr):
    return hinfnorm(*ss_data(control.ss(G) - control.ss(Gr))[:4], ss_data(G)[4])[0]


def test_balancing_projections_balance_the_gramians():
    import scipy.linalg as sla

    hsv, Tl, Tr = balancing_projections(AB09_A, AB09_B, AB09_C)
    np.testing.assert_allclose(np.round(hsv, 4), AB09_HSV)
    np.testing.assert_allclose(Tl @ Tr, np.eye(7), atol=1e-9)
    Ab, Bb, Cb = Tl @ AB09_A @ Tr, Tl @ AB09_B, AB09_C @ Tr
    P = sla.solve_continuous_lyapunov(Ab, -Bb @ Bb.T)
    Q = sla.solve_continuous_lyapunov(Ab.T, -Cb.T @ Cb)
    np.testing.assert_allclose(P, np.diag(hsv), atol=1e-8 * hsv[0])
    np.testing.assert_allclose(Q, np.diag(hsv), atol=1e-8 * hsv[0])


def test_ab09ad_hsv():
    assert np.allclose(hsvd(ab09()), AB09_HSV, atol=5e-5)


@pytest.mark.parametrize("method", ["truncate", "matchdc"])
def test_ab09ad_order5_error_between_sigma6_and_bound(method):
    G = ab09()
    r = balred(G, 5, method)
    e = err_norm(G, r.G)
    s6, s7 = AB09_HSV[5], AB09_HSV[6]
    assert s6 - 1e-4 <= e <= 2 * (s6 + s7) + 1e-4
    assert abs(r.bound - 2 * (s6 + s7)) < 2e-4


def test_hsv_against_slycot_ab09ad():
    """An independent implementation (SLICOT's) of the same HSVs."""
    G = stable_ss(11, 8, 2, 3)
    A, B, C, D, _ = ss_data(G)
    out = slycot.ab09ad("C", "B", "N", 8, 2, 3, A, B, C, nr=4)
    assert np.allclose(hsvd(G), out[-1], rtol=1e-7, atol=1e-10 * out[-1][0])


def test_matchdc_keeps_dc_gain_continuous_and_discrete():
    G = ab09()
    r = balred(G, 3, "matchdc")
    assert np.allclose(control.dcgain(r.G), control.dcgain(G), atol=1e-9)
    Gd = control.c2d(G, 0.1)
    rd = balred(Gd, 3, "matchdc")
    assert rd.G.dt == 0.1
    assert np.allclose(control.dcgain(rd.G), control.dcgain(Gd), atol=1e-9)


def test_discrete_hsv_invariant_under_bilinear_map():
    """HSVs of a discrete system equal those of its bilinear continuous image
    (an independent route; python-control treats discrete systems as continuous)."""
    Gd = control.c2d(ab09(), 0.2)
    A, B, C, D, _ = ss_data(Gd)
    Gc = control.ss(*d2c_bilinear(A, B, C, D, 1.0))
    assert np.allclose(hsvd(Gd), hsvd(Gc), rtol=1e-8)


def test_discrete_error_bound():
    Gd = control.c2d(ab09(), 0.2)
    for r in (2, 4, 5):
        red = balred(Gd, r)
        e = err_norm(Gd, red.G)
        h = hsvd(Gd)
        assert h[r] - 1e-8 <= e <= 2 * h[r:].sum() + 1e-8 * h[0]


def test_unstable_modes_inf_and_kept():
    G = stable_ss(5, 6, 1, 1, unstable=2)
    h = hsvd(G)
    assert np.sum(np.isinf(h)) == 2 and np.all(np.isinf(h[:2])) and not np.any(np.isnan(h))
    r = balred(G, 3)
    up = np.sort(np.linalg.eigvals(r.G.A).real)[-2:]
    assert np.allclose(np.sort(G.poles().real)[-2:], up, rtol=1e-8)
    with pytest.raises(ModelError, match="below the number of unstable modes"):
        balred(G, 1)
    with pytest.raises(ModelError, match="order"):
        balred(G, 9)


def test_marginal_integrator_is_reported_unstable():
    s = control.tf("s")
    h = hsvd(control.ss((s + 2) / (s * (s + 1) * (s + 3))))
    assert np.isinf(h[0]) and np.all(np.isfinite(h[1:]))


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 9), m=st.integers(1, 3), p=st.integers(1, 3))
def test_property_hsv_similarity_invariance(seed, n, m, p):
    G = stable_ss(seed, n, m, p)
    rng = np.random.default_rng(seed + 1)
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    Ti = np.linalg.inv(T)
    G2 = control.ss(T @ G.A @ Ti, T @ G.B, G.C @ Ti, G.D)
    h1, h2 = hsvd(G), hsvd(G2)
    assert np.allclose(h1, h2, atol=1e-7 * h1[0])


@settings(max_examples=10, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(2, 9),
    r=st.integers(0, 8),
    method=st.sampled_from(["truncate", "matchdc"]),
)
def test_property_error_bound(seed, n, r, method):
    G = stable_ss(seed, n, 2, 2, with_d=True)
    r = min(r, n - 1)
    red = balred(G, r, method)
    h = hsvd(G)
    e = err_norm(G, red.G)
    assert e <= 2 * h[r:].sum() + 1e-7 * h[0]
    assert e >= h[r] - 1e-7 * h[0]


def test_ncfmr_bound_and_unstable_controller():
    s = control.tf("s")
    K = (s + 1) * (s + 3) / (s * (s + 2) * (s + 10))
    full = ncfmr(K, 3)
    assert full.bound == 0 and np.all(full.hsv < 1)
    r = ncfmr(K, 2)
    # the ν-gap between K and its reduction is within the coprime-factor bound
    assert nugap(K, r.K) <= r.bound + 1e-9
    assert r.K.nstates == 2


def test_reduce_controller_table_and_choice():
    P = stable_ss(21, 6, 2, 2, unstable=1)
    d = ncfsyn(P, 10 / control.tf("s"), factor=1.2)
    tab = reduce_controller(P, d.K)
    b0 = ncfmargin(P, d.K)
    assert abs(tab.b_full - b0) < 1e-9
    assert [r.order for r in tab.rows] == list(range(len(tab.rows)))
    bounds = [r.bound for r in tab.rows]
    assert all(a >= b - 1e-12 for a, b in zip(bounds, bounds[1:]))
    ch = tab.chosen
    assert ch.verdict and ch.stable and ch.b_reduced >= tab.min_fraction * b0
    assert min(ch.bound, ch.nugap) < b0
    assert (
        ch.explanation.startswith(f"order {ch.order} certified:") and f"{b0:.4g}" in ch.explanation
    )
    for r in tab.rows:
        if r.order < tab.chosen_order:
            assert not r.verdict and "not certified" in r.explanation
    rows = [r.to_dict() for r in tab.rows]
    assert all(
        set(d) == {"order", "bound", "nugap", "b_reduced", "stable", "verdict", "explanation"}
        for d in rows
    )
    # independent check: python-control's negative-feedback loop with the chosen controller
    assert tab.K_reduced.nstates == tab.chosen_order
    assert np.max(closed_loop_poles(P, tab.K_reduced).real) < 0


@settings(max_examples=5, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 7))
def test_property_chosen_controller_stabilises(seed, n):
    P = stable_ss(seed, n, 1, 1, unstable=1)
    K = ncfsyn(P, 3 / control.tf("s")).K
    tab = reduce_controller(P, K, use_nugap=False)
    assert np.max(closed_loop_poles(P, tab.K_reduced).real) < 0
    assert ncfmargin(P, tab.K_reduced) >= tab.min_fraction * tab.b_full - 1e-9


def test_hsvd_never_nan_for_non_minimal_realisations():
    """Duplicated (uncontrollable / unobservable) states make the Gramians singular;
    the square-root method returns exact zeros, never NaN, and the nonzero values
    equal those of the minimal realisation.  (For this seed python-control 0.10.2's
    ``hankel_singular_values`` returns NaN as the largest value.)"""
    G = stable_ss(7, 4, 1, 1)
    A, B, C, D, _ = ss_data(G)
    import scipy.linalg as sla

    A2 = sla.block_diag(A, A)
    B2 = np.vstack([B, B])
    C2 = np.hstack([C, np.zeros_like(C)])  # the copy is unobservable
    h2 = hsvd(control.ss(A2, B2, C2, D))
    h = hsvd(G)
    assert not np.any(np.isnan(h2))
    assert np.allclose(h2[:4], h, rtol=1e-6, atol=1e-8 * h[0])
    assert np.all(np.abs(h2[4:]) < 1e-6 * h[0])


def test_balred_truncation_matches_python_control_for_stable_continuous():
    """For a stable continuous system with distinct HSVs balanced truncation is
    unique as a transfer function: compare with python-control's (slycot AB09AD)."""
    G = ab09()
    ours = balred(G, 4).G
    theirs = control.balred(G, 4, method="truncate")
    w = np.geomspace(1e-2, 1e2, 50)
    a = np.asarray(control.frequency_response(ours, w).complex)
    b = np.asarray(control.frequency_response(theirs, w).complex)
    assert np.allclose(a, b, rtol=1e-7, atol=1e-9)


def test_reduce_controller_runs_with_the_configured_blas_threads(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    from workbench.synthesis import _reduction

    seen = []
    inner = _reduction._reduce_controller

    def spy(*args):
        seen.append({d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"})
        return inner(*args)

    monkeypatch.setattr(_reduction, "_reduce_controller", spy)
    s = control.tf("s")
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    K = ncfsyn(G, (s + 2) / s).K
    with threadpool_limits(limits=2, user_api="blas"):
        outer = {d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"}
        monkeypatch.delenv("WORKBENCH_BLAS_THREADS", raising=False)
        reduce_controller(G, K, use_nugap=False)
        monkeypatch.setenv("WORKBENCH_BLAS_THREADS", "auto")
        reduce_controller(G, K, use_nugap=False)
        monkeypatch.setenv("WORKBENCH_BLAS_THREADS", "two")
        with pytest.raises(ModelError, match="WORKBENCH_BLAS_THREADS"):
            reduce_controller(G, K, use_nugap=False)
    assert seen[0] == {1}  # the default: one thread inside
    assert seen[1] == outer  # "auto": the caller's setting (2 where the BLAS allows) is left
