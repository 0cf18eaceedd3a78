"""Vehicle presets: published constants, units and sources, overrides and validation."""

import dataclasses
import math

import numpy as np
import pytest

from workbench.errors import ModelError
from workbench.vehicles import Rotor, Vehicle, list_presets, load

PRESETS = ["bebop2", "crazyflie21", "octorotor", "spherical_uav"]


def test_list_presets():
    assert list_presets() == PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_every_value_has_unit_and_source(name):
    v = load(name)
    assert isinstance(v, Vehicle)
    for key, rec in v.sources.items():
        assert set(rec) == {"value", "unit", "source", "guess"}, key
        assert rec["unit"] != "" or key == "mixer", key
        assert len(rec["source"]) > 5, key
    for key in (
        "mass",
        "inertia",
        "rotors.k_f",
        "rotors.k_m",
        "rotors.omega_max",
        "rotors.positions",
    ):
        assert key in v.sources


def test_guesses_are_flagged():
    cf = load("crazyflie21").sources
    assert cf["k_r"]["guess"] and cf["rotors.tau_m"]["guess"] and cf["rotors.inertia"]["guess"]
    assert not cf["mass"]["guess"] and not cf["rotors.k_f"]["guess"]
    oc = load("octorotor").sources
    for key in ("inertia", "rotors.arm", "rotors.k_f", "rotors.k_m", "rotors.omega_max"):
        assert oc[key]["guess"], key
    assert not oc["mass"]["guess"]
    su = load("spherical_uav").sources
    for key in ("rotors.k_f", "rotors.omega_max", "rotors.omega_min", "rotors.k_m"):
        assert su[key]["guess"], key
    assert not su["flaps.d_V"]["guess"] and not su["rotors.tau_m"]["guess"]
    assert load("bebop2").sources["k_r"]["guess"]


def test_crazyflie_constants_seed_001a():
    v = load("crazyflie21")
    assert v.mass == 0.030 and v.g == 9.81
    np.testing.assert_array_equal(np.diag(v.inertia), [1.43e-5, 1.43e-5, 2.89e-5])
    r = v.rotors
    # "+" layout: rotor 1 at +x_B, 2 at +y_B, 3 at -x_B, 4 at -y_B; rotors 1, 3 give +z_B moment
    np.testing.assert_allclose(
        [ri.position for ri in r], [[0.046, 0, 0], [0, 0.046, 0], [-0.046, 0, 0], [0, -0.046, 0]]
    )
    assert [ri.spin for ri in r] == [1, -1, 1, -1]
    assert all(ri.k_f == 2.3e-8 and ri.k_m == 7.8e-11 and ri.omega_max == 2500 for ri in r)
    # derived numbers (docs/studies/crazyflie_wind_and_rotor_failure.md): hover 1788.6 rad/s, T/W = 1.954, F_max = 0.14375 N
    assert round(math.sqrt(v.weight / (4 * r[0].k_f)), 1) == 1788.6
    assert round(4 * r[0].k_f * 2500**2 / v.weight, 3) == 1.954
    assert math.isclose(r[0].k_f * 2500**2, 0.14375, rel_tol=1e-12)
    # spinning hover after a rotor loss: r_bar = m g d / k_r = 90.96 rad/s
    d = r[0].k_m / r[0].k_f
    assert round(v.weight * d / v.k_r[2], 2) == 90.96
    assert round(r[0].inertia, 10) == 3.5e-8
    # horizontal drag estimate: rotor H-force k_d * sum(w_i) at hover (k_d as for k_r)
    w_h = math.sqrt(v.weight / (4 * r[0].k_f))
    assert math.isclose(v.drag[0], 1.025e-6 * 4 * w_h, rel_tol=1e-3) and v.drag[2] == 0.0
    assert v.sources["drag"]["guess"]


def test_bebop_constants_seed_003():
    v = load("bebop2")
    r = v.rotors
    assert v.mass == 0.5 and v.thrust_cap == 18.6
    np.testing.assert_array_equal(np.diag(v.inertia), [0.00389, 0.00389, 0.0078])
    assert all(ri.tau_m == 0.0125 and ri.omega_max == 1475 for ri in r)
    assert math.isclose(r[0].k_m / r[0].k_f, 0.016, rel_tol=1e-5)
    # numbering 1 FR, 2 BR, 3 BL, 4 FL at (+-l/sqrt2, +-l/sqrt2)
    l = 0.12905
    signs = [(1, -1), (-1, -1), (-1, 1), (1, 1)]
    for ri, (sx, sy) in zip(r, signs):
        np.testing.assert_allclose(
            ri.position[:2], [sx * l / math.sqrt(2), sy * l / math.sqrt(2)], rtol=1e-6
        )
    # docs/studies/bebop2_sil.md: hover 378.7 rad/s, 4 b_f Omega_max^2 = 74.4 N, 18.6 N <=> Omega_max / 2
    assert round(math.sqrt(v.weight / (4 * r[0].k_f)), 1) == 378.7
    assert round(4 * r[0].k_f * 1475**2, 1) == 74.4
    assert round(4 * r[0].k_f * 737.5**2, 1) == 18.6
    # asymmetric SIL geometry (RotorS)
    sil = v.sil_rotors
    np.testing.assert_array_equal(sil[0].position, [0.08441, -0.09784, 0.03])
    np.testing.assert_array_equal(sil[2].position, [-0.06854, 0.09784, 0.03])
    # k_r estimate as for the Crazyflie: k_d l^2 (w1 + w3) at the spinning hover
    w = math.sqrt(v.weight / (2 * r[0].k_f))
    assert math.isclose(v.k_r[0], 8.06428e-5 * l**2 * 2 * w, rel_tol=1e-4)
    w_h = math.sqrt(v.weight / (4 * r[0].k_f))
    assert math.isclose(v.drag[1], 8.06428e-5 * 4 * w_h, rel_tol=1e-4) and v.drag[2] == 0.0


