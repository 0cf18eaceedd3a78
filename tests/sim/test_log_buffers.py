"""History buffers reused between simulate calls: never while a result holds them, and
the same numbers as fresh memory."""

import gc
import math
import threading

import numpy as np
import pytest

import workbench.sim._engine as E
from workbench.controllers.pd import CascadedPD
from workbench.sim import Fidelity, simulate

from .conftest import OpenLoop

W_HOVER = math.sqrt(0.030 * 9.81 / (4 * 2.3e-8))  # Crazyflie hover speed, rad/s
FIELDS = ("x", "u", "u_cmd", "valid", "t_end", "ref")


@pytest.fixture(autouse=True)
def empty_pool():
    E.release_history_buffers()
    yield
    E.release_history_buffers()


def fly(cf, cf_model, n=50, seed=0, duration=0.2, **kw):
    """N Crazyflies under the cascaded PD from scattered starts to a moving target."""
    x0 = cf_model.hover_state(n)
    x0[:, :3] += np.random.default_rng(seed).normal(scale=0.2, size=(n, 3))
    ref = lambda t: np.array([0.3 * t, 0.0, 0.1, 0.0])  # noqa: E731
    return simulate(
        cf, CascadedPD(cf), x0, duration, fidelity="realistic", seed=seed, ref=ref, **kw
    )


def tumble(cf_model, n=6, duration=0.2, decimate=3):
    """Every other vehicle rolls over (a frozen history after it stops); the log step does
    not divide the flight (the last sample is before the end)."""
    d = np.where(np.arange(n) % 2 == 1, 400.0, 0.0)[:, None] * np.array([0, 1, 0, -1])

    def fn(t, m):
        return W_HOVER + d[:m]

    fid = Fidelity.realistic(sensor_noise=False)
    return simulate(
        cf_model, OpenLoop(fn), cf_model.hover_state(n), duration, fidelity=fid, decimate=decimate
    )


def snapshot(r):
    return {f: None if getattr(r, f) is None else np.array(getattr(r, f)) for f in FIELDS}


def assert_same(r, snap):
    for f in FIELDS:
        if snap[f] is None:
            assert getattr(r, f) is None, f
        else:
            np.testing.assert_array_equal(getattr(r, f), snap[f], err_msg=f)


def histories(r):
    return (r.x, r.u, r.u_cmd)


def in_pool(buf):
    return any(b is buf for b in E._pool_entries())


def test_views_keep_the_buffer_and_the_refcount_sees_them(cf, cf_model):
    r = fly(cf, cf_model)
    (buf,) = E._pool_entries()
    assert all(a.base is buf for a in histories(r))
    del buf
    free = E._FREE_REFS
    assert E._refs_at(E._pool_entries(), 0) > free
    view = r.u_cmd[3, ::2].T  # a view of a view: numpy keeps the owner as its base
    del r
    gc.collect()
    assert E._refs_at(E._pool_entries(), 0) > free
    del view
    assert E._refs_at(E._pool_entries(), 0) == free


def test_a_held_result_is_never_overwritten(cf, cf_model):
    r1 = fly(cf, cf_model, seed=1)
    before = snapshot(r1)
    r2 = fly(cf, cf_model, seed=2)
    assert_same(r1, before)
    assert np.abs(r2.x - r1.x).max() > 1e-3  # the second flight did write other numbers
    for a in histories(r1):
        for b in histories(r2):
            assert not np.shares_memory(a, b)
    assert len(E._pool_entries()) == 2


def test_a_held_view_alone_keeps_its_buffer(cf, cf_model):
    r1 = fly(cf, cf_model, seed=1)
    last = r1.x[:, -1]
    copy = np.array(last)
    del r1
    gc.collect()
    r2 = fly(cf, cf_model, seed=2)
    np.testing.assert_array_equal(last, copy)
    assert not np.shares_memory(last, r2.x)
    assert last.base is not r2.x.base


