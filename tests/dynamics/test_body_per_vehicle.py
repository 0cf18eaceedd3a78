"""Per-vehicle mass and k_r in one batch equal each vehicle flown alone with its own values."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.dynamics import Env, Model
from workbench.errors import ModelError
from workbench.vehicles import load


def _batch(model, n, seed):
    rng = np.random.default_rng(seed)
    x = model.hover_state(n)
    x[:, 3:6] = rng.normal(0.0, 1.0, (n, 3))
    x[:, 6:10] += rng.normal(0.0, 0.05, (n, 4))
    x[:, 6:10] /= np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    x[:, 10:13] = rng.normal(0.0, 1.0, (n, 3))
    u = model.hover_input(n) * rng.uniform(0.8, 1.2, (n, model.nu))
    return x, u, rng


@pytest.mark.parametrize(
    "preset, flags",
    [
        ("bebop2", {}),
        ("bebop2", {"instant_motors": True}),
        ("crazyflie21", {"saturate": False, "rotor_gyro": False}),
    ],
)
def test_a_batch_of_own_masses_and_drags_equals_each_vehicle_alone(preset, flags):
    model = Model(load(preset))
    n = 40  # more than one lane chunk, the last one partial
    x, u, rng = _batch(model, n, 1)
    m0 = model.vehicle.mass
    k0 = float(model.vehicle.k_r[0])
    mass = rng.uniform(0.8, 1.3, n) * m0
    k_r = rng.uniform(0.0, 2.0, n) * max(k0, 1e-4)
    mass[3] = np.nan  # the model's own
    env = model.env(n, **flags)
    env.set_body(mass=mass, k_r=k_r)
    xdot = model.rhs(0.0, x, u, env)
    x1 = model.step(x, u, 1e-3, env, nsteps=25)
    for i in range(n):
        over = {"k_r": float(k_r[i])}
        if np.isfinite(mass[i]):
            over["mass"] = float(mass[i])
        alone = Model(load(preset, **over))
        e1 = alone.env(1, **flags)
        assert np.array_equal(alone.rhs(0.0, x[i : i + 1], u[i : i + 1], e1), xdot[i : i + 1])
        assert np.array_equal(
            alone.step(x[i : i + 1], u[i : i + 1], 1e-3, e1, nsteps=25), x1[i : i + 1]
        )


def test_the_draws_matter_and_nominal_values_change_nothing():
    model = Model(load("bebop2"))
    x, u, _ = _batch(model, 8, 2)
    plain = model.step(x, u, 1e-3, model.env(8), nsteps=10)
    env = model.env(8)
    env.set_body(mass=np.full(8, model.vehicle.mass), k_r=model.vehicle.k_r[None, :].repeat(8, 0))
    assert env.flags & 32
    assert np.array_equal(model.step(x, u, 1e-3, env, nsteps=10), plain)
    env.set_body(mass=np.full(8, 2.0 * model.vehicle.mass))
    heavy = model.step(x, u, 1e-3, env, nsteps=10)
    # half the specific force: the vertical acceleration sits between thrust/m and thrust/2m
    assert not np.allclose(heavy[:, 5], plain[:, 5])
    env.clear()
    assert not env.flags & 32 and np.isnan(env.mass).all()
    assert np.array_equal(model.step(x, u, 1e-3, env, nsteps=10), plain)


def test_set_body_checks_its_input_and_copies_travel():
    env = Env(3, 4)
    with pytest.raises(ModelError, match="Env.mass"):
        env.set_body(mass=[1.0, -1.0, 1.0])
    with pytest.raises(ModelError, match="Env.k_r"):
        env.set_body(k_r=[0.0, np.inf, 0.0])
    with pytest.raises(ModelError, match="shape"):
        env.set_body(mass=[1.0, 2.0])
    env.set_body(mass=0.5, k_r=[[1e-3, 2e-3, 3e-3]] * 3)
    assert env.mass.tolist() == [0.5] * 3 and env.k_r[2].tolist() == [1e-3, 2e-3, 3e-3]
    with pytest.raises(ValueError):
        env.mass[0] = 1.0  # read-only: set_body is the one way in
    c = env.copy()
    assert c.flags == env.flags and np.array_equal(c.k_r, env.k_r)
