"""A tuning stage any kind can use: a cost on batched simulations of candidate gain sets.

:func:`tune` minimises a cost over a box of parameters with
:func:`scipy.optimize.differential_evolution` in its vectorised form: every generation's
whole population is handed to ``evaluate`` at once, which flies all candidates in one
batched simulator call (one row of the batch per candidate and initial state), so the
cost of a candidate never costs a Python loop of its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ...errors import NumericalError

__all__ = ["TuningOutcome", "tune"]


@dataclass(frozen=True)
class TuningOutcome:
    """What :func:`tune` found.

    Attributes
    ----------
    x : (D,) array
        The best parameters.
    cost : float
        Their cost.
    cost_start : float
        The cost of ``x0``.
    history : (G,) array
        The best cost after each generation.
    calls : int
        Batched ``evaluate`` calls (simulator calls).
    candidates : int
        Candidate parameter sets evaluated.
    seconds : float
        Wall time, s.
    message : str
    """

    x: np.ndarray
    cost: float
    cost_start: float
    history: np.ndarray
    calls: int
    candidates: int
    seconds: float
    message: str


def tune(evaluate, x0, lower, upper, *, iterations=8, population=4, seed=0) -> TuningOutcome:
    """Minimise ``evaluate`` over the box [lower, upper], starting population around ``x0``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(X) -> costs``: X (S, D) candidate parameter sets, costs (S,); called once
        per generation with the whole population.
    x0 : (D,) array
        The starting point (always in the first population; its cost is ``cost_start``).
    lower, upper : (D,) arrays
    iterations : int
        Generations of differential evolution.
    population : int
        Population size per parameter (S = population · D).
    seed : int

    Returns
    -------
    TuningOutcome
    """
    from scipy.optimize import differential_evolution

    x0 = np.asarray(x0, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    d = x0.size
    calls = [0]
    cands = [0]
    history: list = []
    start = [np.nan]

    def f(X):  # scipy's vectorised form: X (D, S) -> (S,)
        X = np.atleast_2d(np.asarray(X, float).T)
        calls[0] += 1
        cands[0] += X.shape[0]
        c = np.asarray(evaluate(X), float)
        c = np.where(np.isfinite(c), c, 1e12)
        if calls[0] == 1:
            start[0] = float(c[0])
        return c

    rng = np.random.default_rng(seed)
    s = max(5, population * d)
    init = lo + (hi - lo) * rng.random((s, d))
    init[0] = np.clip(x0, lo, hi)
    t0 = time.perf_counter()

    def cb(intermediate_result):
        history.append(float(intermediate_result.fun))

    try:
        res = differential_evolution(
            f,
            list(zip(lo, hi)),
            maxiter=int(iterations),
            init=init,
            seed=seed,
            vectorized=True,
            updating="deferred",
            polish=False,
            tol=0.0,
            callback=cb,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise NumericalError(f"tuning: differential evolution failed: {exc}") from exc
    return TuningOutcome(
        x=np.asarray(res.x, float),
        cost=float(res.fun),
        cost_start=start[0],
        history=np.asarray(history, float),
        calls=calls[0],
        candidates=cands[0],
        seconds=time.perf_counter() - t0,
        message=str(res.message),
    )
