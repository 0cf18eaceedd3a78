"""ncfsyn against published values (S&P Example 9.3, MATLAB ncfsyn help, SLICOT SB10ID)
and properties (stabilising, b ≥ 1/γ) on systems frozen by seed."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from syn_systems import closed_loop_poles, stable_ss

from workbench.errors import SynthesisError
from workbench.synthesis import ncfmargin, ncfsyn

s = control.tf("s")

SB10ID_A = np.array(
    [
        [-1, 0, 4, 5, -3, -2],
        [-2, 4, -7, -2, 0, 3],
        [-6, 9, -5, 0, 2, -1],
        [-8, 4, 7, -1, -3, 0],
        [2, 5, 8, -9, 1, -4],
        [3, -5, 8, 0, 2, -6],
    ],
    float,
)
SB10ID_B = np.array([[-3, -4], [2, 0], [-5, -7], [4, -6], [-3, 9], [1, -2]], float)
SB10ID_C = np.array([[1, -1, 2, -4, 0, -3], [-3, 0, 5, -1, 1, 1], [-7, 5, 0, -8, 2, -2]], float)
SB10ID_D = np.array([[1, -2], [0, 4], [5, -3]], float)


def sp93():
    return 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2), (s + 2) / s


def test_sp_example_9_3_gamma_min():
    G, W1 = sp93()
    d = ncfsyn(G, W1)
    assert abs(d.gamma_min - 2.34) <= 0.005


def test_sp_example_9_3_zoh_discrete_gamma_min():
    G, W1 = sp93()
    Gd = control.c2d(control.ss(G * W1), 0.01, "zoh")
    d = ncfsyn(Gd)
    assert abs(d.gamma_min - 2.4086) <= 0.005
    assert d.dt == 0.01 and d.K.dt == 0.01
    # the discrete controller stabilises the discrete plant (independent route)
    assert np.max(np.abs(closed_loop_poles(Gd, d.K))) < 1
    assert d.b_achieved >= 1 / d.gamma - 1e-6


def test_matlab_ncfsyn_help_example():
    G = (s + 5) / (s**2 + 2 * s + 10)
    d = ncfsyn(G, 1 / s)
    assert abs(d.gamma_min - 1.4506) <= 5e-5
    assert abs(d.b_achieved - 0.6325) <= 5e-5
    # K has an integrator: b(G, K) = 1/sqrt(1 + G(0)^-2) = 1/sqrt(5) for any gamma
    for factor in (1.1, 2.0):
        K = ncfsyn(G, 1 / s, factor=factor).K
        assert abs(ncfmargin(G, K) - 1 / math.sqrt(5)) <= 1e-6


def test_sb10id_example_mimo_with_d():
    G = control.ss(SB10ID_A, SB10ID_B, SB10ID_C, SB10ID_D)
    d = ncfsyn(G, tol=1e-3)
    assert abs(d.gamma_min - 3.3209) <= 5e-5
    assert abs(d.b_achieved - 1 / d.gamma) <= 1e-3


def test_gamma_absolute_and_tol_forms():
    G, W1 = sp93()
    gmin = ncfsyn(G, W1).gamma_min
    assert ncfsyn(G, W1, gamma=3.0).gamma == 3.0
    assert abs(ncfsyn(G, W1, tol=0.05).gamma - 1.05 * gmin) < 1e-12
    assert abs(ncfsyn(G, W1).gamma - 1.1 * gmin) < 1e-12
    with pytest.raises(SynthesisError, match="gamma_min"):
        ncfsyn(G, W1, gamma=0.99 * gmin)


def test_negative_feedback_convention_and_k_composition():
    G, W1 = sp93()
    d = ncfsyn(G, W1)
    # python-control's own negative-feedback loop is stable with K and with Ks on Gs
    assert np.max(closed_loop_poles(G, d.K).real) < 0
    assert np.max(closed_loop_poles(d.Gs, d.Ks).real) < 0
    # K = W1 Ks W2 (frequency by frequency)
    w = np.array([0.1, 1.0, 7.0, 50.0])
    K_ref = control.ss(W1) * d.Ks
    a = control.frequency_response(d.K, w).complex.ravel()
    b = control.frequency_response(K_ref, w).complex.ravel()
    assert np.allclose(a, b, rtol=1e-8)


def test_b_achieved_is_independent_of_the_formula():
    """b(Gs, Ks) against a dense-grid evaluation of the four-block closed loop."""
    G = (s + 5) / (s**2 + 2 * s + 10) / s
    d = ncfsyn(G)
    Gs, Ks = control.ss(d.Gs), control.ss(d.Ks)
    S = control.feedback(control.ss([], [], [], [[1.0]]), Gs * Ks)  # (1 + G K)^-1
    blocks = [[S, S * Gs], [Ks * S, Ks * S * Gs]]
    w = np.geomspace(1e-3, 1e3, 4000)
    peak = 0.0
    resp = [[control.frequency_response(b_, w).complex.ravel() for b_ in row] for row in blocks]
    for k in range(w.size):
        M = np.array([[resp[i][j][k] for j in range(2)] for i in range(2)])
        peak = max(peak, np.linalg.svd(M, compute_uv=False)[0])
    assert abs(1 / peak - d.b_achieved) < 1e-3


def test_prefilter_gives_unit_dc_tracking():
    G = 1 / ((s + 1) * (s + 3))
    d = ncfsyn(G, 5.0)  # no integrator: T(0) != 1
    T = control.feedback(control.ss(G) * d.K, 1)
    t0 = float(np.real(control.dcgain(T)))
    assert abs(t0 - 1) > 1e-3
    assert abs(t0 * d.prefilter[0, 0] - 1) < 1e-9


def test_unstabilisable_shaped_plant_names_the_mode():
    A = np.diag([1.0, -2.0])
    B = np.array([[0.0], [1.0]])  # the unstable mode at 1 is uncontrollable
    C = np.array([[1.0, 1.0]])
    with pytest.raises(SynthesisError, match="not stabilisable.*uncontrollable"):
        ncfsyn(control.ss(A, B, C, 0))
    with pytest.raises(SynthesisError, match="not detectable.*unobservable"):
        ncfsyn(control.ss(A.T, C.T, B.T, 0))


def test_to_dict_is_json_serialisable():
    import json

    d = ncfsyn(*sp93())
    out = json.loads(json.dumps(d.to_dict()))
    assert out["ks_convention"] == "negative"
    assert "K" not in out and "closed_loop_poles" not in out  # systems and arrays go to arrays()
    a = d.arrays()
    assert {"K_A", "K_B", "K_C", "K_D", "Ks_A", "Gs_A", "W1_D", "closed_loop_poles"} <= set(a)
    assert np.iscomplexobj(a["closed_loop_poles"])


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 6),
    m=st.integers(1, 3),
    p=st.integers(1, 3),
    unstable=st.integers(0, 2),
    with_d=st.booleans(),
)
def test_property_controller_stabilises_and_meets_margin(seed, n, m, p, unstable, with_d):
    G = stable_ss(seed, n, m, p, with_d=with_d, unstable=min(unstable, n))
    d = ncfsyn(G, factor=1.05)
    assert d.b_achieved >= 1 / d.gamma - 1e-6
    assert np.max(closed_loop_poles(G, d.K).real) < 0
    assert d.b_achieved <= 1 / d.gamma_min + 1e-6  # no controller beats the optimum


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 5))
def test_property_discrete(seed, n):
    G = stable_ss(seed, n, 2, 2, dt=0.05, unstable=1)
    d = ncfsyn(G)
    assert d.b_achieved >= 1 / d.gamma - 1e-6
    assert np.max(np.abs(closed_loop_poles(G, d.K))) < 1
