"""Cost of the body's reaction to rotor acceleration (``Env(rotor_accel=...)``) in the RK4 kernel.

Steps a batch of Crazyflies (lagged motors, rotor inertia 3.5e-8 kg m², motors away from their
commands so the term is active) with the term on and off, interleaved in one process, and
prints the fastest of ``--repeat`` runs of each (process CPU time, steadier than wall time
on a shared machine; the kernel is serial), vehicle-steps per second and the ratio
on / off. JIT compilation is excluded (a warm-up call first). Not a test: numbers depend on
the machine and its load.

Usage: ``python benchmarks/bench_rotor_accel.py [--n 1000] [--steps 2000] [--repeat 5]``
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
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    model = Model(load("crazyflie21"))
    rng = np.random.default_rng(0)
    x = model.hover_state(a.n)
    x[:, 10:13] = rng.uniform(-1.0, 1.0, (a.n, 3))
    u = model.hover_input(a.n) * rng.uniform(0.9, 1.1, (a.n, 4))
    envs = {"on": model.env(a.n), "off": model.env(a.n, rotor_accel=False)}
    for env in envs.values():
        model.step(x, u, 1e-3, env, nsteps=2)  # JIT warm-up
    best = {k: np.inf for k in envs}
    for _ in range(a.repeat):
        for k, env in envs.items():
            t0 = time.process_time()
            model.step(x, u, 1e-3, env, nsteps=a.steps)
            best[k] = min(best[k], time.process_time() - t0)
    for k, t in best.items():
        print(f"rotor_accel {k:3s}: {t:.4f} s CPU  {a.n * a.steps / t:.3e} vehicle-steps/s")
    print(f"ratio on/off: {best['on'] / best['off']:.3f}")


if __name__ == "__main__":
    main()
