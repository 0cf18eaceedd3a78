"""Campaigns from the design file: known failure rates, interval coverage, executors, resilience."""

import os
import sys

import numpy as np
import pytest

from workbench import pipeline
from workbench.errors import SpecError
from workbench.pipeline import _campaign, failure_interval
from workbench.sim import child_seed
from workbench.vehicles import load

_ORIGINAL = _campaign.fly_chunk


def _design(flights=600, chunk=300, low=0.4, high=0.7, duration=4.0, seed=3, **extra):
    """The Crazyflie PD holding hover with every rotor's k_f, k_m scaled by a uniform factor.

    At ideal fidelity (no speed limit) the PD settles where the plant's thrust f k_f Ω²
    balances the weight: each rotor at Ω_h / √f.  It exceeds ω_max = 2500 rad/s exactly
    when f < f* = (Ω_h / ω_max)², so the failure rate of "max_rotor_command after 3 s <=
    2500 rad/s" is (f* − low) / (high − low).
    """
    camp = {
        "flights": flights,
        "chunk": chunk,
        "fidelity": ["ideal"],
        "parameters": {"thrust_factor": {"distribution": "uniform", "low": low, "high": high}},
    }
    camp.update(extra)
    return pipeline.parse_design(
        {
            "schema_version": 2,
            "name": "known_rate",
            "vehicle": {"preset": "crazyflie21"},
            "model": {"kind": "hover"},
            "controllers": {"pd": {"kind": "cascaded_pd"}},
            "simulation": {"physics_hz": 1000.0, "fidelity": ["ideal"], "seed": seed},
            "scenarios": {"hold": {"duration": duration, "initial_states": {"count": 1}}},
            "requirements": [
                {"metric": "max_rotor_command", "after": 3.0, "max": 2500.0, "fidelity": ["ideal"]}
            ],
            "campaign": camp,
        }
    )


def _stages(d):
    v = pipeline.build_vehicle(d)
    m = pipeline.build_model(d, v)
    ctx = pipeline.variant_context(d, "pd", v, m)
    return v, m, {"pd": (ctx, pipeline.run_variant(ctx))}


def _fly(d, **kw):
    v, m, variants = _stages(d)
    return pipeline.run_design_campaign(d, v, m, variants, **kw)


def test_known_failure_rate_is_inside_both_intervals():
    cf = load("crazyflie21")
    rotor = cf.rotors[0]
    omega_h = np.sqrt(cf.mass * cf.g / (len(cf.rotors) * rotor.k_f))
    f_star = (omega_h / rotor.omega_max) ** 2  # 0.5118
    true_rate = (f_star - 0.4) / (0.7 - 0.4)  # 0.373
    c = _fly(_design(failure_probability_max=0.5))
    row = c.summary("pd", "ideal")["requirements"][0]
    (check,) = c.checks()  # the Clopper–Pearson upper bound of the overall rate against 0.5
    overall = c.summary("pd", "ideal")["overall"]
    assert check.verdict and check.value == overall["clopper_pearson"][1] < 0.5
    assert row["n"] == 600
    assert row["wilson"][0] <= true_rate <= row["wilson"][1]
    assert row["clopper_pearson"][0] <= true_rate <= row["clopper_pearson"][1]
    # each flight fails exactly when its factor is below f* (the steady state, within 0.5 %)
    f = c.data["param/thrust_factor"]
    failed = ~(c.data["pd/ideal/metric/0"] <= 2500.0)
    clear = np.abs(f - f_star) > 0.005
    assert np.array_equal(failed[clear], (f < f_star)[clear])
    # the worst flight, flown again alone with its own seed and draw, gives the same metric
    assert row["worst"]["reflown_value"] == row["worst"]["value"]
    assert row["worst"]["parameters"]["thrust_factor"] == pytest.approx(f.min())
    assert c.chunks == 2 and c.executor == "in-process"


