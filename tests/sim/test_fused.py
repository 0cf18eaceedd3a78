"""Runs of events in one compiled call (``workbench.sim._fused``) against the per-event
Python loop (``WORKBENCH_SIM_FUSED=0``): every history, outcome and controller state the
same bits, at both fidelities, with wind, turbulence, sensor noise, faults in the middle of
the flight and vehicles leaving their bounds inside a compiled run."""

import control as ct
import numpy as np
import pytest

from workbench.controllers.rotor_failure import AltitudeGains, RotorFailureController
from workbench.dynamics import euler_to_quat
from workbench.dynamics.disturbances import ConstantWind, DrydenTurbulence, SensorNoise
from workbench.dynamics.faults import InertiaChange, RotorEffectiveness, RotorLoss
from workbench.linearize import rotor_failure_model
from workbench.sim import Bounds, Fidelity, simulate
from workbench.sim._kernels import add_measurement
from workbench.sim._noise import NoiseStream, keys_from_seeds
from workbench.vehicles import load


@pytest.fixture(scope="module")
def rf():
    return rotor_failure_model("bebop2", 1)


def _lqg(rf):
    """An LQG K on the scaled (A_r, B_r) (as tests/controllers/test_rotor_failure.py)."""
    Gs = rf.scaled()
    A, B, C = Gs.A, Gs.B, Gs.C
    F, _, _ = ct.lqr(A, B, np.diag([100.0, 100.0, 1.0, 1.0, 1.0]), np.diag([1000.0, 1.0, 1.0]))
    L, _, _ = ct.lqe(A, np.eye(5), C, 100 * np.eye(5), 1e-2 * np.eye(3))
    return ct.ss(A - B @ F - L @ C, -L, -F, 0)


@pytest.fixture(scope="module")
def K(rf):
    return _lqg(rf)


def _x0(rf, n, spread=1.0, seed=0):
    rng = np.random.default_rng(seed)
    x0 = np.tile(rf.trim.state, (n, 1))
    x0[:, 2] = 1.0
    for i in range(n):
        phi, th = spread * rng.uniform(-0.1, 0.1, 2)
        x0[i, 6:10] = euler_to_quat([phi, th, 0.0])
        x0[i, 10:12] = spread * rng.uniform(-1.0, 1.0, 2)
        x0[i, 12] = rf.r_bar + spread * rng.uniform(-3.0, 3.0)
    return x0


def _fly(monkeypatch, fused, rf, K, fidelity, *, n=7, duration=0.6, spread=1.0, **kw):
    monkeypatch.setenv("WORKBENCH_SIM_FUSED", "1" if fused else "0")
    c = RotorFailureController(
        rf,
        K,
        rate_hz=500.0,
        z_ref=1.0,
        altitude=AltitudeGains(kp=4.0, kd=3.0, ki=0.5),
        force_rate_max=200.0,
    )
    kw.setdefault("faults", [RotorLoss(0.0, rotor=1)])
    kw.setdefault(
        "disturbances",
        [
            ConstantWind([2.0, 0.0, 0.0], target="wind_velocity"),
            DrydenTurbulence([0.5] * 3, [50.0, 50.0, 10.0], airspeed=2.0),
        ],
    )
    res = simulate(
        load("bebop2"),
        c,
        _x0(rf, n, spread),
        duration,
        dt=1e-3,
        fidelity=fidelity,
        seed=5,
        decimate=kw.pop("decimate", 3),
        **kw,
    )
    return res, c


