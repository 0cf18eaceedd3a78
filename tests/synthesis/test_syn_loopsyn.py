"""target_loop and loopsyn: closed-form target, fit to target, the Crazyflie rotor-failure plant."""

import math

import control
import numpy as np
import pytest
from syn_systems import closed_loop_poles, rotor_plant

from workbench.errors import ModelError
from workbench.synthesis import loopsyn, margins, ncfmargin, reduce_controller, target_loop

s = control.tf("s")


def mag(G, w):
    return float(np.abs(control.frequency_response(G, [w]).complex).ravel()[0])


def test_target_loop_seed001_is_1000_over_10s_plus_1():
    gd = target_loop(60, 100, -20)
    ref = 1000 / (10 * s + 1)
    for w in (0.01, 0.1, 1, 100, 1e4):
        assert abs(mag(gd, w) / mag(ref, w) - 1) < 1e-5
    assert abs(mag(gd, 100) - 1) < 1e-12


@pytest.mark.parametrize("slope,rolloff", [(-20, None), (-40, None), (-20, -60), (-40, -80)])
def test_target_loop_features(slope, rolloff):
    gd = target_loop(40, 10, slope, rolloff=rolloff)
    assert abs(mag(gd, 10) - 1) < 1e-9
    assert abs(20 * math.log10(mag(gd, 1e-5)) - 40) < 1e-3
    # local slope at crossover, dB/decade
    sl = 20 * math.log10(mag(gd, 10 * 1.01) / mag(gd, 10 / 1.01)) / (2 * math.log10(1.01))
    assert abs(sl - slope) < (4 if rolloff else 1)
    hf = 20 * math.log10(mag(gd, 1e6) / mag(gd, 1e5))
    assert abs(hf - (rolloff or slope)) < 0.1


def test_target_loop_rejects_bad_features():
    with pytest.raises(ModelError, match="slope"):
        target_loop(60, 100, -30)
    with pytest.raises(ModelError, match="crossover"):
        target_loop(60, -1)
    with pytest.raises(ModelError, match="rolloff"):
        target_loop(60, 100, -40, rolloff=-20)


def test_loopsyn_simple_plant_follows_target():
    G = 1 / (s + 1)
    gd = target_loop(40, 10, -20)
    r = loopsyn(G, gd)
    fit = {row.band: row for row in r.fit_shaped}
    assert fit["low"].shortfall_db < 1.0 and fit["below"].shortfall_db < 1.0
    assert fit["above"].excess_db < 1.0
    assert np.max(closed_loop_poles(G, r.K).real) < 0
    assert r.gamma < 1.6 and abs(r.b - ncfmargin(G, r.K)) < 1e-9
    assert r.K.nstates == r.order
    # one encoding: nested results become dicts, systems (the TF target too) go to arrays()
    import json

    d = json.loads(json.dumps(r.to_dict()))
    assert d["design"]["ks_convention"] == "negative" and "Gd" not in d
    assert [row["band"] for row in d["fit_shaped"]] == [row.band for row in r.fit_shaped]
    assert {"K_A", "W_A", "Gd_A", "Gd_D"} <= set(r.arrays())


def test_loopsyn_user_weight_and_shape_errors():
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    W = (s + 2) / s
    r = loopsyn(G, target_loop(40, 10, -20), W=W)
    assert abs(r.gamma_min - 2.34) < 0.005  # S&P Example 9.3 again, through loopsyn
    with pytest.raises(ModelError, match="ny <= nu"):
        loopsyn(
            control.ss(np.array([[-1.0]]), [[1.0]], [[1.0], [2.0]], [[0.0], [0.0]]),
            target_loop(40, 10),
        )


def test_loopsyn_non_square_plant():
    G = control.ss(
        np.diag([-1.0, -2.0]),
        np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 1.0]]),
        np.eye(2),
        np.zeros((2, 3)),
    )
    r = loopsyn(G, target_loop(40, 10))
    assert r.K.ninputs == 2 and r.K.noutputs == 3
    assert np.max(closed_loop_poles(G, r.K).real) < 0


def test_loopsyn_seed001_rotor_failure_plant():
    """The 5-state, 3×3 rotor-failure plant (lightly damped poles at ±90.96j,
    −0.767 ± 92.87j next to the 100 rad/s crossover) with Gd = 1000/(10 s + 1)."""
    G = rotor_plant()
    r = loopsyn(G, target_loop(60, 100, -20))
    assert r.gamma < 2.5
    assert np.max(closed_loop_poles(G, r.K).real) < 0
    m = margins(G * r.K)
    assert m.stable and m.phase_margin > 45 and m.disk_margin > 0.8
    below = {row.band: row for row in r.fit_shaped}["low"]
    assert below.shortfall_db < 3.0
    tab = reduce_controller(G, r.K, use_nugap=False)
    assert tab.chosen_order < r.order
    assert np.max(closed_loop_poles(G, tab.K_reduced).real) < 0


@pytest.mark.parametrize("n,half", [(1, 3), (6, 3), (7, 3), (410, 7), (1000, 0), (50, 60)])
def test_the_running_median_is_each_windows_median(n, half):
    # oracle: the definition, one window at a time (cut at the ends)
    from workbench.synthesis._loopsyn import _smooth_log

    y = np.random.default_rng(n + half).standard_normal(n) * 20
    y[n // 2] = 1e3  # a resonance spike
    ref = np.array([np.median(y[max(0, i - half) : i + half + 1]) for i in range(n)])
    np.testing.assert_array_equal(_smooth_log(y, half), ref)
