"""Allocation: round trips, closed-form mixers of the papers, Algorithm 1, the thrust cap, flaps."""

import math

import numpy as np
import pytest

from workbench.dynamics import Model
from workbench.dynamics.allocation import Mixer
from workbench.errors import ModelError
from workbench.vehicles import load

LAYOUTS = [
    ("crazyflie21", {}, "nominal"),
    ("bebop2", {}, "nominal"),
    ("bebop2", {}, "sil"),
    ("octorotor", {}, "nominal"),
    ("octorotor", {"mixer": "paper_pairs"}, "nominal"),
]


def _admissible_wrenches(mix, n, rng):
    """Wrenches of random in-range squared speeds near hover, whose minimum-norm inverse
    stays inside the limits (asserted)."""
    v = mix.vehicle
    hover = np.linalg.pinv(mix.M) @ [v.weight, 0, 0, 0]
    w2 = hover * rng.uniform(0.6, 1.4, (n, mix.n_rotors))
    W = w2 @ mix.M.T
    if v.thrust_cap is not None:
        assert np.all(W[:, 0] < v.thrust_cap)
    mn = W @ mix.M_pinv.T
    assert np.all(mn > mix.omega_min**2) and np.all(mn < mix.omega_max**2)
    return W


@pytest.mark.parametrize("name,kw,geometry", LAYOUTS)
@pytest.mark.parametrize("strategy", ["naive", "compensate"])
def test_allocation_round_trip(name, kw, geometry, strategy):
    mix = Mixer(load(name, **kw), geometry)
    W = _admissible_wrenches(mix, 200, np.random.default_rng(11))
    omega = mix.allocate(W, strategy)
    assert omega.shape == (200, mix.n_rotors)
    np.testing.assert_allclose(mix.wrench(omega), W, rtol=1e-10, atol=1e-12 * W[:, :1].max())


@pytest.mark.parametrize("name,kw,geometry", LAYOUTS)
def test_wrench_agrees_with_the_model(name, kw, geometry):
    """The mixer's M and the simulator's forces are computed independently."""
    v = load(name, **kw)
    mix, m = Mixer(v, geometry), Model(v, geometry)
    rng = np.random.default_rng(5)
    omega = m.hover_speeds() * rng.uniform(0.8, 1.2, (4, m.n_rotors))
    x = m.hover_state(4)
    x[:, m.ROTOR] = omega
    env = m.env(4, instant_motors=True, rotor_gyro=False)
    xd = m.rhs(0.0, x, omega, env)
    W = mix.wrench(omega)
    np.testing.assert_allclose(v.mass * (xd[:, 5] + v.g), W[:, 0], rtol=1e-12)
    np.testing.assert_allclose(xd[:, 10:13] @ v.inertia.T, W[:, 1:], rtol=1e-10, atol=1e-16)


def test_bebop_closed_form_mixer_seed_003b():
    v = load("bebop2")
    mix = Mixer(v)
    b_f, b_m, l = 8.54858e-6, 0.016, 0.12905
    rng = np.random.default_rng(2)
    W = np.column_stack(
        [rng.uniform(3, 8, 20), rng.uniform(-0.1, 0.1, (20, 2)), rng.uniform(-0.01, 0.01, 20)]
    )
    a = W[:, 0] / (4 * b_f)
    c = math.sqrt(2) * W[:, 1] / (4 * b_f * l)
    e = math.sqrt(2) * W[:, 2] / (4 * b_f * l)
    f = W[:, 3] / (4 * b_f * b_m)
    closed = np.column_stack([a - c - e - f, a - c + e + f, a + c + e - f, a + c - e + f])
    np.testing.assert_allclose(mix.squared_speeds(W), closed, rtol=1e-9)
    # the numbers of docs/studies/bebop2_sil.md (mixer): 1/(4 b_f) = 29244.6, sqrt2/(4 b_f l) = 320481.5, 1/(4 b_f b_m) = 1827789
    P = mix.M_pinv
    assert round(P[0, 0], 1) == 29244.6
    assert round(-P[0, 1], 1) == 320481.5
    assert round(-P[0, 3]) == 1827789
    # and the forward mixer (6) itself
    Om2 = closed[0]
    u_phi = b_f * l / math.sqrt(2) * (-Om2[0] - Om2[1] + Om2[2] + Om2[3])
    u_psi = b_f * b_m * (-Om2[0] + Om2[1] - Om2[2] + Om2[3])
    np.testing.assert_allclose(mix.M[1] @ Om2, u_phi, rtol=1e-7)
    np.testing.assert_allclose(mix.M[3] @ Om2, u_psi, rtol=1e-7)


