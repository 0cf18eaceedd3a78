"""Campaigns: the same summaries in-process and over a process pool."""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from workbench.errors import SpecError
from workbench.sim import run_campaign


def wind_task(param, seed):
    """Ten Crazyflies hovering in Dryden turbulence with a mass error; worst position error."""
    from workbench.controllers.pd import CascadedPD
    from workbench.dynamics import Model
    from workbench.dynamics.disturbances import DrydenTurbulence
    from workbench.sim import simulate
    from workbench.vehicles import load

    nominal = load("crazyflie21")
    plant = load("crazyflie21", mass=nominal.mass * param["mass_factor"])
    m = Model(plant)
    turb = DrydenTurbulence([0.5, 0.5, 0.2], [20.0, 20.0, 5.0], airspeed=3.0, force_gain=0.02)
    r = simulate(
        m,
        CascadedPD(nominal),
        m.hover_state(10),
        0.5,
        fidelity="realistic",
        disturbances=[turb],
        seed=seed,
        decimate=10,
        ref=np.zeros(3),
    )
    return {"max_error_m": float(r.max_error().max()), "ok": int(r.ok.sum())}


def test_process_pool_gives_the_in_process_summaries():
    params = [{"mass_factor": f} for f in (0.9, 1.0, 1.1)]
    a = run_campaign(wind_task, params, seed=21)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as ex:
        b = run_campaign(wind_task, params, executor=ex, seed=21)
    assert a.results == b.results
    assert b.executor == "ProcessPoolExecutor"
    assert all(r["ok"] == 10 for r in a.results)
    # a heavier vehicle under the nominal PD sags more: different summaries per task
    assert len({r["max_error_m"] for r in a.results}) == 3
    assert a.to_dict()["n_tasks"] == 3


def test_bad_arguments():
    with pytest.raises(SpecError):
        run_campaign(42, [1])
    with pytest.raises(SpecError):
        run_campaign(lambda p, s: p, [1], seed=-1)


def test_dask_executor_gives_the_in_process_summaries():
    # the `dask` extra (installed by `make`): an in-process Dask cluster on loopback, reached
    # through the same Executor path a `tcp://host:8786` scheduler would use
    from distributed import Client, LocalCluster

    params = [{"mass_factor": f} for f in (0.9, 1.1)]
    a = run_campaign(wind_task, params, seed=5)
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        b = run_campaign(wind_task, params, executor=client.get_executor(), seed=5)
    assert a.results == b.results


def noisy_sum(param, seed):
    """A task whose result depends on its seed only; task 2's first attempt kills its worker."""
    import os

    marker = param.get("marker")
    if marker and param["i"] == 2 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(3)  # the worker process dies: the pool breaks
    return float(np.random.default_rng(seed).standard_normal(1000).sum())


def test_a_pool_whose_worker_dies_is_rebuilt_and_every_task_returns(tmp_path):
    marker = tmp_path / "killed"
    params = [{"i": i, "marker": str(marker)} for i in range(6)]
    a = run_campaign(noisy_sum, [{"i": i} for i in range(6)], seed=4)
    b = run_campaign(noisy_sum, params, workers=2, seed=4)
    assert marker.exists()  # the worker really died
    assert b.results == a.results
    assert b.info["resubmitted"] >= 1 and b.executor == "ProcessPoolExecutor(2)"
    # a pool the caller owns is not rebuilt: its breakage is reported once retries are spent
    marker.unlink()
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as ex:
        with pytest.raises(BrokenProcessPool):
            run_campaign(noisy_sum, params, executor=ex, seed=4, retries=0)


def test_done_tasks_are_not_run_and_results_arrive_as_they_finish():
    seen = []
    a = run_campaign(noisy_sum, [{"i": i} for i in range(4)], seed=8)
    b = run_campaign(
        noisy_sum,
        [{"i": i} for i in range(4)],
        seed=8,
        done={0: a.results[0], 3: a.results[3]},
        on_result=lambda i, r: seen.append(i),
    )
    assert b.results == a.results and sorted(seen) == [1, 2]
    assert b.info == {"resumed": 2, "resubmitted": 0}
    with pytest.raises(SpecError):
        run_campaign(noisy_sum, [{"i": 0}], workers=0)
    with pytest.raises(SpecError):
        run_campaign(noisy_sum, [{"i": 0}], retries=-1)
