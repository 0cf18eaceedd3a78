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