@pytest.mark.parametrize("p, n", [(0.1, 200), (0.3, 100), (0.05, 400)])
def test_intervals_cover_at_the_nominal_rate(p, n):
    rng = np.random.default_rng(7)
    k = rng.binomial(n, p, size=20000)
    table = {j: failure_interval(int(j), n) for j in np.unique(k)}
    wilson = np.mean([table[j]["wilson"][0] <= p <= table[j]["wilson"][1] for j in k])
    cp = np.mean([table[j]["clopper_pearson"][0] <= p <= table[j]["clopper_pearson"][1] for j in k])
    # Clopper–Pearson is conservative by construction; Wilson is close to nominal on average
    assert cp >= 0.95 - 0.005
    assert abs(wilson - 0.95) <= 0.02
    r = failure_interval(0, 50)
    assert r["clopper_pearson"][0] == 0.0 and r["clopper_pearson"][1] == pytest.approx(
        1 - 0.025 ** (1 / 50)
    )  # the exact upper bound with no failure: 1 − (α/2)^(1/n)


def _crash_once(task, seed):
    """Chunk 1's first attempt kills its worker process (os._exit); every other call flies."""
    import workbench.pipeline._campaign as m

    marker = os.environ.get("CAMPAIGN_CRASH_MARKER")
    if marker and seed.spawn_key[-1] == 1 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    # a forked worker holds the patched module (and the original beside it); a fresh one
    # (a Dask worker) imports the module as it is
    return getattr(m, "_unpatched_fly_chunk", m.fly_chunk)(task, seed)


def _counts(c):
    return [
        (
            s["variant"],
            s["fidelity"],
            [r["failed"] for r in s["requirements"]],
            s["overall"]["failed"],
        )
        for s in c.summaries
    ]


