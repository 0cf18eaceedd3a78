"""Razinkova adaptive terms: the γ analysis (Routh–Hurwitz, decay rate, LMI) and the stepper."""

import json

import numpy as np
import pytest

from workbench.adaptive import (
    PAPER_GAMMAS,
    AxisLoop,
    RazinkovaTerms,
    analyse_gamma,
    gamma_stability_region,
    razinkova_axis_matrix,
)
from workbench.certify.trajectory import lmi_decay_certificate, max_lmi_decay_rate, pd_integral_lmi
from workbench.errors import ModelError, SynthesisError

# Crazyflie 2.1 pitch axis with the cascaded-PD gains K_p = 4, K_d = 3, k_p,θ = 625, k_d,θ = 35
CF = AxisLoop(kp=4.0, kd=3.0, kp_att=625.0, kd_att=35.0, inertia=1.43e-5, g=9.81)


def max_re(A):
    return float(np.max(np.linalg.eigvals(A).real))


@pytest.mark.parametrize("kp,kd", [(4.0, 3.0), (1.0, 0.5), (25.0, 10.0)])
def test_third_order_region_is_routh_hurwitz(kp, kd):
    ((lo, hi),) = gamma_stability_region(AxisLoop(kp=kp, kd=kd))
    assert lo == 0.0
    assert hi == pytest.approx(kp * kd, rel=1e-9)  # s³ + k_d s² + k_p s + γ: γ < k_p k_d


@pytest.mark.parametrize("injection", ["acceleration", "torque"])
def test_fifth_order_region_edges_are_imaginary_axis_crossings(injection):
    ((lo, hi),) = gamma_stability_region(CF, injection)
    assert lo == 0.0 and np.isfinite(hi)
    assert max_re(razinkova_axis_matrix(CF, hi, injection)) == pytest.approx(0.0, abs=1e-6)
    assert max_re(razinkova_axis_matrix(CF, hi * (1 - 1e-4), injection)) < 0
    assert max_re(razinkova_axis_matrix(CF, hi * (1 + 1e-4), injection)) > 0
    # independent sweep: no other stable γ beyond the edge
    for g in hi * np.geomspace(1.01, 1e3, 40):
        assert max_re(razinkova_axis_matrix(CF, g, injection)) > 0


def test_fast_inner_loop_recovers_the_reduced_region():
    for kpa in (1e4, 1e6):
        loop = AxisLoop(kp=4.0, kd=3.0, kp_att=kpa, kd_att=2 * np.sqrt(kpa), inertia=1.43e-5)
        ga = analyse_gamma(loop, "torque")
        ((lo, hi),) = ga.region
        assert ga.reduced_region[1] == pytest.approx(12.0 * 1.43e-5 * kpa / 9.81)
        rel = abs(hi / ga.reduced_region[1] - 1)
        assert rel < (0.05 if kpa == 1e4 else 0.005)


@pytest.mark.parametrize("injection", ["acceleration", "torque"])
def test_chosen_gamma_maximises_the_decay_rate(injection):
    ga = analyse_gamma(CF, injection)
    ((lo, hi),) = ga.region
    grid = np.linspace(lo, hi, 3001)[1:-1]
    best = max(-max_re(razinkova_axis_matrix(CF, g, injection)) for g in grid)
    assert ga.decay_rate >= best - 1e-6
    assert ga.decay_rate > 0 and ga.contains(ga.gamma)
    assert ga.gain_margin == pytest.approx(hi / ga.gamma)
    # the two injections describe the same loop up to the scale g/(I k_p,θ)
    other = analyse_gamma(CF, "acceleration" if injection == "torque" else "torque")
    assert other.decay_rate == pytest.approx(ga.decay_rate, rel=1e-6)


def test_lmi_certifies_the_decay_rate_of_the_chosen_gamma():
    ga = analyse_gamma(CF, "torque")
    assert lmi_decay_certificate(ga.A, 0.9 * ga.decay_rate).verdict
    assert not lmi_decay_certificate(ga.A, 1.1 * ga.decay_rate).verdict
    assert max_lmi_decay_rate(ga.A, tol=1e-3) == pytest.approx(ga.decay_rate, rel=5e-3)


def test_reduced_loop_lmi_matches_routh():
    ga = analyse_gamma(AxisLoop(kp=4.0, kd=3.0))
    assert ga.gamma == pytest.approx(2.0, rel=1e-6)
    assert ga.decay_rate == pytest.approx(1.0, rel=1e-6)  # k_d/3, (s+1)(s²+2s+2)
    assert max_lmi_decay_rate(ga.A, tol=1e-4) == pytest.approx(1.0, abs=2e-3)
    assert pd_integral_lmi(4.0, 3.0, 11.9).verdict
    assert not pd_integral_lmi(4.0, 3.0, 12.1).verdict


def test_paper_gammas_against_the_region():
    """Torque injection (the paper's form), CF gains above: Table I γ inside, Table II γ outside."""
    ((lo, hi),) = gamma_stability_region(CF, "torque")
    assert 0.005 < hi < 0.0157
    inside = {k: analyse_gamma(CF, "torque", gamma=g).contains(g) for k, g in PAPER_GAMMAS.items()}
    assert inside == {
        "table1_case2": True,
        "table1_case3": True,
        "table1_case4": True,
        "table2_case2": False,
        "table2_case3": False,
        "table2_case4": False,
    }
    assert analyse_gamma(CF, "torque", gamma=0.0157).decay_rate < 0


def test_unstable_pd_loop_has_no_gamma():
    with pytest.raises(SynthesisError, match="no gamma"):
        analyse_gamma(AxisLoop(kp=4.0, kd=3.0, kp_att=1.0, kd_att=0.01))


def test_terms_signs_batch_and_validation():
    rng = np.random.default_rng(51)
    big = RazinkovaTerms([0.5, 0.25], "torque")
    one = RazinkovaTerms([0.5, 0.25], "torque")
    big.reset(1000)
    one.reset(1)
    for _ in range(20):
        err = rng.normal(size=(1000, 3))
        big.step(0.01, err)
        one.step(0.01, err[999:])
    np.testing.assert_array_equal(big.A[999:], one.A)
    tq = big.torque_terms()
    np.testing.assert_array_equal(tq[:, 1], big.A[:, 0])  # τ_θ += A_x
    np.testing.assert_array_equal(tq[:, 0], -big.A[:, 1])  # τ_φ −= A_y
    np.testing.assert_array_equal(big.accel_terms()[:, :2], big.A)
    with pytest.raises(ModelError, match="gamma"):
        RazinkovaTerms(-1.0)
    with pytest.raises(ModelError, match="injection"):
        RazinkovaTerms(1.0, "force")


def test_min_gain_margin_is_met():
    free = analyse_gamma(CF, "torque")
    ga = analyse_gamma(CF, "torque", min_gain_margin=10.0)
    assert ga.gain_margin >= 10.0 - 1e-9
    assert ga.decay_rate <= free.decay_rate + 1e-12
    d = json.loads(json.dumps(ga.to_dict(), allow_nan=False))
    assert d["gamma"] == ga.gamma and d["injection"] == "torque" and "A" not in d
    assert {
        "region",
        "decay_rate",
        "gain_margin",
        "gain_reduction_margin",
        "reduced_region",
        "disturbance_gain",
    } <= set(d)
    assert set(ga.arrays()) == {"A"}
