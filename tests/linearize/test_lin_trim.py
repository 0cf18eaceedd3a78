"""Trims and their actuator-limit feasibility (docs/studies/crazyflie_wind_and_rotor_failure.md,
spinning hover and feasibility; docs/studies/bebop2_sil.md, vehicle data)."""

import numpy as np
import pytest

from workbench.dynamics import Env, Model
from workbench.errors import InfeasibleTrim, ModelError
from workbench.linearize import opposite_rotor, trim
from workbench.linearize._frames import euler_from_quat
from workbench.vehicles import list_presets, load


def test_crazyflie_rotor_failure_is_infeasible_with_the_numbers():
    # Crazyflie spinning hover: F1 = F3 = mg/2 needs 2529 rad/s > 2500; largest mass 29.3 g.
    with pytest.raises(InfeasibleTrim) as exc:
        trim("crazyflie21", failed_rotor=4)
    msg = str(exc.value)
    assert "rotors 1 and 3 need 2529 rad/s" in msg
    assert "limit 2500 rad/s" in msg
    assert "largest feasible mass 29.3 g" in msg
    d = exc.value.details
    assert d["violating"] == [1, 3]
    assert d["speed_needed"][0] == pytest.approx(2529.39, abs=0.01)
    assert d["thrust_needed"][0] == pytest.approx(0.14715, rel=1e-9)
    assert d["thrust_available"][0] == pytest.approx(0.14375, rel=1e-9)
    # 2.4 % short of force
    assert d["thrust_needed"][0] / d["thrust_available"][0] - 1 == pytest.approx(0.0237, abs=5e-4)
    assert d["max_feasible_mass"] == pytest.approx(0.0293068, rel=1e-5)
    assert d["verdict"] is False and d["explanation"] == msg  # details: Feasibility.to_dict()
    assert exc.value.exit_code == 3


@pytest.mark.parametrize("failed", [1, 2, 3, 4])
def test_crazyflie_every_rotor_failure_infeasible(failed):
    with pytest.raises(InfeasibleTrim):
        trim("crazyflie21", failed_rotor=failed)


def test_largest_feasible_mass_is_the_boundary():
    m_max = trim("crazyflie21", 4, ignore_limits=True).feasibility.max_feasible_mass
    assert trim(load("crazyflie21", mass=0.999 * m_max), 4).feasibility.verdict
    with pytest.raises(InfeasibleTrim):
        trim(load("crazyflie21", mass=1.001 * m_max), 4)
    # a higher speed limit also makes the paper's trim feasible
    assert trim(load("crazyflie21", omega_max=2530.0), 4).feasibility.verdict


def test_limits_ignored_are_recorded():
    t = trim("crazyflie21", 2, ignore_limits=True)
    assert t.limits_ignored and t.feasibility.limits_ignored and not t.feasibility.verdict
    assert "limits ignored" in t.feasibility.explanation
    assert t.to_dict()["limits_ignored"] is True
    # the spinning-hover equilibrium: opposite rotor (4) at zero, rotors 1, 3 at mg/2
    np.testing.assert_allclose(t.forces, [0.14715, 0.0, 0.14715, 0.0], rtol=1e-12, atol=1e-15)
    d = 7.8e-11 / 2.3e-8
    assert t.r_bar == pytest.approx(0.030 * 9.81 * d / 1.0972e-5, rel=1e-12)


def test_bebop_rotor_failure_is_feasible():
    for j in range(1, 5):
        t = trim("bebop2", failed_rotor=j)
        f = t.feasibility
        assert f.verdict and not t.limits_ignored
        m, g, kf = 0.5, 9.81, 8.54858e-6
        # two rotors at m g / 2 each: sqrt(2.4525 / b_f) = 535.6 rad/s < 1475
        assert np.sort(t.speeds)[-1] == pytest.approx(np.sqrt(m * g / 2 / kf), rel=1e-12)
        assert t.speeds[t.opposite_index] == 0.0 and t.speeds[j - 1] == 0.0
        assert "feasible" in f.explanation and "536 rad/s" in f.explanation
        # the 18.6 N total-thrust cap binds first: largest mass 18.6 / g
        assert f.max_feasible_mass == pytest.approx(18.6 / 9.81, rel=1e-12)


