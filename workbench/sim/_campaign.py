"""Campaigns: many independent runs over any ``concurrent.futures.Executor``.

A task whose worker dies (a broken process pool, a Dask worker lost) is submitted again,
with the same seed, so the campaign returns every result and the same results as a run
in this process.  Results already computed (``done``) are not run again: a campaign
interrupted half-way resumes from what it saved through ``on_result``.
"""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpecError
from ..results import Result, jsonable

__all__ = ["run_campaign", "Campaign"]


@dataclass(frozen=True)
class Campaign(Result):
    """Summaries of a campaign, in the order of its parameters.

    Attributes
    ----------
    params : tuple
        The task parameters as given.
    results : tuple
        ``fn(param, seed)`` for each task (small, JSON-able summaries).
    spawn_keys : tuple of tuple
        The SeedSequence spawn key of each task (entropy in ``entropy``).
    entropy : int
        Root entropy; task i used ``SeedSequence(entropy, spawn_key=spawn_keys[i])``.
    executor : str
        Name of the executor class that ran it.

    Examples
    --------
    Each task gets its own random stream; the result is the same on any executor.

    >>> import numpy as np
    >>> from workbench.sim import run_campaign
    >>> c = run_campaign(lambda p, seed: p + float(np.random.default_rng(seed).random() < 2), [1, 2, 3])
    >>> c.results, c.executor
    ((2.0, 3.0, 4.0), 'in-process')
    """

    params: tuple
    results: tuple
    spawn_keys: tuple
    entropy: int
    executor: str = "in-process"
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.results)

    def to_dict(self) -> dict:
        """JSON-able record (results must themselves be JSON-able: plain data, numpy values,
        results with ``to_dict()``)."""
        return jsonable(
            {
                "n_tasks": len(self.results),
                "entropy": str(self.entropy),
                "executor": self.executor,
                "params": list(self.params),
                "results": list(self.results),
            }
        )


