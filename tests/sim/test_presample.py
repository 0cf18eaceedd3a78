"""``Disturbances.presample``: a block of sample times at once, bit for bit what successive
``Disturbances.apply`` calls write (the oracle is the per-call path itself)."""

import numpy as np
import pytest

from workbench.dynamics.disturbances import (
    ConstantWind,
    DiscreteGust,
    DrydenTurbulence,
    SensorNoise,
    SinusoidalWind,
)
from workbench.errors import SpecError
from workbench.sim import Fidelity, _engine, _plant

DT = 1e-3
KD = 2  # physics steps per disturbance sample
INTERVAL = KD * DT


def _times(i0, m):
    """The engine's sample times from physics step i0 on: t = i * dt, i a multiple of KD."""
    return [i * DT for i in range(i0, i0 + KD * m, KD)]


def _build(cf_model, items, n, seed=7, base=None):
    """Disturbances as the engine builds them: its Env, the per-vehicle child 1 + j seeds."""
    env = _plant.make_env(cf_model, n, Fidelity.realistic())
    if base is not None:
        for k, v in base.items():
            getattr(env, k)[...] = v
    _, per_vehicle = _engine._vehicle_seeds(seed, n)
    seeds = [[_engine.child_seed(s, 1 + j) for s in per_vehicle] for j in range(len(items))]
    return _plant.Disturbances(items, n, seeds, env)


def _written(items):
    return sorted(
        {
            _plant.Disturbances.ENV_TARGETS.index(d.target)
            for d in items
            if d.target != "measurement"
        }
    )


def _applied(dist, times):
    """{field index: (m, n, 3)} of the fields after each apply call."""
    out = {i: [] for i in range(len(dist.fields))}
    for t in times:
        dist.apply(t, INTERVAL)
        for i, f in enumerate(dist.fields):
            out[i].append(f.copy())
    return {i: np.array(v).reshape((len(times),) + dist.fields[i].shape) for i, v in out.items()}


def _check(got, ref, written):
    assert [i for i, _ in got] == written
    for i, V in got:
        assert V.dtype == np.float64 and V.flags.c_contiguous
        assert V.shape == ref[i].shape
        assert np.array_equal(V, ref[i])


def _flagship():
    return [
        ConstantWind([2.0, 0.0, 0.0], target="wind_velocity"),
        DrydenTurbulence([0.5] * 3, [50.0, 50.0, 10.0], airspeed=2.0, heading=0.0),
    ]


def _force_gain():
    return [
        ConstantWind([0.01, -0.02, 0.0]),
        DrydenTurbulence(
            [0.5, 0.4, 0.2],
            [20.0, 20.0, 5.0],
            airspeed=3.0,
            heading=0.7,
            force_gain=[0.02, 0.03, 0.01],
        ),
    ]


def _deterministic():
    # the sine starts and a burst and a ramp gust happen within the sampled times
    return [
        SinusoidalWind(
            [0.01, 0.0, -0.02], frequency=3.0, phase=0.3, offset=[0.0, 0.001, 0.0], t0=0.05
        ),
        DiscreteGust([0.0, 0.02, 0.01], duration=0.1, times=[0.02, 0.3]),
        DiscreteGust(
            [1e-4, 0.0, 2e-4], duration=0.2, times=[0.1], shape="ramp", target="ext_torque"
        ),
    ]


CASES = {
    "constant": lambda: [ConstantWind([0.02, 0.01, -0.005])],
    "flagship": _flagship,
    "force_gain": _force_gain,
    "deterministic": _deterministic,
}


@pytest.mark.parametrize("n", [1, 37])
@pytest.mark.parametrize("case", list(CASES))
def test_presample_equals_successive_apply(cf_model, case, n):
    m = 600  # crosses the BatchGenerator's 512-row block (the reset takes the first row)
    times = _times(0, m)
    ref = _applied(_build(cf_model, CASES[case](), n), times)
    items = CASES[case]()
    dist = _build(cf_model, items, n)
    before = [f.copy() for f in dist.fields]
    got = dist.presample(times, INTERVAL)
    _check(got, ref, _written(items))
    # the Env is not written
    assert all(np.array_equal(f, b) for f, b in zip(dist.fields, before))


