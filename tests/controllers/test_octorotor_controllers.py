"""Attitude PID (16)–(17) and IT2-FNN law (24)/(27) of the octorotor study on the nonlinear
eight-rotor model: closed forms, stabilisation from (−10°, −30°, −25°) with both mixers at both
fidelities, projection invariance with and without the radial clamp, batch independence."""

import numpy as np
import pytest

from workbench.adaptive import it2fnn_lyapunov
from workbench.controllers.octorotor_attitude import (
    AttitudePID,
    IT2FNNAttitude,
    euler_inertia,
    euler_rates,
)
from workbench.dynamics import Model, euler_to_quat, quat_to_euler
from workbench.dynamics.allocation import Mixer
from workbench.errors import SpecError
from workbench.sim import simulate, vehicle_seed
from workbench.vehicles import load

START = np.radians([-10.0, -30.0, -25.0])
NF = dict(k=5.0, Kd=(0.5, 0.5, 0.4), Lam=(6.0, 6.0, 2.5), output_scale=0.02)
PID = dict(kp=(3.24, 3.24, 0.94), kd=(0.54, 0.54, 0.375), ki=(6.5, 6.5, 0.78))


def _x0(v, eul=START, n=1):
    x0 = np.tile(Model(v).hover_state(1)[0], (n, 1))
    x0[:, 6:10] = euler_to_quat(np.atleast_2d(eul))
    return x0


class _Weights:
    """Records ‖w_i‖/M_i after every update (a protocol wrapper)."""

    def __init__(self, c):
        self.c, self.rate_hz, self.ratio = c, c.rate_hz, []

    def reset(self, n):
        self.c.reset(n)

    def update(self, t, y, ref):
        u = self.c.update(t, y, ref)
        self.ratio.append(np.linalg.norm(self.c.W, axis=-1) / self.c.M)
        return u


def test_euler_rates_invert_W_and_inertia_is_WtIW():
    rng = np.random.default_rng(3)
    eul = rng.uniform(-0.6, 0.6, size=(50, 3))
    om = rng.normal(size=(50, 3))
    etad = euler_rates(eul, om)
    # ω = W η̇ with W of (5), an independent closed form
    phi, th = eul[:, 0], eul[:, 1]
    back = np.column_stack(
        [
            etad[:, 0] - np.sin(th) * etad[:, 2],
            np.cos(phi) * etad[:, 1] + np.sin(phi) * np.cos(th) * etad[:, 2],
            -np.sin(phi) * etad[:, 1] + np.cos(phi) * np.cos(th) * etad[:, 2],
        ]
    )
    np.testing.assert_allclose(back, om, atol=1e-12)
    M = euler_inertia(eul, [0.03, 0.03, 0.05])
    # the (2, 2) entry of (22), corrected: Iy c²φ + Iz s²φ
    np.testing.assert_allclose(M[:, 1, 1], 0.03 * np.cos(phi) ** 2 + 0.05 * np.sin(phi) ** 2)
    np.testing.assert_allclose(M[:, 0, 2], -0.03 * np.sin(th))
    # kinetic energy ½ ωᵀIω = ½ η̇ᵀ M₂ η̇
    ke_b = 0.5 * np.einsum("ni,i,ni->n", om, [0.03, 0.03, 0.05], om)
    ke_e = 0.5 * np.einsum("ni,nij,nj->n", etad, M, etad)
    np.testing.assert_allclose(ke_e, ke_b, rtol=1e-12)


