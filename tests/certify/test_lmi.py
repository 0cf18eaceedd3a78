"""LMI certificates (cvxpy + Clarabel) cross-checked against eigenvalues and the
Hamiltonian / AB13DD H∞ norm; systems frozen by seed."""

import json
import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "synthesis"))
from syn_systems import stable_ss  # noqa: E402

from workbench.certify.lmi import (  # noqa: E402
    bounded_real_certificate,
    hamiltonian_norm_below,
    lyapunov_certificate,
)
from workbench.errors import CertificateFailed, ModelError  # noqa: E402


def test_lyapunov_certificate_matrices_check():
    A = np.array([[-1.0, 10.0], [0.0, -2.0]])
    c = lyapunov_certificate(A, eps=1e-3)
    assert c.verdict and c.agrees
    P = c.P
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() >= 1 - 1e-9
    assert np.linalg.eigvalsh(A.T @ P + P @ A).max() <= -1e-3 * (1 - 1e-8)
    d = json.loads(json.dumps(c.to_dict()))
    assert d["verdict"] is True and d["explanation"] == c.explanation and "P" not in d
    assert set(c.arrays()) == {"P"}


def test_lyapunov_unstable_and_marginal():
    for A in (np.array([[0.1, 1.0], [0.0, -2.0]]), np.array([[0.0, 1.0], [-1.0, 0.0]])):
        c = lyapunov_certificate(A)
        assert not c.verdict and c.agrees and not c.eig_stable
        with pytest.raises(CertificateFailed, match="LyapunovCertificate: no Lyapunov certificate"):
            c.require()


def test_lyapunov_discrete():
    A = np.array([[0.5, 2.0], [0.0, -0.9]])
    assert lyapunov_certificate(A, dt=0.1).verdict
    assert not lyapunov_certificate(A * 1.2, dt=0.1).verdict
    G = control.ss(A, [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.1)
    assert lyapunov_certificate(G).verdict


def test_lyapunov_rejects_bad_input():
    with pytest.raises(ModelError, match="square"):
        lyapunov_certificate(np.ones((2, 3)))
    with pytest.raises(ModelError, match="eps"):
        lyapunov_certificate(-np.eye(2), eps=0)


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 20), unstable=st.integers(0, 1))
def test_property_lyapunov_agrees_with_eigenvalues(seed, n, unstable):
    A = stable_ss(seed, n, 1, 1, unstable=unstable).A
    c = lyapunov_certificate(A, eps=1e-8)
    assert c.agrees and c.verdict == (unstable == 0)


def test_bounded_real_first_order():
    G = control.tf(1, [1, 1])
    c = bounded_real_certificate(G)
    assert abs(c.gamma - 1) < 1e-6 and c.verdict and c.agrees
    assert bounded_real_certificate(G, 1.01).verdict
    bad = bounded_real_certificate(G, 0.99)
    assert not bad.verdict and bad.agrees and not bad.hamiltonian_below


@settings(max_examples=10, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 20),
    m=st.integers(1, 3),
    p=st.integers(1, 3),
    with_d=st.booleans(),
)
def test_property_lmi_and_riccati_agree_on_gamma(seed, n, m, p, with_d):
    G = stable_ss(seed, n, m, p, with_d=with_d)
    c = bounded_real_certificate(G)
    assert c.verdict
    assert abs(c.gamma - c.hinf_norm) <= 1e-5 * c.hinf_norm
    # independent check of the certified level and of a level just below the norm
    assert hamiltonian_norm_below(G.A, G.B, G.C, G.D, c.gamma * (1 + 1e-6))
    assert not hamiltonian_norm_below(G.A, G.B, G.C, G.D, c.hinf_norm * (1 - 1e-4))


def test_minimised_gamma_agrees_with_the_hamiltonian_just_above_it():
    # the optimum sits on ‖G‖∞, where the Hamiltonian has imaginary-axis eigenvalues: the
    # independent check is made at gamma (1 + rtol), and `agrees` must then hold
    for G in (stable_ss(3, 6, 2, 2), stable_ss(8, 12, 1, 3, with_d=True)):
        c = bounded_real_certificate(G)
        assert c.verdict and c.hamiltonian_below and c.agrees
        assert not hamiltonian_norm_below(G.A, G.B, G.C, G.D, c.hinf_norm * (1 - 1e-4))


def test_bounded_real_discrete():
    G = control.c2d(stable_ss(4, 5, 2, 2), 0.1)
    c = bounded_real_certificate(G)
    assert c.verdict and c.agrees and abs(c.gamma - c.hinf_norm) <= 1e-5 * c.hinf_norm
    # grid lower bound of the discrete norm
    w = np.linspace(0, math.pi / 0.1, 20000)
    H = np.asarray(control.frequency_response(G, w).complex).reshape(2, 2, -1)
    peak = max(np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(w.size))
    assert peak <= c.gamma * (1 + 1e-9) and peak >= c.gamma * (1 - 1e-3)


def test_bounded_real_unstable_system_has_no_certificate():
    c = bounded_real_certificate(control.tf(1, [1, -1]))
    assert not c.verdict and math.isinf(c.hinf_norm)


def test_solver_thread_count_does_not_change_the_certificates(monkeypatch):
    # Clarabel's factorisation runs on WORKBENCH_LMI_THREADS threads (default 1, its own
    # default is one per core): the certificates do not depend on it
    from workbench.certify._certificate import solver_threads

    G = stable_ss(8, 12, 1, 3, with_d=True)
    A = np.asarray(control.c2d(G, 0.05).A)
    monkeypatch.delenv("WORKBENCH_LMI_THREADS", raising=False)
    assert solver_threads() == 1
    one = bounded_real_certificate(G), lyapunov_certificate(A, dt=0.05)
    monkeypatch.setenv("WORKBENCH_LMI_THREADS", "2")
    assert solver_threads() == 2
    two = bounded_real_certificate(G), lyapunov_certificate(A, dt=0.05)
    for a, b in zip(one, two):
        assert a.verdict and b.verdict and a.agrees and b.agrees
        np.testing.assert_allclose(a.P, b.P, rtol=1e-8, atol=1e-8 * np.abs(a.P).max())
    assert abs(one[0].gamma - two[0].gamma) <= 1e-9 * one[0].gamma


def test_solver_threads_rejects_a_bad_count(monkeypatch):
    from workbench.certify._certificate import solver_threads
    from workbench.errors import SpecError

    monkeypatch.setenv("WORKBENCH_LMI_THREADS", "two")
    with pytest.raises(SpecError, match="WORKBENCH_LMI_THREADS.*'two'"):
        solver_threads()
    monkeypatch.setenv("WORKBENCH_LMI_THREADS", "auto")
    assert solver_threads() >= 1