def test_presample_adds_to_the_base_fields(cf_model):
    n = 5
    base = {"wind_velocity": np.linspace(-1.0, 1.0, 3 * n).reshape(n, 3), "wind_force": -0.0}
    times = _times(4, 40)

    def items():
        return [*_flagship(), ConstantWind([0.0, 1.0, -0.0])]

    ref = _applied(_build(cf_model, items(), n, base=base), times)
    dist = _build(cf_model, items(), n, base=base)
    _check(dist.presample(times, INTERVAL), ref, [0, 1])


def test_mixed_apply_and_presample_continue_identically(cf_model):
    n = 37
    # sample counts per call: a negative count is that many apply calls, a positive one a
    # presample block; the blocks cross the 512-row block twice and include m = 0
    plan = [-3, 5, -2, 520, 0, -1, 7, 700, -4]
    total = sum(abs(k) for k in plan)
    items = _flagship() + [_deterministic()[0], _force_gain()[1]]
    ref = _applied(_build(cf_model, items, n), _times(0, total))
    dist = _build(cf_model, [*_flagship(), _deterministic()[0], _force_gain()[1]], n)
    written = _written(items)
    j = 0
    for k in plan:
        times = _times(KD * j, abs(k))
        if k < 0:
            got = _applied(dist, times)
            for i in written:
                assert np.array_equal(got[i], ref[i][j : j + abs(k)])
        else:
            got = dist.presample(times, INTERVAL)
            if k == 0:
                assert got == []
            else:
                _check(got, {i: ref[i][j : j + k] for i in written}, written)
        j += abs(k)


def test_no_env_items_and_no_times(cf_model):
    dist = _build(cf_model, [], 3)
    assert dist.presample(_times(0, 10), INTERVAL) == []
    dist = _build(cf_model, [SensorNoise(3, sigma=0.1)], 3)
    assert dist.presample(_times(0, 10), INTERVAL) == []
    # m = 0 draws nothing: the next samples are the first ones
    ref = _applied(_build(cf_model, _flagship(), 3), _times(0, 4))
    dist = _build(cf_model, _flagship(), 3)
    assert dist.presample([], INTERVAL) == []
    _check(dist.presample(_times(0, 4), INTERVAL), ref, [1])


class _Gaussian:
    """A disturbance with reset/sample only (no batched method): a random force drawn from
    its generator at each sample, returned as a bare array for its target."""

    target = "wind_force"

    def reset(self, n, rng):
        self.n, self.rng = n, rng

    def sample(self, t, dt):
        return 0.01 * self.rng.standard_normal((self.n, 3)) + t


class _Torque:
    """The same with a dict for two fields."""

    target = "ext_torque"

    def reset(self, n, rng):
        self.n, self.rng = n, rng

    def sample(self, t, dt):
        v = self.rng.random((self.n, 3))
        return {"ext_torque": 1e-4 * v, "wind_force": -0.01 * v * dt}


def test_a_disturbance_without_a_batched_method_goes_through_sample(cf_model):
    assert not hasattr(_Gaussian(), "values")
    n = 4

    def items():
        return [ConstantWind([0.01, 0.0, 0.0]), _Gaussian(), _Torque(), _force_gain()[1]]

    times = _times(0, 530)
    ref = _applied(_build(cf_model, items(), n), times)
    dist = _build(cf_model, items(), n)
    got = dist.presample(times[:17], INTERVAL) + dist.presample(times[17:], INTERVAL)
    _check(got[:2], {i: ref[i][:17] for i in (0, 2)}, [0, 2])
    _check(got[2:], {i: ref[i][17:] for i in (0, 2)}, [0, 2])