@pytest.mark.parametrize("mixer", ["coaxial", "paper_pairs"])
def test_octorotor_closed_form_mixer_seed_000d(mixer):
    v = load("octorotor", mixer=mixer)
    mix = Mixer(v)
    b, d, l = v.rotors[0].k_f, v.rotors[0].k_m, 0.3
    s = np.array([r.spin for r in v.rotors])
    if mixer == "coaxial":
        assert s.tolist() == [1, -1, 1, -1, 1, -1, 1, -1]
    c2 = np.array([1, 1, 0, 0, -1, -1, 0, 0])
    c3 = np.array([0, 0, -1, -1, 0, 0, 1, 1])
    # rows orthogonal, M M^T = diag(8b^2, 4b^2l^2, 4b^2l^2, 8d^2)
    np.testing.assert_allclose(
        mix.M @ mix.M.T,
        np.diag([8 * b**2, 4 * b**2 * l**2, 4 * b**2 * l**2, 8 * d**2]),
        rtol=1e-12,
        atol=1e-14 * 8 * b**2,
    )
    rng = np.random.default_rng(4)
    W = np.column_stack(
        [rng.uniform(10, 25, 30), rng.uniform(-1, 1, (30, 2)), rng.uniform(-0.05, 0.05, 30)]
    )
    closed = (
        W[:, :1] / (8 * b)
        + c2 * W[:, 1:2] / (4 * b * l)
        + c3 * W[:, 2:3] / (4 * b * l)
        + s * W[:, 3:4] / (8 * d)
    )
    np.testing.assert_allclose(mix.squared_speeds(W), closed, rtol=1e-10)
    # U4 of the paper-literal mixer: d[(W3 + W4 + W7 + W8) - (W1 + W2 + W5 + W6)]
    if mixer == "paper_pairs":
        Om2 = closed[0]
        U4 = d * ((Om2[2] + Om2[3] + Om2[6] + Om2[7]) - (Om2[0] + Om2[1] + Om2[4] + Om2[5]))
        assert math.isclose(mix.M[3] @ Om2, U4, rel_tol=1e-12)


def _algorithm1(w, wmin2, wmax2):
    """Algorithm 1 of the Bebop 2 SIL study on the squared speeds, exactly as listed in
    docs/studies/bebop2_sil.md (clipping compensation)."""
    w = np.array(w, dtype=float)
    fix = 0.0
    if w.min() < wmin2:
        fix = wmin2 - w.min()
    elif w.max() > wmax2:
        fix = wmax2 - w.max()
    w = np.clip(w + fix, wmin2, wmax2)
    return np.sqrt(w)


@pytest.mark.parametrize(
    "name,kw",
    [
        ("bebop2", {}),
        ("crazyflie21", {}),
        ("octorotor", {}),
        ("octorotor", {"mixer": "paper_pairs"}),
    ],
)
def test_algorithm1_keeps_torques_changes_only_thrust(name, kw):
    v = load(name, **kw)
    mix = Mixer(v)
    wmax2 = v.rotors[0].omega_max ** 2
    hover = np.linalg.pinv(mix.M) @ [v.weight, 0, 0, 0]
    rng = np.random.default_rng(8)
    # wrenches that push some rotors below zero or above the limit (but span < limit)
    n = 100
    base = rng.uniform(0.2, 1.5, (n, 1)) * hover.mean()
    w2 = base + rng.uniform(-0.45, 0.45, (n, mix.n_rotors)) * wmax2
    W = w2 @ mix.M.T
    if v.thrust_cap is not None:
        W[:, 0] = np.minimum(W[:, 0], v.thrust_cap)
    mn = W @ mix.M_pinv.T
    span_ok = mn.max(axis=1) - mn.min(axis=1) <= wmax2
    clipped = (mn.min(axis=1) < 0) | (mn.max(axis=1) > wmax2)
    assert clipped.sum() > 30 and span_ok.sum() > 30
    om_c = mix.allocate(W, "compensate")
    om_n = mix.allocate(W, "naive")
    assert np.all(om_c >= 0) and np.all(om_c <= v.rotors[0].omega_max * (1 + 1e-12))
    Wc, Wn = mix.wrench(om_c), mix.wrench(om_n)
    sel = clipped & span_ok
    scale = np.abs(W[:, 1:]).max()
    # torques unchanged exactly, thrust changed by k_f * n * fix
    np.testing.assert_allclose(Wc[sel, 1:], W[sel, 1:], rtol=0, atol=1e-9 * scale)
    assert np.all(np.abs(Wc[sel, 0] - W[sel, 0]) > 1e-6)
    fix = (om_c[sel] ** 2 - mn[sel]).mean(axis=1)
    np.testing.assert_allclose(
        om_c[sel] ** 2 - mn[sel], np.repeat(fix[:, None], mix.n_rotors, 1), rtol=1e-9, atol=1e-6
    )
    np.testing.assert_allclose(Wc[sel, 0] - W[sel, 0], mix.M[0].sum() * fix, rtol=1e-8)
    # naive clipping does change the torques on the same requests
    assert np.abs(Wn[sel, 1:] - W[sel, 1:]).max() > 1e-3 * scale
    # and agrees with the literal listing of Algorithm 1 (for vehicles without a cap)
    for i in np.flatnonzero(clipped)[:20]:
        np.testing.assert_allclose(om_c[i], _algorithm1(mn[i], 0.0, wmax2), rtol=1e-12, atol=1e-9)