def test_opposite_rotors():
    assert [opposite_rotor(load("crazyflie21"), j) for j in (1, 2, 3, 4)] == [3, 4, 1, 2]
    assert [opposite_rotor(load("bebop2"), j) for j in (1, 2, 3, 4)] == [3, 4, 1, 2]


def test_bad_requests_name_the_problem():
    with pytest.raises(ModelError, match="quadrotor"):
        trim("octorotor", failed_rotor=1)
    with pytest.raises(ModelError, match="failed_rotor = 5"):
        trim("bebop2", failed_rotor=5)
    with pytest.raises(ModelError, match="k_r"):
        trim(load("bebop2", k_r=0.0), failed_rotor=1)


def test_minimum_speed_makes_rotor_failure_infeasible():
    # the opposite rotor must sit at zero thrust; a minimum speed forbids it
    with pytest.raises(InfeasibleTrim, match="minimum 100 rad/s") as exc:
        trim(load("bebop2", omega_min=100.0), failed_rotor=1)
    assert "no mass is feasible" in str(exc.value)


@pytest.mark.parametrize("name", list_presets())
def test_hover_trims(name):
    v = load(name)
    t = trim(v)
    assert t.feasibility.verdict and t.r_bar == 0.0
    np.testing.assert_allclose(t.wrench, [v.mass * v.g, 0, 0, 0], atol=1e-12 * v.mass * v.g)
    # the dynamics room's own hover speeds agree (independent min-norm solve)
    np.testing.assert_allclose(t.speeds, Model(v).hover_speeds(), rtol=1e-12)


def test_crazyflie_hover_speed():
    # Crazyflie vehicle data: hover at 1788.6 rad/s, T/W = 1.954
    t = trim("crazyflie21")
    np.testing.assert_allclose(t.speeds, 1788.55, atol=0.01)
    assert t.feasibility.max_feasible_mass / 0.030 == pytest.approx(1.954, abs=5e-4)


def _hold(vehicle, t, dt=2e-4, T=1.0):
    m = Model(vehicle)
    env = Env(1, m.n_rotors, instant_motors=False, saturate=t.feasibility.verdict)
    env.rotor_effectiveness = t.rotor_effectiveness[None]
    x0 = t.state[None].copy()
    return m.step(x0, t.input[None], dt, env, nsteps=int(round(T / dt)))[0]


@pytest.mark.parametrize(
    "name,failed",
    [
        ("crazyflie21", None),
        ("bebop2", None),
        ("octorotor", None),
        ("spherical_uav", None),
        ("bebop2", 1),
        ("bebop2", 4),
        ("crazyflie21", 4),
    ],
)
def test_simulation_stays_at_trim(name, failed):
    v = load(name)
    t = trim(v, failed, ignore_limits=True)
    x1 = _hold(v, t)
    # position, velocity, roll, pitch, body rates, rotor speeds: no drift
    assert np.abs(x1[:6]).max() < 1e-8
    eul = euler_from_quat(x1[6:10])
    assert np.abs(eul[:2]).max() < 1e-8
    assert np.abs(x1[10:] - t.state[10:]).max() < 1e-8
    # the attitude is the exact spin about z: q = (cos(r̄ t / 2), 0, 0, sin(r̄ t / 2))
    q_exact = np.array([np.cos(t.r_bar / 2), 0.0, 0.0, np.sin(t.r_bar / 2)])
    assert np.abs(x1[6:10] - q_exact).max() < 1e-8


def test_asymmetric_sil_geometry():
    # Bebop 2 with its RotorS rotor positions (front x = 0.08441, back x = -0.06854): the
    # moment balance puts a positive force on the opposite rotor when a front rotor is lost,
    # and asks for a negative one (impossible) when a back rotor is lost.
    v = load("bebop2")
    t = trim(v, 1, geometry="sil")
    assert t.feasibility.verdict and t.forces[2] > 0
    # independent check: forces balance weight and both tilting moments about the centre
    pos = np.array([r.position for r in v.sil_rotors])
    F = t.forces
    np.testing.assert_allclose(
        [F.sum(), F @ pos[:, 1], -F @ pos[:, 0]], [0.5 * 9.81, 0, 0], atol=1e-12
    )
    for j in (2, 3):
        with pytest.raises(InfeasibleTrim, match="cannot push down") as exc:
            trim(v, j, geometry="sil", ignore_limits=True)
        assert exc.value.details["verdict"] is False
