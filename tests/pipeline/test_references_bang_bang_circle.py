"""The ``bang_bang`` and ``circle`` scenario references: closed forms against finite
differences, rest at the stops, the bang-bang reaching its target at rest, and the
validity box centred on the goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.pipeline._scenarios import (
    goal_position,
    reference_function,
    start_position,
    trajectory,
)
from workbench.pipeline._spec import (
    BangBangReference,
    CircleReference,
    DesignErrors,
    ScenarioSpec,
    parse_design,
)


def _fd_check(ref, times, h=1e-5, rtol=2e-5, atol=1e-6):
    """Central differences of position, velocity and acceleration against v, a, j."""
    for t in times:
        lo, hi = trajectory(ref, t - h), trajectory(ref, t + h)
        fd = (hi[:3] - lo[:3]) / (2 * h)  # d/dt of p, v, a
        exact = trajectory(ref, t)[1:]
        scale = np.abs(exact).max() + 1.0
        np.testing.assert_allclose(fd, exact, rtol=rtol, atol=atol * scale, err_msg=f"t = {t}")


# ------------------------------------------------------------------ bang-bang


def test_bang_bang_derivatives_match_finite_differences():
    ref = BangBangReference(acceleration=1.3, at=0.5)
    T = 2 * math.sqrt(math.sqrt(50) / 1.3)
    times = np.linspace(0.6, 0.5 + T - 0.1, 23)
    times = times[np.abs(times - (0.5 + T / 2)) > 1e-3]  # not on the switch
    _fd_check(ref, times)


def test_bang_bang_reaches_the_target_at_rest_along_y_equals_x():
    ref = BangBangReference()  # defaults: origin to [5, 5, 0] at 1 m/s²
    D = math.sqrt(50.0)
    T = 2 * math.sqrt(D)
    start, end = trajectory(ref, 0.0), trajectory(ref, T)
    np.testing.assert_allclose(start[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(start[1], 0, atol=1e-12)
    np.testing.assert_allclose(end[0], [5, 5, 0], atol=1e-12)
    np.testing.assert_allclose(end[1:], 0, atol=1e-12)
    late = trajectory(ref, T + 10.0)
    np.testing.assert_allclose(late[0], [5, 5, 0], atol=1e-12)
    np.testing.assert_allclose(late[1:], 0, atol=1e-12)
    for t in np.linspace(0.01, T - 0.01, 40):  # on the line y = x, |a| = 1 m/s²
        p, v, a, _ = trajectory(ref, t)
        assert p[0] == pytest.approx(p[1], abs=1e-12) and p[2] == 0
        assert np.linalg.norm(a) == pytest.approx(1.0)
        assert np.sign(a @ [1, 1, 0]) == (1 if t < T / 2 else -1)
    # top speed √(a D) at the midpoint
    assert np.linalg.norm(trajectory(ref, T / 2)[1]) == pytest.approx(math.sqrt(D))


def test_bang_bang_by_duration():
    ref = BangBangReference(target=(3.0, 0.0, 1.0), start=(0.0, 0.0, 1.0), duration=4.0)
    a = trajectory(ref, 1.0)[2]
    assert a[0] == pytest.approx(4 * 3.0 / 16.0)  # a = 4 D / T²
    np.testing.assert_allclose(trajectory(ref, 4.0)[:2], [[3, 0, 1], [0, 0, 0]], atol=1e-12)


def test_bang_bang_takes_acceleration_or_duration_not_both():
    with pytest.raises(ValueError, match="acceleration and duration"):
        BangBangReference(acceleration=1.0, duration=3.0)
    with pytest.raises(ValueError, match="target"):
        BangBangReference(target=(0.0, 0.0, 0.0))


# ------------------------------------------------------------------ circle


def test_circle_derivatives_match_finite_differences():
    ref = CircleReference(
        radius=1.5,
        centre=(1.0, -2.0, 0.5),
        durations=(3.0, 4.0),
        dwell=1.0,
        angles=(30.0, 150.0, -60.0),
    )
    times = [0.2, 1.1, 1.5, 2.9, 4.2, 5.0, 6.5, 7.9]
    _fd_check(ref, times)


def test_circle_stays_on_the_circle_and_rests_at_the_waypoints():
    ref = CircleReference()  # radius 2, every 90°, 5 s legs, 2 s dwell
    for t in np.linspace(0.0, 30.0, 301):
        p = trajectory(ref, t)[0]
        assert math.hypot(p[0], p[1]) == pytest.approx(2.0) and p[2] == 0.0
    arrivals = (5.0, 12.0, 19.0, 26.0)
    for k, t_arr in enumerate(arrivals):
        ang = math.radians(90.0 * (k + 1))
        for t in (t_arr, t_arr + 1.0, t_arr + 1.999):  # at rest through the dwell
            p, v, a, j = trajectory(ref, min(t, 30.0))
            np.testing.assert_allclose(p, [2 * math.cos(ang), 2 * math.sin(ang), 0], atol=1e-12)
            np.testing.assert_allclose(np.r_[v, a], 0.0, atol=1e-12)
    # the minimum-jerk leg: zero velocity and acceleration at both ends, moving in between
    assert np.linalg.norm(trajectory(ref, 2.5)[1]) == pytest.approx(
        1.875 * 2.0 * (math.pi / 2) / 5.0
    )


def test_circle_durations_one_per_leg():
    with pytest.raises(ValueError, match="durations"):
        CircleReference(angles=(0.0, 90.0, 180.0), durations=(1.0,))


# ------------------------------------------------------------------ wiring


@pytest.mark.parametrize(
    "reference",
    [{"kind": "bang_bang"}, {"kind": "circle", "radius": 3.0, "dwell": 0.5}],
)
def test_reference_function_and_start_and_goal(reference):
    sc = ScenarioSpec.model_validate({"duration": 30.0, "reference": reference})
    f = reference_function(sc, [0.0, 0.0, 0.0])
    for t in (0.0, 1.3, 4.0, 12.0, 29.0):
        r = f(t)
        np.testing.assert_allclose(r[:9], trajectory(sc.reference, t)[:3].ravel())
    np.testing.assert_allclose(start_position(sc), f(0.0)[:3])
    np.testing.assert_allclose(goal_position(sc), f(1e6)[:3], atol=1e-12)


def _hold_design(centre: str, box: float, force=(0.0, 0.0, 0.0)):
    return parse_design(
        {
            "schema_version": 2,
            "name": "box",
            "vehicle": {"preset": "crazyflie21"},
            "model": {"kind": "hover"},
            "controllers": {"pd": {"kind": "cascaded_pd"}},
            "simulation": {
                "physics_hz": 1000.0,
                "fidelity": ["ideal"],
                "box": box,
                "box_centre": centre,
            },
            "scenarios": {
                "far": {
                    "duration": 1.5,
                    "reference": {"kind": "hold", "position": [30.0, 0.0, 0.0]},
                    "initial_states": {"count": 2},
                    "wind": {"force": list(force)},
                }
            },
        }
    )


@pytest.mark.parametrize(
    ("centre", "box", "force", "outcome"),
    [
        ("goal", 20.0, (0, 0, 0), "ok"),  # 30 m from the origin, at the goal
        ("origin", 20.0, (0, 0, 0), "left_box"),  # outside ±20 m about the origin
        # F/(m k_p) = 0.05/(0.03·4) = 0.42 m of offset: out of a ±0.2 m box about the goal
        ("goal", 0.2, (0.05, 0, 0), "left_box"),
    ],
)
def test_the_box_about_the_goal_aborts_a_run_as_lost(centre, box, force, outcome):
    from workbench import pipeline

    d = _hold_design(centre, box, force)
    veh = pipeline.build_vehicle(d)
    model = pipeline.build_model(d, veh)
    ctx = pipeline.variant_context(d, "pd", veh, model)
    ver = pipeline.verify(d, veh, model, {"pd": (ctx, pipeline.run_variant(ctx))})
    (flight,) = ver.flights
    assert flight.outcomes == {outcome: 2}


def test_box_centre_is_checked():
    with pytest.raises(DesignErrors, match="box_centre"):
        _hold_design("middle", 20.0)