def _lost_worker(exc: BaseException) -> bool:
    """Whether ``exc`` says the task's worker died (not that the task itself raised)."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, BrokenProcessPool):
        return True
    name = type(exc).__name__
    # distributed: KilledWorker (the scheduler gave up on it), CommClosedError, FutureCancelledError
    return name in ("KilledWorker", "CommClosedError", "FutureCancelledError", "CancelledError")


def _own_pool(workers: int) -> cf.Executor:
    import multiprocessing
    import sys

    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method))


def run_campaign(
    fn,
    params,
    executor: cf.Executor | None = None,
    seed=0,
    *,
    workers: int | None = None,
    retries: int = 2,
    done: dict | None = None,
    on_result=None,
) -> Campaign:
    """Run ``fn(param, seed)`` for every parameter, one seed per task.

    Parameters
    ----------
    fn : callable
        ``fn(param, seed: numpy.random.SeedSequence) -> summary``. It must be
        picklable for a process pool or a Dask cluster (a module-level
        function), and should return a small summary, not whole histories.
        Inside, a batch of vehicles is one ``simulate`` call (vectorised).
    params : sequence
        One entry per task (a dict of uncertain parameters, a design point …).
    executor : concurrent.futures.Executor, optional
        In-process (sequential) by default; a ``ProcessPoolExecutor(N)``; or a
        Dask cluster's ``Client(address).get_executor()``: the same code path.
    seed : int or numpy.random.SeedSequence
        Task i gets child i of ``SeedSequence(seed)`` (``.spawn``), so a task's
        result does not depend on the executor or on the other tasks.
    workers : int, optional
        Instead of ``executor``: a process pool of this many workers that the campaign
        owns; when a worker dies (the pool breaks) a new pool is started and the
        unfinished tasks are submitted again.
    retries : int, default 2
        How many times a task whose worker died is submitted again (a task that raises
        an exception of its own is not retried: the exception propagates).  A Dask
        cluster also reschedules a task whose worker died by itself.
    done : dict, optional
        Task index -> result already computed (e.g. read back from disk): not run again.
    on_result : callable, optional
        ``on_result(i, result)`` as each task finishes, in completion order (e.g. to
        save it); not called for ``done`` tasks.

    Returns
    -------
    Campaign

    Examples
    --------
    >>> import numpy as np
    >>> def draw(p, seed):
    ...     return float(p["scale"] * np.random.default_rng(seed).standard_normal())
    >>> a = run_campaign(draw, [{"scale": 1.0}, {"scale": 2.0}], seed=3)
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> with ThreadPoolExecutor(2) as ex:
    ...     b = run_campaign(draw, [{"scale": 1.0}, {"scale": 2.0}], executor=ex, seed=3)
    >>> a.results == b.results
    True
    >>> run_campaign(draw, [{"scale": 1.0}, {"scale": 2.0}], seed=3, done={1: -1.0}).results[1]
    -1.0
    """
    if not callable(fn):
        raise SpecError("run_campaign.fn", f"expected a callable fn(param, seed), got {fn!r}")
    params = tuple(params)
    if isinstance(seed, np.random.SeedSequence):
        root = np.random.SeedSequence(
            seed.entropy, spawn_key=seed.spawn_key, pool_size=seed.pool_size
        )
    elif isinstance(seed, (int, np.integer)) and seed >= 0:
        root = np.random.SeedSequence(int(seed))
    else:
        raise SpecError(
            "run_campaign.seed", f"expected a non-negative int or a SeedSequence, got {seed!r}"
        )
    if workers is not None and (
        executor is not None or not isinstance(workers, (int, np.integer)) or workers < 1
    ):
        raise SpecError(
            "run_campaign.workers",
            f"got {workers!r} with executor {executor!r}; expected an int >= 1 and no executor",
        )
    if not isinstance(retries, (int, np.integer)) or retries < 0:
        raise SpecError("run_campaign.retries", f"got {retries!r}; expected an int >= 0")
    seeds = root.spawn(len(params))
    if (
        executor is not None
        and not isinstance(executor, cf.Executor)
        and not hasattr(executor, "submit")
    ):
        raise SpecError(
            "run_campaign.executor", f"expected a concurrent.futures.Executor, got {executor!r}"
        )
    results: dict = dict(done or {})
    todo = [i for i in range(len(params)) if i not in results]
    info = {"resumed": len(params) - len(todo), "resubmitted": 0}

    def finish(i, value):
        results[i] = value
        if on_result is not None:
            on_result(i, value)

    if executor is None and workers is None:  # in this process, one task after the other
        for i in todo:
            finish(i, fn(params[i], seeds[i]))
        name = "in-process"
    else:
        own = workers is not None
        ex = _own_pool(int(workers)) if own else executor
        name = f"ProcessPoolExecutor({int(workers)})" if own else type(executor).__name__
        attempts = dict.fromkeys(todo, 0)
        try:
            pending = {ex.submit(fn, params[i], seeds[i]): i for i in todo}
            while pending:
                lost = []
                for f in cf.as_completed(list(pending)):
                    i = pending.pop(f)
                    exc = f.exception()
                    if exc is None:
                        finish(i, f.result())
                    elif _lost_worker(exc) and attempts[i] < retries:
                        lost.append(i)
                    else:
                        raise exc
                if lost:
                    if own:  # the pool is broken: a new one for what is left
                        ex.shutdown(wait=False, cancel_futures=True)
                        ex = _own_pool(int(workers))
                    for i in lost:
                        attempts[i] += 1
                        info["resubmitted"] += 1
                        pending[ex.submit(fn, params[i], seeds[i])] = i
        finally:
            if own:
                ex.shutdown(wait=True, cancel_futures=True)
    return Campaign(
        params=params,
        results=tuple(results[i] for i in range(len(params))),
        spawn_keys=tuple(tuple(s.spawn_key) for s in seeds),
        entropy=root.entropy,
        executor=name,
        info=info,
    )