def test_a_subclass_overriding_the_sample_without_values_goes_through_sample(cf_model):
    class Ramp(ConstantWind):
        def value_at(self, t, dt):
            return super().value_at(t, dt) * t

    class Scaled(DrydenTurbulence):
        def sample(self, t, dt):
            return {self.target: 3.0 * self.value(t, dt)}

    def items():
        return [Ramp([0.01, 0.02, 0.0]), Scaled([0.5] * 3, [50.0, 50.0, 10.0], airspeed=2.0)]

    times = _times(0, 300)
    ref = _applied(_build(cf_model, items(), 6), times)
    _check(_build(cf_model, items(), 6).presample(times, INTERVAL), ref, [0, 1])


def test_a_fallback_sample_must_write_the_same_fields(cf_model):
    class Sometimes(_Gaussian):
        def sample(self, t, dt):
            return {"wind_force": np.zeros((self.n, 3))} if t < 0.005 else {}

    dist = _build(cf_model, [Sometimes()], 2)
    with pytest.raises(SpecError, match="same fields"):
        dist.presample(_times(0, 10), INTERVAL)


# ---------------------------------------------------------------------------------------------
# the batched draws and filters underneath


@pytest.mark.parametrize("size", [(6, 5), (6,), (6, 2, 3)])
def test_batch_generator_rows_equal_single_draws(size):
    seeds = np.random.SeedSequence(3).spawn(6)
    one, many = _plant.BatchGenerator(seeds), _plant.BatchGenerator(seeds)
    # 512-row blocks: calls end one row short of a block's end, on it, and cross refills
    for m in (1, 300, 0, 211, 511, 1, 700, 1024, 3):
        ref = np.array([one.standard_normal(size) for _ in range(m)]).reshape((m,) + size)
        got = many.standard_normal_rows(m, size)
        assert got.shape == (m,) + size
        assert np.array_equal(got, ref)


def test_batch_generator_rows_of_another_size_use_the_shared_stream():
    # (built from fresh SeedSequences: the shared stream is spawned from vehicle 0's)
    one = _plant.BatchGenerator(np.random.SeedSequence(4).spawn(3))
    many = _plant.BatchGenerator(np.random.SeedSequence(4).spawn(3))
    ref = np.array([one.standard_normal((2, 5)) for _ in range(9)])
    assert np.array_equal(many.standard_normal_rows(9, (2, 5)), ref)


def _dryden():
    return DrydenTurbulence([0.6, 0.5, 0.3], [30.0, 30.0, 8.0], airspeed=4.0, heading=-1.1)


@pytest.mark.parametrize("rng", ["generator", "per_vehicle"])
def test_dryden_values_equal_successive_value_calls(rng):
    n = 9

    def make():
        if rng == "generator":
            return np.random.default_rng(11)
        return [np.random.default_rng(s) for s in np.random.SeedSequence(11).spawn(n)]

    one, many = _dryden(), _dryden()
    one.reset(n, make())
    many.reset(n, make())
    t = 0.0
    # the reset takes one row of _Normals' 256-row blocks: calls end on a block's end, one row
    # short of it, and cross refills
    for m in (200, 0, 55, 255, 1, 300, 1):
        times = [t + j * INTERVAL for j in range(m)]
        ref = np.array([one.value(s, INTERVAL) for s in times]).reshape(m, n, 3)
        assert np.array_equal(many.values(times, INTERVAL), ref)
        assert np.array_equal(many.x, one.x)
        t += m * INTERVAL


def test_deterministic_values_equal_value_calls():
    n = 3
    times = [j * 0.0137 for j in range(60)]
    for d in _deterministic() + [ConstantWind(np.arange(3 * n).reshape(n, 3) * 0.1)]:
        d.reset(n)
        ref = np.array([d.sample(t, INTERVAL)[d.target] for t in times])
        assert np.array_equal(d.values(times, INTERVAL), ref)
