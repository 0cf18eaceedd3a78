"""ncfmargin, nugap and margins: published values, grid cross-checks, invariants."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from syn_systems import stable_ss

from workbench.synthesis import margins, ncfmargin, ncfsyn, nugap

s = control.tf("s")


def _grid_b(P, K, w):
    """1/max σ̄([I; K](I + PK)⁻¹[I, P]) on a grid, from python-control frequency responses."""
    P, K = control.ss(P), control.ss(K)
    Pr = np.asarray(control.frequency_response(P, w).complex).reshape(P.noutputs, P.ninputs, -1)
    Kr = np.asarray(control.frequency_response(K, w).complex).reshape(K.noutputs, K.ninputs, -1)
    ny = P.noutputs
    peak = 0.0
    for k in range(w.size):
        Pk, Kk = Pr[:, :, k], Kr[:, :, k]
        S = np.linalg.inv(np.eye(ny) + Pk @ Kk)
        H = np.vstack([np.eye(ny), Kk]) @ S @ np.hstack([np.eye(ny), Pk])
        peak = max(peak, np.linalg.svd(H, compute_uv=False)[0])
    return 1 / peak


def test_matlab_ncfmargin_doc_values():
    P = 4 / (s - 0.001)
    assert abs(ncfmargin(P, 1) - 0.7069) < 5e-5
    assert abs(ncfmargin(P, 10) - 0.0995) < 5e-5


def test_unstable_loop_has_zero_margin():
    P = 4 / (s - 0.001)
    assert ncfmargin(P, -1) == 0.0  # positive feedback: pole at 4.001


def test_no_phantom_integrator_modes():
    """K = W1 Ks with W1 = 1/s; the margin of (G, K) equals the closed-form DC limit."""
    G = (s + 5) / (s**2 + 2 * s + 10)
    d = ncfsyn(G, 1 / s)
    assert abs(ncfmargin(G, d.K) - 1 / math.sqrt(5)) < 1e-9
    assert abs(ncfmargin(d.Gs, d.Ks) - d.b_achieved) < 1e-9


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 5), m=st.integers(1, 2), p=st.integers(1, 2))
def test_ncfmargin_matches_grid(seed, n, m, p):
    G = stable_ss(seed, n, m, p, with_d=True, unstable=1)
    K = ncfsyn(G, factor=1.3).K
    b = ncfmargin(G, K)
    wgrid = np.geomspace(1e-3, 1e3, 3000)
    bg = _grid_b(G, K, wgrid)
    assert b > 0
    assert bg >= b - 1e-9  # the grid can only miss the peak
    assert bg - b < 2e-3


def test_nugap_zero_for_identical_and_symmetric():
    P1, P2 = 1 / (s + 1), 2 / (s + 3)
    assert nugap(P1, P1) < 1e-6
    assert abs(nugap(P1, P2) - nugap(P2, P1)) < 1e-6


def test_nugap_equals_chordal_distance_when_winding_condition_holds():
    P1, P2 = 1 / (s + 1), 1 / (s + 1.1)
    w = np.geomspace(1e-3, 1e3, 200000)
    p1, p2 = 1 / (1j * w + 1), 1 / (1j * w + 1.1)
    kappa = np.abs(p1 - p2) / np.sqrt((1 + abs(p1) ** 2) * (1 + abs(p2) ** 2))
    assert abs(nugap(P1, P2) - kappa.max()) < 1e-6


def test_nugap_winding_number_condition():
    """0.1/(s+1) vs 0.1/(s−1): chordal distance ≤ 0.2/1.01 < 1 everywhere, but
    1 + P2~P1 = 1 − 0.01/(s+1)² has no RHP zero while P2 has one RHP pole, so
    the winding-number condition fails and δν = 1.  At high gain (10/(s±1)) it
    holds (1 − 100/(s+1)² has the RHP zero s = 9) and δν is the chordal
    distance, max 20/101 at ω = 0."""
    assert nugap(0.1 / (s + 1), 0.1 / (s - 1)) == 1.0
    assert abs(nugap(10 / (s + 1), 10 / (s - 1)) - 20 / 101) < 1e-9


def test_nugap_robust_stability_theorem():
    """δν(P1, P2) < b(P1, K) ⇒ K stabilises P2 with
    arcsin b(P2, K) ≥ arcsin b(P1, K) − arcsin δν (Vinnicombe 2001)."""
    P1 = 1 / (s - 1) * 4
    K = ncfsyn(P1).K
    b1 = ncfmargin(P1, K)
    for P2 in (4.4 / (s - 1.1), 3.5 / (s - 0.8), 4 / (s - 1) * 30 / (s + 30)):
        d = nugap(P1, P2)
        assert d < b1
        b2 = ncfmargin(P2, K)
        assert math.asin(b2) >= math.asin(b1) - math.asin(d) - 1e-6


def test_nugap_mimo_against_direct_chordal_distance():
    P1 = stable_ss(3, 4, 2, 2, with_d=True)
    P2 = control.ss(P1.A * 1.05, P1.B, P1.C, P1.D)
    w = np.geomspace(1e-3, 1e3, 20000)
    R1 = np.asarray(control.frequency_response(P1, w).complex).reshape(2, 2, -1)
    R2 = np.asarray(control.frequency_response(P2, w).complex).reshape(2, 2, -1)
    kap = 0.0
    for k in range(w.size):
        A1, A2 = R1[:, :, k], R2[:, :, k]
        L = np.linalg.cholesky(np.linalg.inv(np.eye(2) + A2 @ A2.conj().T))
        Rr = np.linalg.cholesky(np.linalg.inv(np.eye(2) + A1.conj().T @ A1))
        kap = max(kap, np.linalg.svd(L.conj().T @ (A2 - A1) @ Rr, compute_uv=False)[0])
    d = nugap(P1, P2)
    assert d >= kap - 1e-6 and d - kap < 1e-3


def test_margins_integrator():
    m = margins(control.tf(1, [1, 0]))
    assert abs(m.phase_margin - 90) < 1e-9 and m.gain_margin == math.inf
    assert abs(m.disk_margin - 2) < 1e-9 and m.stable


def test_margins_third_order_against_closed_form():
    L = 2 / (s + 1) ** 3  # phase crossover at sqrt(3), |L| = 2/8 there: GM = 4
    m = margins(L)
    assert abs(m.gain_margin - 4) < 1e-6
    assert abs(m.loops[0].gm_frequency - math.sqrt(3)) < 1e-6
    w = np.geomspace(1e-3, 1e3, 100000)
    l = 2 / (1j * w + 1) ** 3
    alpha = 2 / np.max(np.abs((1 - l) / (1 + l)))
    assert abs(m.disk_margin - alpha) < 1e-5
    lo, hi = m.loops[0].disk_gain_margin
    assert lo < 1 < hi <= m.gain_margin  # the disk is inside the classical margins


def test_margins_loop_at_a_time_decoupled():
    L1, L2 = 2 / (s + 1) ** 3, 3 / (s * (s + 2))
    L = control.append(control.ss(L1), control.ss(L2))
    m = margins(L)
    for i, Li in enumerate((L1, L2)):
        mi = margins(Li)
        assert abs(m.loops[i].phase_margin - mi.phase_margin) < 1e-6
        assert abs(m.loops[i].disk_margin - mi.disk_margin) < 1e-6
    assert abs(m.disk_margin_multiloop - min(x.disk_margin for x in m.loops)) < 1e-6


def test_margins_unstable_loop():
    m = margins(-2 / (s + 1))
    assert not m.stable and m.disk_margin_multiloop == 0.0


def test_nugap_discrete_equals_chordal_distance_on_the_unit_circle():
    P1, P2 = control.tf([0.5], [1, -0.5], 0.1), control.tf([0.55], [1, -0.45], 0.1)
    th = np.linspace(0, np.pi, 200001)
    zz = np.exp(1j * th)
    p1, p2 = 0.5 / (zz - 0.5), 0.55 / (zz - 0.45)
    kappa = np.abs(p1 - p2) / np.sqrt((1 + abs(p1) ** 2) * (1 + abs(p2) ** 2))
    assert abs(nugap(P1, P2) - kappa.max()) < 1e-6


def test_nugap_closed_form_interior_peak():
    """k1/(s+1) against k2/(s+1): with u = 1 + ω², κ² = (k1 − k2)² u / ((u + k1²)(u + k2²)),
    largest at u = |k1 k2| (when ≥ 1), so δν = |k1 − k2| / (|k1| + |k2|): 1/5 for gains 2 and 3
    at ω = √5, and 5/11 for 1.5 and 4 at ω = √5 too (peaks between grid points)."""
    assert abs(nugap(2 / (s + 1), 3 / (s + 1)) - 0.2) < 1e-6
    assert abs(nugap(1.5 / (s + 1), 4 / (s + 1)) - 2.5 / 5.5) < 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_batched_frequency_response_and_nugap_match_the_loop(seed):
    from workbench.synthesis import _lti
    from workbench.synthesis._margins import _evals, _evals_loop, _nugap, _resp_batched

    n, m, p = 6, 2, 3
    P1 = stable_ss(seed, n=n, m=m, p=p, with_d=True)
    P2 = stable_ss(seed + 100, n=n + 2, m=m, p=p, with_d=True, unstable=seed % 2)
    w = np.concatenate([[0.0], np.geomspace(1e-3, 1e4, 997)])
    for P in (P1, P2):
        data = _lti.ss_data(P, "P")[:4]
        g_loop = _lti.freqresp(*data, w)
        g = _resp_batched(data, w)
        np.testing.assert_allclose(g, g_loop, rtol=1e-9, atol=1e-12 * np.abs(g_loop).max())
    # a defective A (Jordan block): the eigenvector matrix is singular, the stacked solve is used
    J = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    data = (J, np.ones((3, 1)), np.ones((1, 3)), np.zeros((1, 1)))
    np.testing.assert_allclose(_resp_batched(data, w), _lti.freqresp(*data, w), rtol=1e-10)
    assert abs(_nugap(P1, P2, _evals) - _nugap(P1, P2, _evals_loop)) < 1e-9
