"""Cost of per-vehicle mass and k_r (``Env.set_body``) in the RK4 kernel.

Steps a batch of Bebop 2s (rates and velocities away from hover) three ways, interleaved in
one process: (nominal) every vehicle with the model's mass and k_r, the scalar path;
(per vehicle) each with its own drawn mass and k_r in the same batch; (one model each) the
alternative without per-vehicle parameters, one ``Model`` per drawn vehicle stepped alone,
as a campaign had to fly a continuous mass or k_r draw. Prints the fastest of ``--repeat``
runs of each (process CPU time; the kernel is serial), vehicle-steps per CPU second and the
ratios (of the best and of the median run), and checks the per-vehicle batch equals the single-vehicle models to the last bit.
JIT compilation is excluded (a warm-up call first). Not a test: numbers depend on the
machine and its load.

Usage: ``python benchmarks/bench_vehicle_params.py [--n 1000] [--steps 500] [--repeat 9]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from workbench.dynamics import Model
from workbench.vehicles import load


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=9)
    a = ap.parse_args(argv)
    model = Model(load("bebop2"))
    rng = np.random.default_rng(0)
    n = a.n
    x = model.hover_state(n)
    x[:, 3:6] = rng.uniform(-1.0, 1.0, (n, 3))
    x[:, 10:13] = rng.uniform(-1.0, 1.0, (n, 3))
    u = model.hover_input(n) * rng.uniform(0.9, 1.1, (n, model.nu))
    mass = rng.uniform(0.45, 0.6, n)
    k_r = rng.uniform(0.5, 1.5, n) * float(model.vehicle.k_r[2])
    nominal = model.env(n)
    pv = model.env(n)
    pv.set_body(mass=mass, k_r=k_r)
    alone = [Model(load("bebop2", mass=float(m), k_r=float(k))) for m, k in zip(mass, k_r)]
    envs1 = [m.env(1) for m in alone]

    def one_each():
        return np.concatenate(
            [
                m.step(x[i : i + 1], u[i : i + 1], 1e-3, e, nsteps=a.steps)
                for i, (m, e) in enumerate(zip(alone, envs1))
            ]
        )

    cases = {
        "nominal": lambda: model.step(x, u, 1e-3, nominal, nsteps=a.steps),
        "per vehicle": lambda: model.step(x, u, 1e-3, pv, nsteps=a.steps),
        "one model each": one_each,
    }
    for f in cases.values():  # JIT warm-up
        f()
    same = np.array_equal(cases["per vehicle"](), one_each())
    times = {k: [] for k in cases}
    for _ in range(a.repeat):
        for k, f in cases.items():  # interleaved, so a change of load hits every case
            c0 = time.process_time()
            f()
            times[k].append(time.process_time() - c0)
    best = {k: min(v) for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in times.items()}
    steps = n * a.steps
    print(f"N = {n}, {a.steps} RK4 steps of 1 ms held input, {a.repeat} runs each (CPU s)")
    for k in cases:
        print(
            f"  {k:15s} best {best[k]:7.3f} s ({steps / best[k]:9.3e} vehicle-steps/s), "
            f"median {med[k]:7.3f} s"
        )
    for what, t in (("best", best), ("median", med)):
        print(
            f"{what:6s}: per vehicle / nominal {t['per vehicle'] / t['nominal']:.3f}x the time; "
            f"one model each / per vehicle {t['one model each'] / t['per vehicle']:.1f}x"
        )
    print(f"per-vehicle batch equals the single-vehicle models bit for bit: {same}")


if __name__ == "__main__":
    main()