def test_pool_and_dask_give_the_in_process_campaign_even_with_a_worker_killed(
    tmp_path, monkeypatch
):
    import cloudpickle
    from distributed import Client, LocalCluster

    d = _design(flights=60, chunk=15, duration=3.5, low=0.45, high=0.6, seed=5)
    ref = _fly(d)
    assert 0 < ref.summary("pd", "ideal")["overall"]["failed"] < 60

    monkeypatch.setattr(_campaign, "_unpatched_fly_chunk", _ORIGINAL, raising=False)
    monkeypatch.setattr(_campaign, "fly_chunk", _crash_once)
    monkeypatch.setenv("CAMPAIGN_CRASH_MARKER", str(tmp_path / "pool-killed"))
    pool = _fly(d, workers=2)
    assert (tmp_path / "pool-killed").exists()  # a worker really died
    assert pool.resubmitted >= 1
    assert _counts(pool) == _counts(ref)
    for k, v in ref.data.items():
        assert np.array_equal(pool.data[k], v, equal_nan=True), k

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setenv("CAMPAIGN_CRASH_MARKER", str(tmp_path / "dask-killed"))
    try:
        with (
            LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            dask = _fly(d, executor=client.get_executor(retries=2))
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert (tmp_path / "dask-killed").exists()
    assert _counts(dask) == _counts(ref)
    for k, v in ref.data.items():
        assert np.array_equal(dask.data[k], v, equal_nan=True), k


def test_an_interrupted_campaign_resumes_from_its_saved_chunks(tmp_path, monkeypatch):
    d = _design(flights=40, chunk=10, duration=3.5, seed=9, failure_probability_max=0.01)
    ref = _fly(d)
    (check,) = ref.checks()
    assert not check.verdict and check.value > 0.01 and check.limit == 0.01
    calls = []

    def stop_at_third(task, seed):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(seed.spawn_key)
        return _ORIGINAL(task, seed)

    monkeypatch.setattr(_campaign, "fly_chunk", stop_at_third)
    with pytest.raises(KeyboardInterrupt):
        _fly(d, chunk_dir=tmp_path / "chunks")
    assert len(list((tmp_path / "chunks").glob("chunk-*.npz"))) == 2
    monkeypatch.setattr(_campaign, "fly_chunk", _ORIGINAL)
    again = _fly(d, chunk_dir=tmp_path / "chunks")
    assert again.resumed == 2
    assert _counts(again) == _counts(ref)
    for k, v in ref.data.items():
        assert np.array_equal(again.data[k], v, equal_nan=True), k
    # another design's chunks are not reused
    other = _fly(
        _design(flights=40, chunk=10, duration=3.5, seed=10), chunk_dir=tmp_path / "chunks"
    )
    assert other.resumed == 0


def test_campaign_errors_name_the_key_and_what_is_expected():
    good = _design().to_dict()
    for change, key, words in (
        ({"mass": {"distribution": "normal", "mean": 0.03, "std": 0.01}}, "mass", "low and high"),
        (
            {"fault_rotor": {"distribution": "uniform", "low": 1, "high": 2}},
            "fault_rotor",
            "choice",
        ),
        (
            {"thrust_factor": {"distribution": "uniform", "low": 0.9, "high": 1.2}},
            "thrust_factor",
            "within",
        ),
        (
            {"inertia_factor": {"distribution": "normal", "mean": 1.0, "std": 0.1}},
            "inertia_factor",
            "low and high",
        ),
        (
            {"fault_time": {"distribution": "uniform", "low": 0, "high": 1}},
            "fault_time",
            "fault_rotor",
        ),
    ):
        raw = {**good, "campaign": {**good["campaign"], "parameters": change}}
        with pytest.raises(SpecError) as e:
            pipeline.parse_design(raw, file="x.toml")
        text = str(e.value)
        assert "x.toml" in text and "campaign.parameters" in text and key in text and words in text
    raw = {**good, "campaign": {**good["campaign"], "scenario": "hover"}}
    with pytest.raises(SpecError, match="campaign.scenario: got 'hover'; expected one of 'hold'"):
        pipeline.parse_design(raw, file="x.toml")


def test_the_cost_estimate_counts_the_campaign():
    d = _design(flights=600)
    c = pipeline.estimate_cost(d)
    # verification: 1 run × 4 s × 1000 Hz; campaign: 600 flights × 4 s × 1000 Hz
    assert c["vehicle_steps"] == pytest.approx(4000 + 600 * 4000)
    assert c["flights"] == 1 and c["campaign_flights"] == 600


def test_a_scaled_dryden_has_the_scaled_intensity():
    # the filters are linear in σ: vehicle i's output is the unit-σ process times σ_i, a
    # Dryden process of intensity σ_i (its stationary standard deviation, per axis)
    from workbench.dynamics.disturbances import DrydenTurbulence

    n = 4000
    scale = np.where(np.arange(n) < n // 2, 0.3, 2.5)
    d = _campaign._Scaled(DrydenTurbulence([1.0] * 3, [50.0, 50.0, 10.0], airspeed=2.0), scale)
    d.reset(n, np.random.default_rng(11))
    y = d.sample(0.0, 0.002)["wind_velocity"]  # the stationary start
    for sel, sigma in ((scale == 0.3, 0.3), (scale == 2.5, 2.5)):
        std = y[sel].std(axis=0)
        # the sample std of 2000 normals is within 3 % of σ with probability > 0.99
        np.testing.assert_allclose(std, sigma, rtol=0.05)
    unit = DrydenTurbulence([1.0] * 3, [50.0, 50.0, 10.0], airspeed=2.0)
    unit.reset(n, np.random.default_rng(11))
    np.testing.assert_allclose(y, unit.sample(0.0, 0.002)["wind_velocity"] * scale[:, None])


def test_a_scaled_disturbance_samples_one_whose_values_do_not_stand_for_its_samples():
    # an inherited ``values`` that the subclass's ``sample`` does not go through is not
    # used: the scaled values are the subclass's samples, one time at a time, times the scale
    from workbench.dynamics.disturbances import ConstantWind

    class Doubled(ConstantWind):
        def sample(self, t, dt):
            return {self.target: 2.0 * self.value_at(t, dt)}

    scale = np.array([1.0, 3.0])
    for inner, factor in ((ConstantWind([1.0, 0.0, 0.5]), 1.0), (Doubled([1.0, 0.0, 0.5]), 2.0)):
        d = _campaign._Scaled(inner, scale)
        d.reset(2, np.random.default_rng(0))
        got = d.values([0.0, 0.01, 0.02], 0.01)
        want = factor * np.array([1.0, 0.0, 0.5])[None, None, :] * scale[None, :, None]
        np.testing.assert_array_equal(got, np.broadcast_to(want, (3, 2, 3)))


def test_each_flight_loses_its_drawn_rotor_at_its_drawn_time():
    d = _design(
        flights=12,
        chunk=6,
        duration=3.5,
        parameters={
            "fault_rotor": {"distribution": "choice", "values": [2, 3]},
            "fault_time": {"distribution": "uniform", "low": 0.3, "high": 0.8},
        },
        fidelity=["ideal"],
    )
    v, m, variants = _stages(d)
    c = pipeline.run_design_campaign(d, v, m, variants)
    rotors, times = c.data["param/fault_rotor"], c.data["param/fault_time"]
    assert set(rotors) == {2.0, 3.0}
    controller = _campaign._SETUP[next(iter(_campaign._SETUP))][3]["pd"][2]
    sizes = [6, 6]
    root = np.random.SeedSequence(d.simulation.seed, spawn_key=(_campaign.CAMPAIGN_KEY,))
    for k in (0, 7, 11):
        res, _, _ = _campaign.refly(d, v, m, controller, "pd", "ideal", k, sizes, root)
        speed = res.x[0, :, 13 + int(rotors[k]) - 1]
        t = res.t
        assert np.all(speed[t < times[k] - 1e-3] > 1000.0)  # spinning before the loss
        assert np.all(speed[t > times[k] + 2e-3] == 0.0)  # stopped after it
        # the other candidate rotor is still turning when the drawn one has stopped
        other = 13 + (5 - int(rotors[k])) - 1
        after = np.flatnonzero(t > times[k] + 2e-3)[:3]
        assert np.all(res.x[0, after, other] > 0.0), res.x[0, after, 13:17]


def _chunk(d, n):
    """(controller, parameters, x0, simulator seed) of chunk 0 of design ``d``'s campaign."""
    v, m, variants = _stages(d)
    _campaign._remember(d, v, m, variants)
    controller = _campaign._SETUP[next(iter(_campaign._SETUP))][3]["pd"][2]
    root = np.random.SeedSequence(d.simulation.seed, spawn_key=(_campaign.CAMPAIGN_KEY,))
    sname, scen = _campaign._scenario(d)
    p, x0, sim_seed = _campaign._chunk_inputs(d, m, scen, n, child_seed(root, 0))
    return v, m, controller, sname, scen, p, x0, sim_seed


def test_drawn_masses_and_drags_fly_in_one_batch_as_each_vehicle_alone():
    import dataclasses

    n = 6
    d = _design(
        flights=n,
        chunk=n,
        parameters={
            "mass": {"distribution": "uniform", "low": 0.025, "high": 0.036},
            "k_r": {"distribution": "normal", "mean": 2e-5, "std": 5e-6, "low": 0.0, "high": 1e-4},
        },
    )
    d = pipeline.with_changes(
        d,
        {
            "simulation.fidelity": ["ideal", "realistic"],
            "campaign.fidelity": ["realistic"],
            "scenarios.hold.duration": 1.0,
            # with the computation delay, the command held until the first one arrives is
            # the simulated model's hover input: the nominal vehicle's in a batch, the drawn
            # one's alone (one delay interval apart, then the same closed loop)
            "simulation.delay": False,
            "requirements": [
                {"metric": "max_abs_roll_pitch", "max": 0.1},
                {"metric": "max_altitude_error", "max": 0.1},
            ],
        },
    )
    v, m, controller, sname, scen, p, x0, sim_seed = _chunk(d, n)
    assert len(np.unique(p["mass"])) == n  # continuous draws: every flight its own vehicle
    idx = np.arange(n)
    vals, _, (res, _) = _campaign._fly_group(
        d, v, m, controller, "pd", sname, scen, "realistic", idx, p, x0, sim_seed, keep=True
    )
    assert vals[0].max() > 0  # the flights do something
    rest = {k: a for k, a in p.items() if k not in ("mass", "k_r")}
    for j in (0, 3, 5):
        alone = load("crazyflie21", mass=float(p["mass"][j]), k_r=float(p["k_r"][j]))
        vj = dataclasses.replace(v, sim_vehicle=alone)
        vals_j, _, (res_j, _) = _campaign._fly_group(
            d,
            vj,
            m,
            controller,
            "pd",
            sname,
            scen,
            "realistic",
            np.array([j]),
            rest,
            x0,
            sim_seed,
            keep=True,
        )
        np.testing.assert_allclose(res_j.x[0], res.x[j], rtol=0, atol=1e-12)
        for a, b in zip(vals_j, vals):
            assert a[0] == pytest.approx(b[j], rel=1e-12, abs=1e-15)


@pytest.fixture(scope="module")
def flagship_campaign():
    """The flagship at ideal fidelity without turbulence (no random input but the draws),
    1.5 s flights, a campaign drawing the mass and k_r."""
    from pathlib import Path

    import workbench as wb

    d = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "flagship.toml")
    d = pipeline.with_changes(
        d,
        {
            "simulation.fidelity": ["ideal"],
            "scenarios.recovery.duration": 1.5,
            "scenarios.recovery.wind.turbulence": 0.0,
            "requirements": [
                {"metric": "max_yaw_rate_error", "after": 1.0, "max": 3.0, "fidelity": ["ideal"]},
                {"metric": "max_saturation_time", "max": 1.0, "fidelity": ["ideal"]},
                {"metric": "max_abs_roll_pitch", "after": 1.0, "max": 0.02, "fidelity": ["ideal"]},
            ],
            "campaign": {
                "flights": 3,
                "chunk": 3,
                "fidelity": ["ideal"],
                "parameters": {
                    "mass": {"distribution": "uniform", "low": 0.45, "high": 0.55},
                    "k_r": {"distribution": "uniform", "low": 1.2e-3, "high": 1.7e-3},
                },
            },
        },
    )
    v = pipeline.build_vehicle(d)
    m = pipeline.build_model(d, v)
    ctx = pipeline.variant_context(d, "hinf", v, m)
    return d, v, m, ctx, pipeline.run_variant(ctx)


def test_a_campaign_flight_has_the_verification_stages_metrics_on_its_own_plant(
    flagship_campaign,
):
    from workbench.pipeline import _stages

    d, v, m, ctx, vres = flagship_campaign
    _campaign._remember(d, v, m, {"hinf": (ctx, vres)})
    controller = _campaign._SETUP[next(iter(_campaign._SETUP))][3]["hinf"][2]
    root = np.random.SeedSequence(d.simulation.seed, spawn_key=(_campaign.CAMPAIGN_KEY,))
    sname, scen = _campaign._scenario(d)
    p, x0, sim_seed = _campaign._chunk_inputs(d, m, scen, 3, child_seed(root, 0))
    out = _campaign.fly_chunk({"design": d.to_dict(), "n": 3}, child_seed(root, 0))
    metric_names = [r.metric for r in d.requirements]
    working = np.array([True, True, True, False])
    for j in range(3):
        # the verification stage flying this flight's vehicle from its initial state
        dj = pipeline.with_changes(
            d,
            {"vehicle.overrides": {"mass": float(p["mass"][j]), "k_r": float(p["k_r"][j])}},
        )
        vj = pipeline.build_vehicle(dj)
        cj = dataclasses_replace(ctx, vehicle=vj)
        _, fdata, _, res = _stages._fly(
            dj,
            m,
            cj,
            vres,
            controller,
            sname,
            scen,
            "ideal",
            x0[j : j + 1],
            working,
            metric_names,
            _stages._sensors(d.simulation),
        )
        pre = f"hinf/{sname}/ideal"
        r_plant = float(fdata[f"{pre}/r_trim"])
        # its own spin rate: 6-8 % away from the nominal plant's for these draws
        assert abs(r_plant / _stages._plant_r_bar(d, m, v.sim_vehicle, "ideal") - 1) > 1e-3
        for i, r in enumerate(d.requirements):
            ver = float(fdata[f"{pre}/metric/{r.metric}"][0])
            camp = float(out[f"metric/hinf/ideal/{i}"][j])
            assert camp == pytest.approx(ver, rel=1e-9, abs=1e-12), (r.metric, j)
        # the yaw-rate error after 1 s against the flown plant's r̄, from the run's log
        ok = res.t >= 1.0 - 1e-12
        want = float(np.abs(res.x[0, ok, 12] - r_plant).max())
        assert float(out["metric/hinf/ideal/0"][j]) == pytest.approx(want, rel=1e-9)


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_a_mass_range_across_the_hover_limit_fails_at_the_computable_rate():
    # hover needs k_f Σ Ω² = m g: every rotor at Ω_max = 2500 rad/s carries m* = 4 k_f Ω_max² / g
    # (0.0586 kg); a heavier flight commands more than Ω_max, so the failure rate of
    # "max_rotor_command after 3 s <= 2500 rad/s" over m ~ U(0.03, 0.075) is (0.075 − m*) / 0.045
    cf = load("crazyflie21")
    rotor = cf.rotors[0]
    m_star = len(cf.rotors) * rotor.k_f * rotor.omega_max**2 / cf.g
    lo, hi = 0.03, 0.075
    true_rate = (hi - m_star) / (hi - lo)  # 0.364
    d = _design(
        flights=400,
        chunk=200,
        parameters={"mass": {"distribution": "uniform", "low": lo, "high": hi}},
    )
    c = _fly(d)
    row = c.summary("pd", "ideal")["requirements"][0]
    assert row["n"] == 400
    assert row["wilson"][0] <= true_rate <= row["wilson"][1]
    assert row["clopper_pearson"][0] <= true_rate <= row["clopper_pearson"][1]
    mass = c.data["param/mass"]
    failed = ~(c.data["pd/ideal/metric/0"] <= 2500.0)
    clear = np.abs(mass - m_star) > 0.01 * m_star
    assert np.array_equal(failed[clear], (mass > m_star)[clear])
    assert row["worst"]["reflown_value"] == row["worst"]["value"]


def test_threads_of_one_process_give_the_in_process_campaign(monkeypatch):
    """Chunks flown two at a time by threads (the kernels release the GIL) give the arrays of
    the chunks flown one after the other; each thread flies its own copy of the controller,
    which keeps its flights' state (shared, the chunks would overwrite each other's)."""
    import concurrent.futures as cf
    from pathlib import Path

    import workbench as wb

    d = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "flagship.toml")
    d = pipeline.with_changes(
        d,
        {
            "simulation.fidelity": ["realistic"],
            "scenarios.recovery.duration": 1.0,
            "requirements": [
                {
                    "metric": "max_abs_roll_pitch",
                    "after": 0.5,
                    "max": 0.05,
                    "fidelity": ["realistic"],
                },
                {"metric": "max_saturation_time", "max": 0.5, "fidelity": ["realistic"]},
            ],
            "campaign": {
                "flights": 8,
                "chunk": 2,
                "fidelity": ["realistic"],
                "parameters": {"wind_speed": {"distribution": "uniform", "low": 0, "high": 3}},
            },
        },
    )
    v = pipeline.build_vehicle(d)
    m = pipeline.build_model(d, v)
    ctx = pipeline.variant_context(d, "hinf", v, m)
    variants = {"hinf": (ctx, pipeline.run_variant(ctx))}
    ref = pipeline.run_design_campaign(d, v, m, variants)
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        threaded = pipeline.run_design_campaign(d, v, m, variants, executor=pool)
    assert _counts(threaded) == _counts(ref)
    for k, val in ref.data.items():
        assert np.array_equal(threaded.data[k], val, equal_nan=True), k