@pytest.mark.parametrize("mixer", ["coaxial", "paper_pairs"])
def test_pid_first_sample_is_the_closed_form_and_the_mixer_realises_it(mixer):
    v = load("octorotor", mixer=mixer)
    c = AttitudePID(v, **PID, rate_hz=50.0)
    c.reset(1)
    x = _x0(v, np.radians([2.0, -3.0, 4.0]))
    x[0, 10:13] = [0.1, -0.2, 0.05]
    u = c.update(0.0, x, np.zeros((1, 11)))
    eul = quat_to_euler(x[:, 6:10])
    e = -eul[0]
    edot = -euler_rates(eul, x[:, 10:13])[0]
    tau = np.array(PID["kp"]) * e + np.array(PID["kd"]) * edot  # integral still 0
    np.testing.assert_allclose(c.tau[0], tau, rtol=1e-12)
    w = Mixer(v).wrench(u)[0]
    thrust = v.mass * v.g / (np.cos(eul[0, 0]) * np.cos(eul[0, 1]))
    np.testing.assert_allclose(w, [thrust, *tau], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("mixer", ["coaxial", "paper_pairs"])
@pytest.mark.parametrize("fidelity", ["ideal", "realistic"])
def test_both_controllers_stabilise_the_paper_start(mixer, fidelity):
    v = load("octorotor", mixer=mixer)
    for c in (AttitudePID(v, **PID), IT2FNNAttitude(v, **NF)):
        dt = 2e-3 if fidelity == "ideal" else 1e-3  # the default sensors sample at 1 kHz
        r = simulate(v, c, _x0(v), 4.0, dt=dt, fidelity=fidelity, ref=np.zeros(11), decimate=10)
        assert r.outcome[0].value == "ok"
        eul = quat_to_euler(r.x[0, :, 6:10])
        tail = r.t >= 3.0
        assert np.degrees(np.abs(eul[tail]).max()) < 1.0, type(c).__name__
        assert abs(r.x[0, -1, 2]) < 0.05  # the altitude hold holds


def test_projection_keeps_the_bound_only_with_the_clamp():
    v = load("octorotor")
    ratios = {}
    for clamp in (True, False):
        c = _Weights(IT2FNNAttitude(v, **NF, clamp=clamp))
        r = simulate(
            v, c, _x0(v), 3.0, dt=1e-3, fidelity="realistic", ref=np.zeros(11), decimate=50
        )
        assert r.outcome[0].value == "ok"
        ratios[clamp] = float(np.max(c.ratio))
    assert ratios[True] <= 1.0 + 1e-12
    assert ratios[False] > 1.0 + 1e-3


def test_a_batch_of_100_gives_each_vehicle_its_single_run():
    v = load("octorotor")
    rng = np.random.default_rng(5)
    eul = START + np.column_stack([rng.uniform(-0.17, 0.17, (100, 2)), np.zeros(100)])
    x0 = _x0(v, eul, 100)
    kw = dict(dt=1e-3, fidelity="realistic", ref=np.zeros(11), decimate=50, seed=9)
    big = simulate(v, IT2FNNAttitude(v, **NF), x0, 2.0, **kw)
    for i in (0, 57):
        one = simulate(
            v, IT2FNNAttitude(v, **NF), x0[i : i + 1], 2.0, **{**kw, "seed": [vehicle_seed(9, i)]}
        )
        np.testing.assert_allclose(one.x[0], big.x[i], rtol=1e-12, atol=1e-12)


def test_logged_state_and_lyapunov_agree_with_the_adaptive_room():
    v = load("octorotor")
    c = IT2FNNAttitude(v, **NF)
    c.reset(4)
    rng = np.random.default_rng(8)
    x = _x0(v, rng.uniform(-0.3, 0.3, (4, 3)), 4)
    c.update(0.0, x, None)
    log = c.log()
    assert set(log) >= {"e", "edot", "ebar", "tau", "thrust", "w_phi", "w_theta", "w_psi"}
    assert all(a.shape[0] == 4 and a.ndim == 2 for a in log.values())
    np.testing.assert_allclose(log["ebar"], log["edot"] + np.array(NF["Lam"]) * log["e"])
    # V of (28) from the kind's series equals the adaptive room's it2fnn_lyapunov
    from workbench.pipeline.kinds.octorotor_attitude import lyapunov_series

    W = np.stack([log["w_phi"], log["w_theta"], log["w_psi"]], axis=1)
    series = {k: np.stack([a, a], axis=1) for k, a in log.items()}
    series["w_phi"] = np.stack([log["w_phi"], 0.9 * log["w_phi"]], axis=1)
    V = lyapunov_series(series, [0.03, 0.03, 0.05], NF["k"], NF["Kd"])["V"][:, 0]
    M2 = euler_inertia(-log["e"], [0.03, 0.03, 0.05])
    W_end = W.copy()
    W_end[:, 0] *= 0.9
    ref = np.array(
        [
            it2fnn_lyapunov(log["ebar"][i : i + 1], M2[i], W[i], W_end[i], NF["k"])[0]
            for i in range(4)
        ]
    )
    np.testing.assert_allclose(V, ref, rtol=1e-12)


def test_gains_are_validated():
    v = load("octorotor")
    with pytest.raises(SpecError, match="kp"):
        AttitudePID(v, **{**PID, "kp": (-1.0, 1.0, 1.0)})
    with pytest.raises(SpecError, match="output_scale"):
        IT2FNNAttitude(v, **{**NF, "output_scale": 0.0})