def test_compensation_on_asymmetric_sil_geometry_keeps_torques():
    v = load("bebop2")
    mix = Mixer(v, "sil")
    # the SIL pitch row does not sum to zero: the shift is the thrust-only null direction
    assert abs(mix.M[2].sum()) > 1e-8 and not np.allclose(mix.shift, 1.0)
    np.testing.assert_allclose(mix.M[1:] @ mix.shift, 0.0, atol=1e-18)
    W = np.array([[4.0, 0.0, 0.0, 0.12]])  # large yaw: rotors 1, 3 go negative
    assert (mix.squared_speeds(W) < 0).any()
    Wc = mix.wrench(mix.allocate(W, "compensate"))
    np.testing.assert_allclose(Wc[0, 1:], W[0, 1:], atol=1e-12)
    assert Wc[0, 0] > W[0, 0]


def test_bebop_thrust_cap():
    mix = Mixer(load("bebop2"))
    om = mix.allocate([[30.0, 0.0, 0.0, 0.0]])
    assert math.isclose(mix.wrench(om)[0, 0], 18.6, rel_tol=1e-12)
    np.testing.assert_allclose(
        om, 737.5, rtol=1e-3
    )  # 18.6 N <=> Omega_max / 2 (docs/studies/bebop2_sil.md)


def test_naive_clipping_of_seed_003f():
    v = load("crazyflie21")
    mix = Mixer(v)
    W = np.array([[0.5, 0.0, 0.0, 5e-4]])
    w = mix.squared_speeds(W)[0]
    expected = np.minimum(np.sqrt(np.maximum(w, 0.0)), 2500.0)
    np.testing.assert_allclose(mix.allocate(W, "naive")[0], expected, rtol=1e-14)


def test_bad_strategy_and_shapes():
    mix = Mixer(load("crazyflie21"))
    with pytest.raises(ModelError, match="strategy: expected one of"):
        mix.allocate(np.zeros((1, 4)), "clip")
    with pytest.raises(ModelError, match=r"wrench: expected shape \(N, 4\)"):
        mix.allocate(np.zeros((2, 3)))


# ------------------------------------------------------------------ spherical UAV (allocation, eq. (46))
def test_flap_allocation_jacobian_determinant_seed_002e():
    v = load("spherical_uav")
    mix = Mixer(v)
    rng = np.random.default_rng(1)
    n = 50
    uR = np.column_stack(
        [
            rng.uniform(0.6818, 7.6542, n),
            rng.uniform(-0.03, 0.03, n),
            rng.uniform(-np.pi / 4, np.pi / 4, (n, 2)),
        ]
    )
    J = mix.jacobian(uR)
    F, a1, a2, d = uR[:, 0], uR[:, 2], uR[:, 3], v.flaps.d_V
    det = -(F**2) * d**2 * np.cos(a1) * np.cos(a2) / (1 - np.sin(a1) ** 2 * np.sin(a2) ** 2) ** 1.5
    np.testing.assert_allclose(np.abs(np.linalg.det(J)), np.abs(det), rtol=1e-9)
    # the complex-step Jacobian agrees with central differences
    h = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (mix._f(uR + e) - mix._f(uR - e)) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, rtol=1e-6, atol=1e-9)


def test_flap_allocation_newton_step_converges():
    v = load("spherical_uav")
    mix = Mixer(v)
    target = np.array([[v.weight * 0.95, 0.01, -0.012, 0.004]])
    u = mix.allocate(target)  # from hover
    errs = [np.abs(mix.wrench(u) - target).max()]
    for _ in range(3):
        u = mix.allocate(target, previous=u)
        errs.append(np.abs(mix.wrench(u) - target).max())
    # quadratic convergence: each error below (a constant times) the square of the previous
    for e0, e1 in zip(errs[:2], errs[1:3]):
        assert e1 < e0**2
    assert errs[-1] < 1e-12
    # the result respects the ranges, and the Newton step is exact for the linear yaw channel
    assert np.all(np.abs(u[0, 2:]) <= np.pi / 4)
    assert mix.allocate(target)[0, 2:].shape == (2,)


def test_flap_allocation_clips_to_table1_ranges():
    v = load("spherical_uav")
    mix = Mixer(v)
    u = mix.allocate([[20.0, 0.5, 0.5, 0.1]])
    assert np.all(u[0, :2] <= 1000.0 + 1e-9) and np.all(u[0, :2] >= v.rotors[0].omega_min - 1e-9)
    assert np.all(np.abs(u[0, 2:]) <= np.pi / 4 + 1e-15)
