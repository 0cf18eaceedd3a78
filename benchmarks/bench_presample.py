"""Disturbances sampled a block of times at once (``Disturbances.presample``) against one
``Disturbances.apply`` call per sample time.

The flagship's wind (``designs/flagship.toml`` [scenarios.recovery.wind]: a 2 m/s mean wind,
``ConstantWind([2, 0, 0], target="wind_velocity")``, and 0.5 m/s Dryden turbulence with the
scale lengths and airspeed ``workbench.pipeline._scenarios.disturbances`` gives it) on
``--n`` Bebop 2s, sampled ``--samples`` times at the engine's times ``t = i * dt`` every
``--kd`` physics steps of ``--dt`` s (the hold interval ``kd * dt``, 0.002 s by default): the
samples as ``--block``-sized ``presample`` calls against one ``apply`` call each, in the same
process, from the same seeds (the ``Disturbances`` built as the simulator builds them), and
the presampled values checked bit for bit against the fields ``apply`` writes. Prints the
fastest of ``--repeat`` runs of each (process CPU time; one core), microseconds per sample
time and the ratio; then the same for the turbulence alone (``DrydenTurbulence.value`` per
sample time against ``DrydenTurbulence.values`` per block: its normals, drawn from the
vehicles' own streams, and its filters are work both paths do). JIT compilation is excluded (a warm-up first). Not a test: numbers depend
on the machine and its load. ``presample`` does not write the Env (the engine's compiled loop
writes each row at its step), ``apply`` does.

Usage: ``python benchmarks/bench_presample.py [--n 100] [--samples 15000] [--block 250]
[--dt 0.001] [--kd 2] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from workbench.dynamics import Model
from workbench.dynamics.disturbances import ConstantWind, DrydenTurbulence
from workbench.sim import Fidelity, _engine, _plant
from workbench.vehicles import load


def _wind():
    return [
        ConstantWind([2.0, 0.0, 0.0], target="wind_velocity"),
        DrydenTurbulence([0.5] * 3, [50.0, 50.0, 10.0], airspeed=2.0, heading=0.0),
    ]


def _disturbances(model, n, seed=1):
    """The flagship wind for n vehicles, with the engine's Env and disturbance seeds."""
    items = _wind()
    env = _plant.make_env(model, n, Fidelity.realistic())
    _, per_vehicle = _engine._vehicle_seeds(seed, n)
    seeds = [[_engine.child_seed(s, 1 + j) for s in per_vehicle] for j in range(len(items))]
    return _plant.Disturbances(items, n, seeds, env)


def _apply_all(dist, times, interval, record=None):
    for j, t in enumerate(times):
        dist.apply(t, interval)
        if record is not None:
            np.copyto(record[j], dist.fields[1])


def _presample_all(dist, times, interval, block):
    out = []
    for a in range(0, len(times), block):
        out.append(dist.presample(times[a : a + block], interval))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--samples", type=int, default=15000)
    ap.add_argument("--block", type=int, default=250)
    ap.add_argument("--dt", type=float, default=0.001)
    ap.add_argument("--kd", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    model = Model(load("bebop2"))
    interval = a.kd * a.dt
    times = [i * a.dt for i in range(0, a.kd * a.samples, a.kd)]

    # equal values: the presampled blocks against the fields apply writes (wind_velocity only)
    ref = np.empty((a.samples, a.n, 3))
    _apply_all(_disturbances(model, a.n), times, interval, record=ref)
    blocks = _presample_all(_disturbances(model, a.n), times, interval, a.block)
    assert all([i for i, _ in b] == [1] for b in blocks)
    got = np.concatenate([b[0][1] for b in blocks])
    equal = np.array_equal(got, ref)

    _presample_all(_disturbances(model, a.n), times[: 2 * a.block], interval, a.block)  # warm-up
    best = {k: np.inf for k in ("apply", "presample", "dryden value", "dryden values")}
    for _ in range(a.repeat):
        dist = _disturbances(model, a.n)
        t0 = time.process_time()
        _apply_all(dist, times, interval)
        best["apply"] = min(best["apply"], time.process_time() - t0)
        dist = _disturbances(model, a.n)
        t0 = time.process_time()
        _presample_all(dist, times, interval, a.block)
        best["presample"] = min(best["presample"], time.process_time() - t0)
        # the turbulence alone (its normals from the vehicles' own streams and its filters),
        # per sample time and in blocks: the work both paths share, and its Python per call
        dry = _disturbances(model, a.n).items[1]
        t0 = time.process_time()
        for t in times:
            dry.value(t, interval)
        best["dryden value"] = min(best["dryden value"], time.process_time() - t0)
        dry = _disturbances(model, a.n).items[1]
        t0 = time.process_time()
        for j in range(0, len(times), a.block):
            dry.values(times[j : j + a.block], interval)
        best["dryden values"] = min(best["dryden values"], time.process_time() - t0)

    print(
        f"flagship wind, N = {a.n}, {a.samples} samples every {interval:g} s, "
        f"presample blocks of {a.block}; best of {a.repeat}, process CPU time"
    )
    for k, t in best.items():
        print(f"{k:13s}: {t:.4f} s CPU  {1e6 * t / a.samples:7.2f} us per sample time")
    print(f"ratio apply/presample: {best['apply'] / best['presample']:.2f}")
    print(
        f"ratio DrydenTurbulence value/values: {best['dryden value'] / best['dryden values']:.2f}"
    )
    print(f"values equal bit for bit: {equal}")
    if not equal:
        raise SystemExit("presample differs from apply")


if __name__ == "__main__":
    main()