@pytest.mark.parametrize("flight", ["pd", "tumble"])
def test_a_dropped_result_lends_its_buffer_and_the_numbers_are_a_fresh_runs(cf, cf_model, flight):
    def run(seed):
        return fly(cf, cf_model, seed=seed) if flight == "pd" else tumble(cf_model)

    fresh = snapshot(run(3))  # the pool was empty: fresh memory
    E.release_history_buffers()
    r1 = run(4)
    (buf,) = E._pool_entries()
    addr = buf.__array_interface__["data"][0]
    del r1, buf
    gc.collect()
    E._pool_entries()[0].fill(np.nan)  # whatever the engine leaves unwritten stays NaN
    r2 = run(3)
    (buf,) = E._pool_entries()
    assert r2.x.base is buf and buf.__array_interface__["data"][0] == addr
    assert_same(r2, fresh)
    if flight == "tumble":
        assert not r2.valid.all() and r2.valid.any(axis=1).all()
        assert r2.t[-1] < 0.2


def test_threads_flying_at_once_never_share_a_buffer(cf, cf_model):
    alone = [snapshot(fly(cf, cf_model, seed=s)) for s in (5, 6)]
    E.release_history_buffers()
    barrier = threading.Barrier(2)
    out = {}

    def worker(seed):
        barrier.wait()
        held = fly(cf, cf_model, seed=seed)  # handed to the main thread: stays referenced
        dropped = fly(cf, cf_model, seed=seed + 10)
        del dropped
        barrier.wait()
        again = fly(cf, cf_model, seed=seed)  # reuses the dropped flight's buffer
        out[seed] = (held, again, [id(b) for b in E._pool_entries()], again.x.base)

    threads = [threading.Thread(target=worker, args=(s,)) for s in (5, 6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert set(out) == {5, 6}
    assert E._pool_entries() == []  # this thread's pool is its own
    results = [r for s in (5, 6) for r in out[s][:2]]
    for i, a in enumerate(results):
        for b in results[i + 1 :]:
            for ha in histories(a):
                for hb in histories(b):
                    assert not np.shares_memory(ha, hb)
    assert not set(out[5][2]) & set(out[6][2])
    for s, snap in zip((5, 6), alone):
        held, again, ids, base = out[s]
        assert len(ids) == 2 and id(base) in ids  # reused, not a third buffer
        assert_same(held, snap)
        assert_same(again, snap)


def test_at_most_two_per_size_least_recently_used_dropped(cf, cf_model):
    def pool_ids():
        return [id(b) for b in E._pool_entries()]

    # buffers named by id (a reference held here would keep them from being reused);
    # each stays alive in the pool or with a result, so its id stays its own
    r1 = fly(cf, cf_model, seed=1)
    r2 = fly(cf, cf_model, seed=2)
    a, b = id(r1.x.base), id(r2.x.base)
    assert a != b and pool_ids() == [a, b]
    del r1
    gc.collect()
    r3 = fly(cf, cf_model, seed=3)
    assert id(r3.x.base) == a and pool_ids() == [b, a]  # a is now the more recently used
    snap = snapshot(r2)
    r4 = fly(cf, cf_model, seed=4)  # all held: a new one, b goes
    c = id(r4.x.base)
    assert c not in (a, b) and pool_ids() == [a, c]
    assert_same(r2, snap)  # a dropped buffer lives on with its result
    del r2, r3
    gc.collect()
    assert id(fly(cf, cf_model, seed=5).x.base) == a  # b is no longer offered


def test_the_byte_cap_drops_the_oldest_and_keeps_no_oversized_buffer(cf, cf_model, monkeypatch):
    r = fly(cf, cf_model, n=50)
    big = r.x.base.nbytes
    del r
    gc.collect()
    monkeypatch.setattr(E, "_POOL_BYTES", big + 1)
    r = fly(cf, cf_model, n=40)  # the 50-vehicle buffer is free but of another size
    (buf,) = E._pool_entries()
    assert buf is r.x.base and buf.nbytes < big
    del buf, r
    monkeypatch.setattr(E, "_POOL_BYTES", big - 1)
    r = fly(cf, cf_model, n=50)
    assert r.x.base.nbytes == big and not in_pool(r.x.base)
    assert len(E._pool_entries()) == 1  # the 40-vehicle buffer stays
    E.release_history_buffers()
    assert E._pool_entries() == []