def test_octorotor_both_mixers_seed_000d():
    co = load("octorotor")
    pp = load("octorotor", mixer="paper_pairs")
    assert co.mixer == "coaxial" and pp.mixer == "paper_pairs"
    assert [r.spin for r in co.rotors] == [(-1) ** i for i in range(8)]
    assert [r.spin for r in pp.rotors] == [-1, -1, 1, 1, -1, -1, 1, 1]
    assert co.mass == 1.7 and np.allclose(np.diag(co.inertia), [0.03, 0.03, 0.05])
    # coaxial pairs: rotors 2k-1 and 2k share an arm
    for k in range(4):
        np.testing.assert_array_equal(co.rotors[2 * k].position, co.rotors[2 * k + 1].position)
        assert np.isclose(np.linalg.norm(co.rotors[2 * k].position), 0.3)
    with pytest.raises(ModelError, match="mixer"):
        load("octorotor", mixer="quad_x")


def test_spherical_uav_table1_seed_002b():
    v = load("spherical_uav")
    assert v.mass == 0.590 and v.flaps.d_V == 8.572e-3 and v.flaps.tau == 0.175
    assert v.flaps.angle_max == math.pi / 4 and v.flaps.angle_min == -math.pi / 4
    # the NED -> FLU axis change keeps the eigenvalues 2.744e-3, 3.393e-3, 3.920e-3
    ev = np.linalg.eigvalsh(v.inertia)
    np.testing.assert_allclose(ev, [2.744e-3, 3.393e-3, 3.920e-3], atol=1.5e-6)
    P = np.diag([1.0, -1.0, -1.0])
    I_ned = np.array([[3393.0, 6.0, -6.9], [6.0, 3918.3, 47.1], [-6.9, 47.1, 2745.9]]) * 1e-6
    np.testing.assert_allclose(v.inertia, P @ I_ned @ P, rtol=1e-12)
    r1, r2 = v.rotors
    assert r1.spin == -r2.spin and r1.tau_m == 0.175
    # the derived speed range reproduces the total force range [0.6818, 7.6542] N ...
    assert math.isclose(2 * r1.k_f * r1.omega_max**2, 7.6542, rel_tol=1e-6)
    assert math.isclose(2 * r1.k_f * r1.omega_min**2, 0.6818, rel_tol=1e-5)
    # ... and the torque range +-0.0352 N m; mg is 75.6 % of the largest force
    assert math.isclose(r1.k_m * (r1.omega_max**2 - r1.omega_min**2), 0.0352, rel_tol=1e-5)
    assert round(v.weight / 7.6542, 3) == 0.756


def test_overrides_apply_and_are_recorded():
    v = load("crazyflie21", mass=0.029, omega_max=2600, k_r=2e-5)
    assert v.mass == 0.029
    assert all(r.omega_max == 2600.0 for r in v.rotors)
    np.testing.assert_array_equal(v.k_r, [2e-5] * 3)
    assert v.sources["mass"]["source"] == "override" and v.sources["mass"]["unit"] == "kg"
    assert v.sources["rotors.omega_max"]["value"] == 2600
    assert load("spherical_uav", flap_tau=0.05).flaps.tau == 0.05
    assert load("crazyflie21", rotor_inertia=0.0).rotors[0].inertia == 0.0


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"mas": 1.0}, ["mas", "expected one of"]),
        ({"mass": -1.0}, ["mass", "-1.0", "> 0"]),
        ({"mass": "heavy"}, ["mass", "heavy"]),
        ({"omega_max": -5}, ["omega_max", "-5"]),
        ({"omega_min": 3000}, ["omega_min", "3000"]),
        ({"inertia": [1.0, 2.0]}, ["inertia", "shape"]),
        ({"inertia": [1.0, -2.0, 3.0]}, ["inertia", "positive definite"]),
        ({"k_r": -1.0}, ["k_r", ">= 0"]),
        ({"thrust_cap": 0.0}, ["thrust_cap", "0.0"]),
        ({"flap_tau": 0.1}, ["flap_tau", "no flaps"]),
    ],
)
def test_bad_overrides_name_field_value_expectation(kw, words):
    with pytest.raises(ModelError) as exc:
        load("crazyflie21", **kw)
    for w in words:
        assert w in str(exc.value)


def test_unknown_preset():
    with pytest.raises(ModelError, match="unknown preset 'f450'"):
        load("f450")


def test_vehicle_is_frozen():
    v = load("bebop2")
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.mass = 1.0
    with pytest.raises(ValueError):
        v.inertia[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.rotors[0].k_f = 1.0
    assert v.replace(mass=0.6).mass == 0.6 and v.mass == 0.5


def test_rotor_validation():
    with pytest.raises(ModelError, match="spin"):
        Rotor(position=[0, 0, 0], spin=0, k_f=1e-8, k_m=1e-10)
    with pytest.raises(ModelError, match="position"):
        Rotor(position=[0, 0], spin=1, k_f=1e-8, k_m=1e-10)


def test_limits_can_be_lifted():
    """The pipeline's ``ignore_limits``: no speed limit, no thrust cap."""
    v = load("bebop2", omega_max=math.inf, thrust_cap=None)
    assert v.thrust_cap is None and all(math.isinf(r.omega_max) for r in v.rotors)
    from workbench.dynamics import Mixer

    om = Mixer(v).allocate([[30.0, 0.0, 0.0, 0.0]])
    assert math.isclose(Mixer(v).wrench(om)[0, 0], 30.0, rel_tol=1e-12)
