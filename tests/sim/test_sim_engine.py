"""Engine behaviour: multirate scheduling, ZOH, delay, divergence, batches."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from workbench.dynamics import Model
from workbench.errors import ModelError, SpecError
from workbench.sim import Bounds, Fidelity, Outcome, simulate, vehicle_seed

from .conftest import OpenLoop

W_HOVER = math.sqrt(0.030 * 9.81 / (4 * 2.3e-8))  # Crazyflie hover speed, rad/s


def counting(t, n):
    """A different command at every call: hover + 0.001 * (call index)."""
    counting.k += 1
    return np.full((n, 4), W_HOVER + 1e-3 * counting.k)


class RecordingModel:
    """The real model behind the protocol, recording every kernel call."""

    def __init__(self, model):
        self.m = model
        self.vehicle = model.vehicle
        self.nx, self.nu, self.n_rotors, self.n_flaps = (
            model.nx,
            model.nu,
            model.n_rotors,
            model.n_flaps,
        )
        self.rotors = model.rotors
        self.calls = []

    def env(self, n, **flags):
        return self.m.env(n, **flags)

    def hover_state(self, n):
        return self.m.hover_state(n)

    def hover_input(self, n):
        return self.m.hover_input(n)

    def step(self, x, u, dt, env, nsteps=1):
        self.calls.append((nsteps, np.array(u)))
        return self.m.step(x, u, dt, env, nsteps=nsteps)


def test_500hz_controller_called_500_times_per_second_and_held(cf_model):
    counting.k = 0
    ctrl = OpenLoop(counting, rate_hz=500.0)
    fid = Fidelity.realistic(sensor_noise=False)
    r = simulate(cf_model, ctrl, cf_model.hover_state(1), 2.0, fidelity=fid, decimate=1)
    assert len(ctrl.calls) == 1000
    np.testing.assert_allclose(ctrl.calls, np.arange(1000) * 2e-3, atol=1e-12)
    # held: the logged command is constant over each 2 ms period and changes between them
    u = r.u_cmd[0, :2000, 0].reshape(1000, 2)
    assert np.array_equal(u[:, 0], u[:, 1])
    np.testing.assert_allclose(u[:, 0], W_HOVER + 1e-3 * np.arange(1, 1001), rtol=0, atol=1e-9)
    assert r.info["controller_updates"] == 1000


def test_physics_steps_between_samples_in_one_kernel_call(cf_model):
    counting.k = 0
    plant = RecordingModel(cf_model)
    ctrl = OpenLoop(counting, rate_hz=500.0)
    fid = Fidelity.realistic(sensor_noise=False, sensor_rates=False)
    simulate(plant, ctrl, cf_model.hover_state(1), 1.0, fidelity=fid, decimate=10)
    assert len(plant.calls) == 500
    assert all(k == 2 for k, _ in plant.calls)
    # the plant saw exactly the k-th command during the k-th period
    applied = np.array([u[0, 0] for _, u in plant.calls])
    np.testing.assert_allclose(applied, W_HOVER + 1e-3 * np.arange(1, 501), atol=1e-9)


def test_ideal_runs_controller_every_physics_step_through_at_rate(cf_model):
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), W_HOVER), rate_hz=500.0)
    simulate(cf_model, ctrl, cf_model.hover_state(1), 0.5, fidelity="ideal")
    assert ctrl.at_rate_calls == [1000.0]
    assert len(ctrl.copy.calls) == 500
    assert ctrl.calls == []  # the original is not run


def test_one_sample_computation_delay(cf_model):
    counting.k = 0
    ctrl = OpenLoop(counting, rate_hz=250.0)
    fid = Fidelity.realistic(sensor_noise=False, controller_delay=True)
    r = simulate(cf_model, ctrl, cf_model.hover_state(1), 0.1, fidelity=fid, decimate=4)
    applied = r.u[0, :-1, 0]
    np.testing.assert_allclose(applied[0], W_HOVER, atol=1e-9)  # hover before the first result
    np.testing.assert_allclose(applied[1:], W_HOVER + 1e-3 * np.arange(1, 25), atol=1e-9)


def roll_time(v, d):
    """Time at which a constant roll torque 4 L k_f Ω d with rotational drag
    k_r rolls the vehicle through 90°: Ixx ṗ = τ − k_r p, φ(0) = p(0) = 0."""
    L, kf = 0.046, v.rotors[0].k_f
    tau = 4 * L * kf * W_HOVER * d
    kr, Ixx = v.k_r[0], v.inertia[0, 0]
    a = kr / Ixx

    def phi(t):
        return tau / kr * (t - (1 - math.exp(-a * t)) / a)

    return brentq(lambda t: phi(t) - math.pi / 2, 1e-3, 10.0)


def test_unstable_command_diverges_with_time_reason_and_no_nan(cf, cf_model):
    d = 50.0
    ctrl = OpenLoop(lambda t, n: np.tile([W_HOVER, W_HOVER + d, W_HOVER, W_HOVER - d], (n, 1)))
    r = simulate(cf_model, ctrl, cf_model.hover_state(1), 1.0, fidelity="ideal")
    t_star = roll_time(cf, d)
    assert r.outcome == (Outcome.DIVERGED,)
    assert "attitude exceeded 90°" in r.reason[0]
    assert t_star - 1e-9 <= r.t_end[0] <= t_star + 1e-3 + 1e-9
    assert (
        f"at t = {t_star:.2f} s" in r.messages()[0]
        or f"at t = {r.t_end[0]:.2f} s" in r.messages()[0]
    )
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))
    k_end = int(round(r.t_end[0] / 1e-3))
    assert r.valid[0, :k_end].all() and not r.valid[0, k_end:].any()
    # the rest of the history repeats the last valid state
    assert np.array_equal(
        r.x[0, k_end:], np.repeat(r.x[0, k_end - 1][None], r.x.shape[1] - k_end, 0)
    )
    assert r.euler()[0, k_end - 1, 0] < math.pi / 2 + 1e-9


def test_non_finite_command_stops_only_that_vehicle(cf_model):
    def fn(t, n):
        u = np.full((n, 4), W_HOVER)
        if t >= 0.3:
            u[1] = np.nan
        return u

    ctrl = OpenLoop(fn)
    r = simulate(
        cf_model,
        ctrl,
        cf_model.hover_state(3),
        1.0,
        fidelity=Fidelity.realistic(sensor_noise=False),
    )
    assert r.outcome == (Outcome.OK, Outcome.DIVERGED, Outcome.OK)
    assert r.reason[1] == "non-finite state"
    assert r.t_end[1] == pytest.approx(0.301, abs=1e-9)  # first event (log step) after the NaN
    assert np.all(np.isfinite(r.x))
    assert r.valid[[0, 2]].all()
    # the others are untouched: exact hover
    np.testing.assert_allclose(r.x[[0, 2], -1, :3], 0.0, atol=1e-12)
    assert r.to_dict()["outcomes"] == {"ok": 2, "diverged": 1, "left_box": 0}


def test_leaving_the_box(cf, cf_model):
    w = 2200.0
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), w))
    b = Bounds(box_lo=(-1, -1, -1), box_hi=(1, 1, 1))
    r = simulate(cf_model, ctrl, cf_model.hover_state(1), 2.0, fidelity="ideal", bounds=b)
    a = (4 * cf.rotors[0].k_f * w**2 - cf.mass * cf.g) / cf.mass
    t_star = math.sqrt(2 * 1.0 / a)
    assert r.outcome == (Outcome.LEFT_BOX,)
    assert r.reason[0].startswith("position left the box")
    assert t_star <= r.t_end[0] <= t_star + 1e-3 + 1e-9


def test_body_rate_bound(cf, cf_model):
    d = 200.0
    ctrl = OpenLoop(
        lambda t, n: np.tile([W_HOVER + d, W_HOVER - d, W_HOVER + d, W_HOVER - d], (n, 1))
    )
    r = simulate(
        cf_model, ctrl, cf_model.hover_state(1), 3.0, fidelity="ideal", bounds=Bounds(max_rate=10.0)
    )
    km = cf.rotors[0].k_m
    tau = 2 * km * ((W_HOVER + d) ** 2 - (W_HOVER - d) ** 2)
    kr, Izz = cf.k_r[2], cf.inertia[2, 2]
    t_star = -Izz / kr * math.log(1 - 10.0 * kr / tau)  # r(t) = τ/k_r (1 − e^{−k_r t/Izz})
    assert r.outcome == (Outcome.DIVERGED,)
    assert r.reason[0].startswith("body rate exceeded 10 rad/s")
    assert t_star <= r.t_end[0] <= t_star + 1e-3 + 1e-9


def test_batch_of_1000_agrees_vehicle_by_vehicle_with_single_runs(cf, cf_model):
    from workbench.controllers.pd import CascadedPD

    rng = np.random.default_rng(7)
    n = 1000
    x0 = cf_model.hover_state(n)
    x0[:, 0:3] += rng.normal(0, 0.05, (n, 3))
    ref = np.array([0.1, 0.0, 0.2])
    fid = Fidelity.realistic()  # noisy sensors: one noise stream per vehicle
    big = simulate(cf_model, CascadedPD(cf), x0, 0.5, fidelity=fid, ref=ref, seed=11, decimate=5)
    for i in (0, 1, 517, 999):
        one = simulate(
            cf_model,
            CascadedPD(cf),
            x0[i],
            0.5,
            fidelity=fid,
            ref=ref,
            seed=[vehicle_seed(11, i)],
            decimate=5,
        )
        np.testing.assert_allclose(one.x[0], big.x[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(one.u[0], big.u[i], rtol=0, atol=1e-9)
    # and the vehicles do see different noise
    same = simulate(
        cf_model, CascadedPD(cf), np.repeat(x0[:1], 2, 0), 0.5, fidelity=fid, ref=ref, seed=11
    )
    assert not np.allclose(same.x[0], same.x[1])


def test_same_seed_same_result_other_seed_differs(cf, cf_model):
    from workbench.controllers.pd import CascadedPD

    fid = Fidelity.realistic()
    a = simulate(cf, CascadedPD(cf), cf_model.hover_state(2), 0.3, fidelity=fid, seed=3)
    b = simulate(cf, CascadedPD(cf), cf_model.hover_state(2), 0.3, fidelity=fid, seed=3)
    c = simulate(cf, CascadedPD(cf), cf_model.hover_state(2), 0.3, fidelity=fid, seed=4)
    assert np.array_equal(a.x, b.x)
    assert not np.allclose(a.x, c.x)


@pytest.mark.parametrize(
    "kwargs, path",
    [
        (dict(fidelity="mil"), "fidelity"),
        (dict(dt=-1e-3), "dt"),
        (dict(decimate=0), "decimate"),
        (dict(duration=0.0105), "duration"),
        (dict(bounds={"max_tilt": 1}), "bounds"),
    ],
)
def test_bad_arguments_name_themselves(cf_model, kwargs, path):
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), W_HOVER))
    args = dict(duration=0.01)
    args.update(kwargs)
    duration = args.pop("duration")
    with pytest.raises(SpecError) as e:
        simulate(cf_model, ctrl, cf_model.hover_state(1), duration, **args)
    assert e.value.path == path


def test_controller_rate_must_divide_the_physics_rate(cf_model):
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), W_HOVER), rate_hz=300.0)
    with pytest.raises(SpecError, match="300 Hz") as e:
        simulate(cf_model, ctrl, cf_model.hover_state(1), 0.1, fidelity="realistic")
    assert e.value.path == "controller.rate_hz"


def test_wrong_x0_and_wrong_controller_output(cf_model):
    ctrl = OpenLoop(lambda t, n: np.full((n, 3), W_HOVER))
    with pytest.raises(SpecError) as e:
        simulate(cf_model, ctrl, np.zeros(16), 0.1)
    assert e.value.path == "x0"
    with pytest.raises(ModelError, match=r"\(N, nu\) = \(1, 4\)"):
        simulate(cf_model, ctrl, cf_model.hover_state(1), 0.1)


def test_raise_if_stopped_names_the_vehicle(cf_model):
    from workbench.errors import SimulationDiverged

    def fn(t, n):
        u = np.full((n, 4), W_HOVER)
        u[1, 1] += 80.0
        return u

    r = simulate(cf_model, OpenLoop(fn), cf_model.hover_state(2), 1.0, fidelity="ideal")
    with pytest.raises(
        SimulationDiverged, match=r"1 of 2 vehicles stopped: vehicle 1: diverged: attitude"
    ):
        r.raise_if_stopped()
    assert r.vehicle(0).raise_if_stopped().n == 1


def test_callable_reference_is_handed_over_and_logged(cf, cf_model):
    from workbench.controllers.pd import CascadedPD

    def ref(t):
        return np.array([0.1 * t, 0.0, 0.0])

    r = simulate(
        cf, CascadedPD(cf), cf_model.hover_state(1), 3.0, fidelity="realistic", ref=ref, decimate=50
    )
    np.testing.assert_allclose(r.ref[0, :, 0], 0.1 * r.t, atol=1e-12)
    # a ramp through a type-1 loop (PD on position): constant lag K_d v / K_p = 3 * 0.1 / 4 m
    assert r.x[0, -1, 0] == pytest.approx(0.3 - 0.075, abs=0.01)


@pytest.mark.parametrize("name", ["octorotor", "spherical_uav", "bebop2"])
def test_hover_input_holds_hover_for_every_preset(name):
    from workbench.vehicles import load

    m = Model(load(name))
    ctrl = OpenLoop(lambda t, n: m.hover_input(n))
    for fid in ("ideal", "realistic"):
        f = Fidelity.resolve(fid)
        if fid == "realistic":
            f = Fidelity.realistic(asymmetric_geometry=False, sensor_noise=False)
        r = simulate(m, ctrl, m.hover_state(2), 0.5, fidelity=f, decimate=50)
        assert r.ok.all()
        np.testing.assert_allclose(r.x[:, -1, :13], m.hover_state(2)[:, :13], atol=1e-9)


def test_oversized_logs_ask_for_decimation(cf_model):
    ctrl = OpenLoop(lambda t, n: np.full((n, 4), W_HOVER))
    with pytest.raises(SpecError, match="use decimate >=") as e:
        simulate(cf_model, ctrl, cf_model.hover_state(4000), 10.0, fidelity="ideal")
    assert e.value.path == "decimate"


def test_batch_generator_rows_are_each_vehicles_own_stream_across_refills():
    from workbench.sim._engine import _vehicle_seeds
    from workbench.sim._plant import BatchGenerator

    _, seeds = _vehicle_seeds(5, 7)
    g = BatchGenerator(seeds)
    m = BatchGenerator.BLOCK + 40  # past one refill of the block
    first = g.standard_normal((7, 5))
    rows = [first] + [g.standard_normal((7, 5)) for _ in range(m - 1)]
    u = g.random((7, 2))
    assert first.flags.c_contiguous
    for i, s in enumerate(seeds):
        ref = np.random.default_rng(s)
        expect = ref.standard_normal((BatchGenerator.BLOCK * 2, 5))[:m]
        got = np.array([r[i] for r in rows])
        np.testing.assert_array_equal(got, expect)  # bit for bit, the first row still valid
        np.testing.assert_array_equal(u[i], ref.random((BatchGenerator.BLOCK, 2))[0])


def test_batch_generator_leaves_the_callers_seeds_as_they_were():
    # its stream for other draws is the child seeds[0].spawn(1) would give, not counted
    # against seeds[0]: a second generator from the same seeds draws the same numbers
    from workbench.sim._plant import BatchGenerator

    seeds = np.random.SeedSequence(11).spawn(3)
    a = BatchGenerator(seeds).standard_normal(4)  # not (N, ...): the shared stream
    assert seeds[0].n_children_spawned == 0
    b = BatchGenerator(seeds).standard_normal(4)
    np.testing.assert_array_equal(a, b)
    ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(11).spawn(3)[0].spawn(1)[0]))
    np.testing.assert_array_equal(a, ref.standard_normal(4))


def test_child_seed_is_spawns_child_without_counting_it():
    # oracle: numpy's own SeedSequence.spawn, on a fresh copy of the parent
    from workbench.sim import child_seed

    ss = np.random.SeedSequence(5, spawn_key=(3,))
    for k in (0, 2, 7):
        got = child_seed(ss, k)
        ref = np.random.SeedSequence(5, spawn_key=(3,)).spawn(k + 1)[k]
        np.testing.assert_array_equal(got.generate_state(4), ref.generate_state(4))
    assert ss.n_children_spawned == 0
    deep = child_seed(ss, 2, 1)  # a child's child
    ref = np.random.SeedSequence(5, spawn_key=(3,)).spawn(3)[2].spawn(2)[1]
    np.testing.assert_array_equal(deep.generate_state(4), ref.generate_state(4))
    wide = np.random.SeedSequence(5, pool_size=8)
    assert child_seed(wide, 1).pool_size == 8
    # what a batch's vehicle i flies with is its child_seed: vehicle_seed says the same
    np.testing.assert_array_equal(
        vehicle_seed(ss, 4).generate_state(2), child_seed(ss, 4).generate_state(2)
    )


def test_histories_handed_over_read_only_and_user_arrays_copied(cf, cf_model):
    from workbench.controllers.pd import CascadedPD
    from workbench.sim import SimResult

    r = simulate(cf, CascadedPD(cf), cf_model.hover_state(3), 0.05, fidelity="realistic", seed=2)
    for a in (r.x, r.u, r.u_cmd, r.valid):
        assert not a.flags.writeable and a.shape[0] == 3 and a.shape[1] == r.t.size
        with pytest.raises(ValueError):
            a[0, 0] = 0
    # the time-major log seen as (N, T, nx): sample j of vehicle i is the state at t_j
    short = simulate(
        cf, CascadedPD(cf), cf_model.hover_state(3), 0.02, fidelity="realistic", seed=2
    )
    np.testing.assert_array_equal(short.x[:, -1], r.x[:, 20])
    # a view a user passes is copied: changing its base later does not reach the result
    base = np.array(r.x.transpose(1, 0, 2))
    mine = SimResult(
        **{**{f: getattr(r, f) for f in r.__dataclass_fields__}, "x": base.transpose(1, 0, 2)}
    )
    base[:] = 0.0
    np.testing.assert_array_equal(mine.x, r.x)


def test_two_batches_in_threads_fly_as_they_do_one_after_the_other(cf, cf_model):
    from concurrent.futures import ThreadPoolExecutor

    from workbench.controllers.pd import CascadedPD
    from workbench.dynamics.disturbances import DrydenTurbulence

    def fly(first):
        idx = range(first, first + 8)
        return simulate(
            cf,
            CascadedPD(cf),
            cf_model.hover_state(8),
            0.3,
            fidelity="realistic",
            seed=[vehicle_seed(4, i) for i in idx],
            disturbances=[DrydenTurbulence([0.5] * 3, [20.0, 20.0, 5.0], airspeed=3.0)],
            decimate=10,
        ).x

    alone = [fly(0), fly(8)]
    with ThreadPoolExecutor(2) as ex:
        both = list(ex.map(fly, (0, 8)))
    for a, b in zip(alone, both):
        np.testing.assert_array_equal(a, b)
    assert np.abs(alone[0] - alone[1]).max() > 1e-6  # different vehicles, different gusts
