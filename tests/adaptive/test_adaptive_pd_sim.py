"""PD + Razinkova adaptive terms in the simulator (crazyflie21, constant wind force)."""

import numpy as np
import pytest

from workbench.certify.trajectory import tracking_convergence
from workbench.controllers.adaptive_pd import AdaptivePD, axis_loops
from workbench.controllers.pd import CascadedPD, allocation_matrix
from workbench.dynamics import Model
from workbench.dynamics.disturbances import ConstantWind
from workbench.sim import simulate
from workbench.vehicles import load

CF = load("crazyflie21")
REF = np.array([0.0, 0.0, 1.0])
F = np.array([0.02, 0.01, 0.0])  # N: 0.67 and 0.33 m/s², tilt 3.9° and 1.9°


def run(ctl, T=20.0):
    x0 = Model(CF).hover_state(1, position=REF)
    r = simulate(CF, ctl, x0, T, ref=REF, disturbances=[ConstantWind(F)], decimate=10)
    return r.t, r.x[0, :, :3] - REF


def test_plain_pd_leaves_the_static_error_F_over_m_kp():
    t, e = run(CascadedPD(CF))
    # linear steady state: 0 = −K_p x + F/m
    np.testing.assert_allclose(e[-1, :2], F[:2] / (CF.mass * 4.0), rtol=0.02)


@pytest.mark.parametrize("injection", ["acceleration", "torque"])
def test_adaptive_terms_remove_the_static_error(injection):
    ctl = AdaptivePD(CF, injection=injection)  # γ from the analysis
    assert ctl.stable
    for a in ctl.analysis:
        assert a.decay_rate > 1.0 and a.gain_margin > 5.0
    t, e = run(ctl)
    conv = tracking_convergence(t, e[:, :2], tol=1e-4)
    assert conv.verdict, conv.explanation
    # the linear decay rate bounds the tail: |e(20)| well below |e|_peak e^{−λ 10}
    assert conv.tail_error < conv.peak_error * np.exp(-0.5 * ctl.analysis[0].decay_rate * 10)


def test_gamma_outside_the_region_is_reported_and_fails_in_flight():
    ctl = AdaptivePD(CF, injection="torque", gamma=0.0157)  # Crazyflie study, Table II case 2
    assert not ctl.stable
    assert ctl.analysis[0].decay_rate < 0
    t, e = run(ctl)
    conv = tracking_convergence(t, e[:, :2], tol=1e-2)
    assert not conv.verdict
    assert conv.tail_error > 0.5  # growing oscillation, m


def test_torque_injection_equals_a_body_torque_offset():
    """The acceleration-reference realisation of the torque path adds exactly [−A_y, A_x, 0]."""
    rng = np.random.default_rng(61)
    ctl = AdaptivePD(CF, injection="torque", gamma=0.004)
    pd = CascadedPD(CF)
    n = 5
    ctl.reset(n)
    pd.reset(n)
    ctl.terms.A = rng.normal(scale=2e-5, size=(n, 2))  # N m
    A = ctl.terms.A.copy()
    y = Model(CF).hover_state(n, position=REF)
    y[:, :3] += rng.normal(scale=0.01, size=(n, 3))
    ref = np.concatenate(
        [np.broadcast_to(REF, (n, 3)), rng.uniform(-0.5, 0.5, (n, 1))], axis=1
    )  # with ψ_T
    B = allocation_matrix(CF)
    w_ad = ctl.update(0.0, y, ref).copy()
    w_pd = pd.update(0.0, y, ref).copy()
    d = (w_ad**2 - w_pd**2) @ B.T
    np.testing.assert_allclose(d[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(d[:, 1], -A[:, 1], rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(d[:, 2], A[:, 0], rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(d[:, 3], 0.0, atol=1e-14)


def test_batch_of_1000_equals_single():
    rng = np.random.default_rng(62)
    big, one = AdaptivePD(CF), AdaptivePD(CF)
    big.reset(1000)
    one.reset(1)
    y = Model(CF).hover_state(1000, position=REF)
    for _ in range(10):
        y[:, :6] += rng.normal(scale=0.01, size=(1000, 6))
        ub = big.update(0.0, y, None).copy()
        u1 = one.update(0.0, y[123:124], None).copy()
        np.testing.assert_array_equal(ub[123:124], u1)
    np.testing.assert_array_equal(big.terms.A[123:124], one.terms.A)


def test_axis_loops_use_vehicle_data():
    lx, ly = axis_loops(CascadedPD(CF))
    assert lx.inertia == CF.inertia[1][1] and ly.inertia == CF.inertia[0][0]
    assert lx.drag == pytest.approx(CF.drag[0] / CF.mass)