def _same(a, b):
    for name in ("x", "u", "u_cmd", "valid", "t_end"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert [o.value for o in a.outcome] == [o.value for o in b.outcome]
    assert a.reason == b.reason
    assert a.info["controller_updates"] == b.info["controller_updates"]
    if a.ref is None:
        assert b.ref is None
    else:
        assert np.array_equal(a.ref, b.ref)


FIDELITIES = [
    "ideal",
    "realistic",
    Fidelity.realistic(clipping="compensate", controller_delay=True),
    Fidelity.realistic(saturation=False, sensor_noise=False),
]


@pytest.mark.parametrize("fidelity", FIDELITIES, ids=["ideal", "realistic", "compensate", "plain"])
def test_compiled_runs_give_the_same_bits(monkeypatch, rf, K, fidelity):
    faults = [
        RotorLoss(0.0, rotor=1),
        RotorEffectiveness(0.2005, rotor=2, factor=0.9),  # between two samples
        InertiaChange(0.4, factor=1.05),
    ]
    ref = np.array([0.01, -0.01, 0.2, 1.1])
    slow, _ = _fly(monkeypatch, False, rf, K, fidelity, faults=faults, ref=ref)
    fast, _ = _fly(monkeypatch, True, rf, K, fidelity, faults=faults, ref=ref)
    _same(slow, fast)
    assert slow.info["compiled_events"] == 0
    # all but the first controller sample's events and the three faults' ran compiled
    assert 0.9 * fast.info["events"] < fast.info["compiled_events"] < fast.info["events"]


def test_vehicles_leaving_their_bounds_inside_a_run(monkeypatch, rf, K):
    """Wide initial attitudes and a tight tilt bound: vehicles leave at different events in
    the middle of compiled runs; their outcomes, end times and frozen histories agree."""
    kw = dict(bounds=Bounds(max_tilt=0.16), ref=np.array([0.0, 0.0, 0.0, 1.0]))
    slow, _ = _fly(monkeypatch, False, rf, K, "realistic", n=12, spread=1.6, **kw)
    fast, _ = _fly(monkeypatch, True, rf, K, "realistic", n=12, spread=1.6, **kw)
    _same(slow, fast)
    gone = [i for i, o in enumerate(fast.outcome) if o.value != "ok"]
    assert 2 <= len(gone) < 12, fast.outcome
    assert len({float(fast.t_end[i]) for i in gone}) >= 2  # at different events
    assert fast.info["compiled_events"] > 0.9 * fast.info["events"]


def test_the_controller_state_after_the_flight_is_the_same(monkeypatch, rf, K):
    fid = Fidelity.realistic()
    out = []
    for fused in (False, True):
        monkeypatch.setenv("WORKBENCH_SIM_FUSED", "1" if fused else "0")
        c = RotorFailureController(rf, K, rate_hz=500.0, z_ref=1.0, force_rate_max=200.0)
        simulate(load("bebop2"), c, _x0(rf, 4), 0.3, fidelity=fid, faults=[RotorLoss(0.0, 1)])
        out.append((c._xk.copy(), c._zint.copy(), c._F_prev.copy()))
    for a, b in zip(*out):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("fidelity", ["ideal", "realistic"])
def test_measurement_disturbances_in_compiled_runs(monkeypatch, rf, K, fidelity):
    """Attitude noise on the quaternion's vector part (renormalised) and rate noise, held at
    their bandwidth, as the campaigns draw them: the same bits."""
    kw = dict(
        disturbances=[
            ConstantWind([1.0, 0.5, 0.0], target="wind_velocity"),
            SensorNoise(3, sigma=0.004, bandwidth=25.0, first=7),
            SensorNoise(3, sigma=0.02, bandwidth=25.0, first=10),
            SensorNoise(1, sigma=0.01, first=2),  # white, one component: another width
        ],
        ref=np.array([0.0, 0.0, 0.0, 1.0]),
    )
    slow, _ = _fly(monkeypatch, False, rf, K, fidelity, **kw)
    fast, _ = _fly(monkeypatch, True, rf, K, fidelity, **kw)
    _same(slow, fast)
    assert fast.info["compiled_events"] > 0.9 * fast.info["events"]


@pytest.mark.parametrize("case", ["callable ref", "switched off"])
def test_events_run_in_python_when_they_need_it(monkeypatch, rf, K, case):
    kw = {}
    fused = True
    if case == "callable ref":
        kw["ref"] = lambda t: np.array([0.0, 0.0, 0.0, 1.0 + 0.1 * t])
    else:
        fused = False
    res, _ = _fly(monkeypatch, fused, rf, K, "realistic", duration=0.1, **kw)
    assert res.info["compiled_events"] == 0
    assert all(o.value == "ok" for o in res.outcome)


def test_compiled_update_exists_after_the_first_update_only(rf, K):
    c = RotorFailureController(rf, K, rate_hz=500.0, z_ref=1.0)
    c.reset(2)
    assert c.compiled_update(None) is None  # no altitude set point and force memory yet
    x = np.tile(rf.trim.state, (2, 1))
    c.update(0.0, x, None)
    cu = c.compiled_update(None)
    assert cu.kernel == "rotor_failure" and cu.const is c._kargs
    assert cu.state[2] is c._xk and cu.state[4] is c._F_prev  # updated in place
    c.reset(2)
    assert c.compiled_update(None) is None
    c._compiled = False  # the NumPy reference path has no kernel
    c.update(0.0, x, None)
    assert c.compiled_update(None) is None


def test_noise_blocks_are_the_rows_taken_one_at_a_time():
    seeds = np.random.SeedSequence(3).spawn(5)
    one, blocks = (
        NoiseStream(keys_from_seeds(seeds), 3, 600),
        NoiseStream(keys_from_seeds(seeds), 3, 600),
    )  # 40 rows a refill
    rows = [r.copy() for _ in range(100) for r in one.take(1)]
    got = []
    for m in (7, 33, 1, 40, 19):  # across refills, one as large as the buffer
        got += [r.copy() for r in blocks.take_block(m)]
    assert np.array_equal(np.array(rows), np.array(got))


@pytest.mark.parametrize("first, width", [(0, 3), (5, 3), (7, 3), (9, 1), (10, 3), (14, 3)])
def test_add_measurement_is_the_numpy_arithmetic(first, width):
    """The kernel both paths add measurement disturbances with equals numpy's
    ``y[:, a:b] += v`` and, where it reaches the quaternion, ``/= np.linalg.norm(...)``."""
    rng = np.random.default_rng(first)
    y = rng.normal(size=(500, 17))
    v = rng.normal(size=(500, width))
    want = y.copy()
    want[:, first : first + width] += v
    if first < 10 and first + width > 6:
        want[:, 6:10] /= np.linalg.norm(want[:, 6:10], axis=1, keepdims=True)
    add_measurement(y, v, first)
    assert np.array_equal(y, want)


@pytest.mark.parametrize("bandwidth", [None, 25.0, 260.0])
def test_sensor_noise_values_are_the_samples_one_by_one(bandwidth):
    """``SensorNoise.values`` over blocks of times (crossing its hold intervals and the
    normals' refills) equals ``sample`` at each time, and leaves the stream where the calls
    would: the next block continues identically."""
    from workbench.sim._plant import BatchGenerator

    seeds = np.random.SeedSequence(8).spawn(6)
    one = SensorNoise(3, sigma=[0.1, 0.2, 0.3], bandwidth=bandwidth, first=10)
    many = SensorNoise(3, sigma=[0.1, 0.2, 0.3], bandwidth=bandwidth, first=10)
    one.reset(6, BatchGenerator(np.random.SeedSequence(8).spawn(6)))
    many.reset(6, BatchGenerator(seeds))
    times = [j * 0.002 for j in range(1500)]
    want = np.array([one.sample(t, 0.002) for t in times])
    got, j = [], 0
    for m in (1, 37, 400, 3, 700, 359):
        got.append(many.values(times[j : j + m], 0.002))
        j += m
    assert np.array_equal(np.concatenate(got), want)


def test_a_kernel_edited_after_the_runners_recompiles_them(tmp_path):
    """numba keys a runner's disk cache on the runner's file alone: a kernel file newer than
    it moves the runner file's time forward (a new cache key), an older one does not."""
    import os

    from workbench.sim import _fused

    runner, kernel = tmp_path / "runner.py", tmp_path / "kernel.py"
    runner.write_text("")
    kernel.write_text("")
    os.utime(runner, (1000.0, 1000.0))
    os.utime(kernel, (900.0, 900.0))
    assert not _fused._touch_if_older(runner, [kernel])
    assert os.stat(runner).st_mtime == 1000.0
    os.utime(kernel, (2000.0, 2000.0))
    assert _fused._touch_if_older(runner, [kernel])
    assert os.stat(runner).st_mtime > 2000.0
    assert not _fused._touch_if_older(tmp_path / "missing.py", [kernel])
    files = _fused._kernel_files()
    assert any(f.endswith("_rotor_failure_kernel.py") for f in files)
    assert any(f.endswith(os.path.join("dynamics", "_kernel.py")) for f in files)


@pytest.mark.parametrize("fidelity", FIDELITIES, ids=["ideal", "realistic", "compensate", "plain"])
def test_cascaded_pd_runs_give_the_same_bits(monkeypatch, fidelity):
    """The cascaded PD (its own output buffer rewritten each update) on the Crazyflie in
    wind and turbulence, a rotor weakened mid-flight and some vehicles pushed out of a tight
    tilt bound: the same bits both ways."""
    from workbench.controllers import CascadedPD
    from workbench.dynamics import Model

    cf = load("crazyflie21")
    n = 9
    rng = np.random.default_rng(2)
    x0 = Model(cf).hover_state(n)
    x0[:, 0:3] += rng.uniform(-0.3, 0.3, (n, 3))
    x0[:, 10:13] = rng.uniform(-15.0, 15.0, (n, 3))
    kw = dict(
        ref=np.array([0.5, -0.2, 1.0]),
        disturbances=[
            ConstantWind([0.01, 0.0, 0.0]),
            DrydenTurbulence([0.5] * 3, [50.0, 50.0, 10.0], airspeed=2.0),
        ],
        faults=[RotorEffectiveness(0.25, rotor=3, factor=0.8)],
        bounds=Bounds(max_tilt=0.35),
        seed=4,
        decimate=2,
    )
    out = []
    for fused in (False, True):
        monkeypatch.setenv("WORKBENCH_SIM_FUSED", "1" if fused else "0")
        out.append(simulate(cf, CascadedPD(cf), x0, 0.8, fidelity=fidelity, **kw))
    slow, fast = out
    _same(slow, fast)
    assert fast.info["compiled_events"] > 0.9 * fast.info["events"]
    assert 1 <= sum(o.value != "ok" for o in fast.outcome) < n, fast.outcome


def test_a_subclass_with_its_own_update_is_called_through_it(rf, K):
    from workbench.controllers import CascadedPD

    class Doubled(CascadedPD):
        def update(self, t, y, ref):
            return 1.0 * super().update(t, y, ref)

    class Held(RotorFailureController):
        def update(self, t, y, ref):
            return super().update(t, y, ref)

    cf = load("crazyflie21")
    pd = Doubled(cf)
    pd.reset(2)
    assert pd.compiled_update(None) is None
    c = Held(rf, K, rate_hz=500.0, z_ref=1.0)
    c.reset(2)
    c.update(0.0, np.tile(rf.trim.state, (2, 1)), None)
    assert c.compiled_update(None) is None
