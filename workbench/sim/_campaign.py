"""Campaigns: many independent runs over any ``concurrent.futures.Executor``."""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass, field

import numpy as np

from ..errors import SpecError
from ..results import Result, jsonable

__all__ = ["run_campaign", "Campaign"]


class _InProcess(cf.Executor):
    """Runs each task at submit time, in this process (the default executor)."""

    def submit(self, fn, /, *args, **kwargs):
        f = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed back through the future
            f.set_exception(exc)
        return f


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


def run_campaign(fn, params, executor: cf.Executor | None = None, seed=0) -> Campaign:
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
    seeds = root.spawn(len(params))
    ex = _InProcess() if executor is None else executor
    if not isinstance(ex, cf.Executor) and not hasattr(ex, "submit"):
        raise SpecError(
            "run_campaign.executor", f"expected a concurrent.futures.Executor, got {executor!r}"
        )
    futures = [ex.submit(fn, p, s) for p, s in zip(params, seeds)]
    results = tuple(f.result() for f in futures)
    return Campaign(
        params=params,
        results=results,
        spawn_keys=tuple(tuple(s.spawn_key) for s in seeds),
        entropy=root.entropy,
        executor="in-process" if executor is None else type(executor).__name__,
    )
