"""Sensor noise: the counter-based per-vehicle normals (Philox4x64-10 and the ziggurat)."""

import numpy as np
import pytest
from scipy import stats

from workbench.sim._noise import NoiseStream, keys_from_seeds, normal_rows, philox_blocks


def _keys(n, seed=5):
    return keys_from_seeds(np.random.SeedSequence(seed).spawn(n))


def test_philox_blocks_are_numpys_philox():
    # numpy's Philox bit generator increments its counter before each block of four words
    keys = _keys(7)
    out = np.empty((7, 4), dtype=np.uint64)
    for i, key in enumerate(keys):
        raw = np.random.Philox(key=key).random_raw(12)
        for c in (1, 2, 3):
            philox_blocks(keys, c, out)
            np.testing.assert_array_equal(out[i], raw[4 * (c - 1) : 4 * c])
    # a counter past 2^32 and the all-ones key
    key = np.array([[2**64 - 1, 2**64 - 1]], dtype=np.uint64)
    bg = np.random.Philox(key=key[0], counter=[2**40, 0, 0, 0])
    philox_blocks(key, 2**40 + 1, out[:1])
    np.testing.assert_array_equal(out[0], bg.random_raw(4))


def test_rows_are_numpys_normals_from_the_same_philox_stream():
    # the ziggurat's tables are rebuilt from (r, v), not copied: agreement to 1e-9 relative,
    # and every accept/reject decision the same (rows with a wedge or tail draw included)
    keys = _keys(12, seed=3)
    out = np.empty((12, 2000, 3))
    normal_rows(keys, 40, out)
    for i, key in enumerate(keys):
        ref = np.stack(
            [
                np.random.Generator(
                    np.random.Philox(key=key, counter=[0, 40 + j, 0, 0])
                ).standard_normal(3)
                for j in range(2000)
            ]
        )
        np.testing.assert_allclose(out[i], ref, rtol=1e-9, atol=0)


def test_normals_are_standard_white_and_independent_across_vehicles():
    n, rows = 400, 2500
    out = np.empty((n, rows, 3))
    normal_rows(_keys(n), 0, out)
    z = out.ravel()
    m = z.size  # 3 million
    assert abs(z.mean()) < 5 / np.sqrt(m)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0 / m)
    # tails: P(|z| > 3) = 0.0027 (binomial, 5 sigma)
    p3 = 2 * stats.norm.sf(3.0)
    assert abs(np.mean(np.abs(z) > 3.0) - p3) < 5 * np.sqrt(p3 / m)
    assert stats.kstest(z[:200000], "norm").pvalue > 1e-4
    # white in time (lag 1 and 2 of each channel), uncorrelated across channels and vehicles
    for lag in (1, 2):
        r = np.mean(out[:, lag:, :] * out[:, :-lag, :])
        assert abs(r) < 5 / np.sqrt(n * (rows - lag) * 3)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        assert abs(np.mean(out[:, :, a] * out[:, :, b])) < 5 / np.sqrt(n * rows)
    adjacent = np.mean(out[1:] * out[:-1])  # vehicle i against vehicle i + 1
    assert abs(adjacent) < 5 / np.sqrt((n - 1) * rows * 3)


def test_rows_do_not_depend_on_the_batch_or_the_block_size():
    keys = _keys(50)
    big = NoiseStream(keys, 3)
    small = NoiseStream(keys[17:20], 3, max_floats=7 * 3 * 3)  # blocks of 7 rows
    assert small.block == 7
    takes = [1, 3, 2, 4, 1, 1, 3, 2, 4, 4, 1, 2] * 10
    for m in takes:
        a, b = big.take(m), small.take(m)
        for ra, rb in zip(a, b):
            np.testing.assert_array_equal(ra[17:20], rb)
    # the views of one take stay valid together across a refill
    s = NoiseStream(keys[:2], 3, max_floats=4 * 2 * 3)
    s.take(3)
    r = [x.copy() for x in s.take(3)]  # needs a refill: starts at row 3
    ref = np.empty((2, 6, 3))
    normal_rows(keys[:2], 0, ref)
    np.testing.assert_array_equal(np.stack(r, 1), ref[:, 3:6])


def test_memory_is_flat_in_the_number_of_vehicles():
    for n in (1, 1000, 100000):
        s = NoiseStream(_keys(n) if n < 2000 else np.zeros((n, 2), np.uint64), 3)
        assert s.buf.nbytes <= max(8 * (1 << 18), 8 * 3 * n)
        assert s.block >= 1


@pytest.mark.parametrize("seed", [0, 11])
def test_simulated_measurement_noise_has_the_sensor_statistics(seed):
    """A vehicle held at its hover state (the controller commands the hover speeds and the
    plant is integrated; the noise is read off the measurement the controller gets)."""
    from workbench.dynamics import Model
    from workbench.sim import Fidelity, Sensors, simulate
    from workbench.vehicles import load

    cf = load("crazyflie21")
    model = Model(cf)
    n = 200

    class Probe:
        rate_hz = 100.0

        def reset(self, n):
            self.y = []

        def update(self, t, y, ref):
            self.y.append(y[:, 10:13].copy())  # body rates: additive noise
            return model.hover_input(y.shape[0])

    sensors = Sensors(rate_std=0.5)
    p = Probe()
    fid = Fidelity.realistic(controller_delay=False, saturation=False)
    res = simulate(model, p, model.hover_state(n), 1.0, fidelity=fid, sensors=sensors, seed=seed)
    assert res.ok.all()
    e = np.stack(p.y, 1) / 0.5  # (n, 100, 3), the true rates are 0 at the hover
    assert abs(e.mean()) < 5 / np.sqrt(e.size)
    assert abs(e.var() - 1.0) < 5 * np.sqrt(2.0 / e.size)
    assert abs(np.mean(e[:, 1:] * e[:, :-1])) < 5 / np.sqrt(e[:, 1:].size)
    again = Probe()
    simulate(model, again, model.hover_state(n), 1.0, fidelity=fid, sensors=sensors, seed=seed)
    np.testing.assert_array_equal(np.stack(again.y, 1), np.stack(p.y, 1))
