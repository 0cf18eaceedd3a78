"""hinfsyn: the NCF four-block problem (optimum = ncfsyn's closed-form γ_min),
python-control's hinfsyn as a cross-check, and an independent closed loop."""

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from syn_systems import stable_ss

from workbench.errors import ModelError
from workbench.synthesis import hinfsyn, ncf_plant, ncfsyn

s = control.tf("s")


def test_sp93_ncf_problem_reaches_gamma_min():
    Gs = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2) * (s + 2) / s
    r = hinfsyn(ncf_plant(Gs), 1, 1)
    assert abs(r.gamma - 2.34) <= 0.005
    assert r.gamma_start >= r.gamma and r.hinf_norm <= r.gamma * (1 + 1e-6)


@settings(max_examples=5, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 5), m=st.integers(1, 2), p=st.integers(1, 2))
def test_property_ncf_problem_matches_closed_form(seed, n, m, p):
    G = stable_ss(seed, n, m, p, unstable=1)
    gmin = ncfsyn(G).gamma_min
    r = hinfsyn(ncf_plant(G), p, m)
    assert abs(r.gamma - gmin) <= 1e-4 * gmin
    # independent closed loop: python-control's lower LFT
    cl = ncf_plant(G).lft(r.K_lft)
    assert np.max(cl.poles().real) < 0


def test_agrees_with_python_control_hinfsyn():
    G = stable_ss(7, 5, 2, 2, unstable=1)
    P = ncf_plant(G)
    r = hinfsyn(P, 2, 2)
    _, _, gam, _ = control.hinfsyn(P, 2, 2)
    assert abs(r.gamma - gam) <= 1e-3 * gam
    # negative-feedback K: u = -K y
    assert np.allclose(r.K.D, -r.K_lft.D) and np.allclose(r.K.C, -r.K_lft.C)


def test_bad_partition():
    P = ncf_plant(1 / (s + 1))
    with pytest.raises(ModelError, match="ncon"):
        hinfsyn(P, 1, 2)
