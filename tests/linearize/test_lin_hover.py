"""Hover models: analytic against the simulator's numerical Jacobian for every preset, plus
closed-form entries from the papers (docs/studies/), and the generic Jacobian routine."""

import numpy as np
import pytest

from workbench.errors import ModelError
from workbench.linearize import FULL_STATES, flap_jacobian, hover_model, jacobian, linearize, trim
from workbench.vehicles import load

CASES = [
    ("crazyflie21", {}),
    ("bebop2", {}),
    ("octorotor", {}),
    ("octorotor", {"mixer": "paper_pairs"}),
    ("spherical_uav", {}),
]


def _close(a, b):
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9 * max(np.abs(a).max(), 1.0))


@pytest.mark.parametrize("name,ov", CASES)
@pytest.mark.parametrize(
    "inputs,actuators", [("rotors", False), ("wrench", False), ("rotors", True)]
)
def test_analytic_equals_numerical(name, ov, inputs, actuators):
    v = load(name, **ov)
    a = hover_model(v, inputs=inputs, actuators=actuators)
    n = hover_model(v, inputs=inputs, actuators=actuators, method="numerical")
    assert list(a.state_labels) == list(n.state_labels)
    assert list(a.input_labels) == list(n.input_labels)
    _close(a.A, n.A)
    _close(a.B, n.B)
    assert list(a.state_labels[:12]) == list(FULL_STATES)


def test_sil_geometry_hover():
    # Bebop 2 with its asymmetric RotorS rotors: unequal hover speeds, still analytic = numerical
    from workbench.dynamics import Model

    v = load("bebop2")
    a = hover_model(v, geometry="sil")
    t = trim(v, geometry="sil")
    assert np.ptp(t.speeds) > 1.0
    n = linearize(Model(v, geometry="sil"), t)
    _close(a.A, n.A)
    _close(a.B, n.B)


def test_wrench_inputs_of_a_quadrotor_are_the_rigid_body():
    # through the mixer: vz' = T/m, omega' = I^-1 tau, exactly (Bebop 2, docs/studies/bebop2_sil.md)
    G = hover_model("bebop2", inputs="wrench")
    assert list(G.input_labels) == ["T", "tau_x", "tau_y", "tau_z"]
    B = np.zeros((12, 4))
    B[5, 0] = 1 / 0.5
    B[9:12, 1:4] = np.diag(1 / np.array([0.00389, 0.00389, 0.0078]))
    np.testing.assert_allclose(G.B, B, atol=1e-9)
    assert G.A[3, 7] == pytest.approx(9.81) and G.A[4, 6] == pytest.approx(-9.81)


def test_crazyflie_rotor_inputs():
    # dT/dOmega = 2 k_f Omega_hover = 2 * 2.3e-8 * 1788.55 per rotor
    G = hover_model("crazyflie21")
    np.testing.assert_allclose(G.B[5], 2 * 2.3e-8 * 1788.5505 / 0.030, rtol=1e-6)
    # roll from rotor 2 (+y) vs 4 (-y): L * 2 k_f Omega / Ixx
    b = 0.046 * 2 * 2.3e-8 * 1788.5505 / 1.43e-5
    np.testing.assert_allclose(G.B[9], [0, b, 0, -b], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        G.A[9:12, 9:12],
        -np.diag(1.0972e-5 / np.array([1.43e-5, 1.43e-5, 2.89e-5])),
        rtol=1e-12,
        # the rotors' gyroscopic coupling J_r sum(s_i Omega_i) cancels at hover to round-off
        atol=1e-12,
    )


def test_spherical_flaps():
    # Matassini et al. eqs. (3)-(4): flap alpha1 tilts the thrust towards -y_B and rolls by -d_V T
    v = load("spherical_uav")
    G = hover_model(v)
    assert list(G.input_labels) == ["Omega1", "Omega2", "alpha1", "alpha2"]
    T = 0.590 * 9.81
    assert G.B[4, 2] == pytest.approx(-T / 0.590) and G.B[3, 3] == pytest.approx(-T / 0.590)
    Iinv = np.linalg.inv(v.inertia)
    np.testing.assert_allclose(G.B[9:12, 2], Iinv @ [-8.572e-3 * T, 0, 0], rtol=1e-12)
    # the linearised flap allocation is invertible: det = -F^2 d_V^2
    # (docs/studies/spherical_uav_nndob.md, control allocation)
    assert np.linalg.det(flap_jacobian(T, 8.572e-3)) == pytest.approx(
        -((T * 8.572e-3) ** 2), rel=1e-12
    )
    W = hover_model(v, inputs="wrench")
    assert list(W.input_labels) == ["T", "tau_x", "tau_y", "tau_z"]
    # through the flap allocation the torques reach the body as I^-1 tau
    np.testing.assert_allclose(W.B[9:12, 1:4], Iinv, rtol=1e-9, atol=1e-9 * np.abs(Iinv).max())


def test_outputs_and_errors():
    G = hover_model("bebop2", outputs=["z", "phi", "theta", "psi"])
    assert list(G.output_labels) == ["z", "phi", "theta", "psi"] and G.C.shape == (4, 12)
    with pytest.raises(ModelError, match="unknown names"):
        hover_model("bebop2", outputs=["yaw"])
    # the numerical linearisation selects its outputs the same way
    N = linearize("bebop2", outputs=["z", "phi", "theta", "psi"])
    assert list(N.output_labels) == ["z", "phi", "theta", "psi"]
    np.testing.assert_array_equal(N.C, G.C)
    assert not N.D.any()
    with pytest.raises(ModelError, match=r"outputs = \['yaw'\]: unknown names \['yaw'\]"):
        linearize("bebop2", outputs=["yaw"])
    with pytest.raises(ModelError, match="inputs"):
        hover_model("bebop2", inputs="speeds")
    with pytest.raises(ModelError, match="central"):
        linearize("bebop2", method="complex")


def test_hover_is_the_expected_structure():
    # position is a triple integrator chain from tilt: x'' = g theta, y'' = -g phi
    G = hover_model("octorotor")
    poles = np.linalg.eigvals(G.A)
    assert np.allclose(poles, 0)  # no drag in the preset: all poles at the origin


def test_jacobian_routine():
    f = lambda x: np.array([np.sin(x[0]) * x[1], x[1] ** 2 + np.exp(x[0])])  # noqa: E731
    x0 = np.array([0.3, -1.2])
    exact = np.array([[np.cos(0.3) * -1.2, np.sin(0.3)], [np.exp(0.3), -2.4]])
    np.testing.assert_allclose(jacobian(f, x0), exact, rtol=1e-9)
    np.testing.assert_allclose(jacobian(f, x0, method="complex"), exact, rtol=1e-14)
    # one-sided second-order stencil is exact on quadratics at a bound
    g = lambda x: np.array([3 * x[0] + x[0] ** 2])  # noqa: E731
    np.testing.assert_allclose(jacobian(g, np.array([0.0]), lower=[0.0]), [[3.0]], rtol=1e-9)
