"""Synthesis speed against python-control, in one process (a benchmark, not a test).

For n = 10, 20, 50 (random shaped plants frozen by seed, 3 inputs, 3 outputs, two
unstable modes):

* ``workbench.synthesis.ncfsyn`` (closed-form γ_min and the central controller,
  with its verification) against python-control's ``hinfsyn`` on the same NCF
  four-block H∞ problem (``ncf_plant``); both must reach the same γ within 1e-3
  (relative).  ``workbench.synthesis.hinfsyn`` (γ search started from the H2
  controller's closed-loop norm) on the same problem is shown too.
* ``hsvd`` / ``balred`` against python-control's ``hankel_singular_values`` /
  ``balred`` on a stable system of the same size.

Prints times (best of a few repeats for the fast calls) and ratios.  Target:
ncfsyn ≥ 20× faster than python-control's hinfsyn at n = 20.

Usage: ``python benchmarks/bench_synthesis.py [--sizes 10 20 50]``
"""

from __future__ import annotations

import argparse
import time
import warnings

import control
import numpy as np

from workbench.synthesis import balred, hinfsyn, hsvd, ncf_plant, ncfsyn


def random_plant(seed, n, m=3, p=3, unstable=0):
    rng = np.random.default_rng(seed)
    ev = -rng.uniform(0.1, 5.0, n)
    ev[:unstable] = rng.uniform(0.2, 1.0, unstable)
    T = rng.standard_normal((n, n)) + 3 * np.eye(n)
    A = T @ np.diag(ev) @ np.linalg.inv(T)
    return control.ss(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), np.zeros((p, m)))


def best_of(f, repeat):
    t_best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50])
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    ok = True
    print("NCF four-block H-infinity problem (3x3 plant, 2 unstable modes)")
    print(
        f"{'n':>4} {'ncfsyn s':>10} {'hinfsyn(wb) s':>14} {'ct.hinfsyn s':>13} "
        f"{'ratio ct/ncfsyn':>16} {'ratio ct/wb':>12} {'gamma_min':>10} {'ct gamma':>10} {'wb gamma':>10}"
    )
    for n in args.sizes:
        G = random_plant(n, n, unstable=2)
        P = ncf_plant(G)
        t_ncf, d = best_of(lambda G=G: ncfsyn(G, tol=1e-4), 3 if n <= 20 else 1)
        t_wb, r = best_of(lambda P=P: hinfsyn(P, 3, 3), 1)
        t0 = time.perf_counter()
        _, _, gam, _ = control.hinfsyn(P, 3, 3)
        t_ct = time.perf_counter() - t0
        agree = (
            abs(gam - d.gamma_min) <= 1e-3 * d.gamma_min
            and abs(r.gamma - d.gamma_min) <= 1e-3 * d.gamma_min
        )
        ok &= agree
        print(
            f"{n:>4} {t_ncf:>10.4f} {t_wb:>14.4f} {t_ct:>13.4f} {t_ct / t_ncf:>16.1f} {t_ct / t_wb:>12.1f} "
            f"{d.gamma_min:>10.5f} {gam:>10.5f} {r.gamma:>10.5f}{'' if agree else '  <-- gamma mismatch'}"
        )

    print("\nHankel singular values and balanced truncation (stable, 3x3, order n/2)")
    print(
        f"{'n':>4} {'hsvd s':>10} {'ct.hsv s':>10} {'ratio':>7} {'max rel diff':>13} "
        f"{'balred s':>10} {'ct.balred s':>12} {'ratio':>7}"
    )
    for n in args.sizes:
        G = random_plant(100 + n, n)
        t_h, h = best_of(lambda G=G: hsvd(G), 5)
        t_hc, hc = best_of(lambda G=G: control.hankel_singular_values(G), 5)
        rel = float(np.nanmax(np.abs(np.sort(hc)[::-1] - h) / h[0]))
        t_b, _ = best_of(lambda G=G, n=n: balred(G, n // 2), 5)
        t_bc, _ = best_of(lambda G=G, n=n: control.balred(G, n // 2), 5)
        print(
            f"{n:>4} {t_h:>10.5f} {t_hc:>10.5f} {t_hc / t_h:>7.2f} {rel:>13.2e} "
            f"{t_b:>10.5f} {t_bc:>12.5f} {t_bc / t_b:>7.2f}"
        )
    print("\nall gamma values agree within 1e-3" if ok else "\nGAMMA MISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
