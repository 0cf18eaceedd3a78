"""Campaign executors: the flagship campaign (designs/flagship_campaign.toml) at several sizes.

Cases, all in one process after one set of design stages (synthesis, reduction,
certificates are not timed):

(a) in-process, ``--flights`` flights in chunks of ``--chunk`` (the default executor);
(b) the same flights on a process pool of ``--workers`` workers (the CLI's ``--workers``);
(c) (a) with the rotor-failure controller's NumPy reference path instead of its compiled
    kernel (the "before" of the kernel);
(d) cost per flight at ``--flights`` and at ``--flights // 10`` (flat within 20 % is the aim).

Prints wall and process CPU seconds (this process; the pool's workers are not in its CPU
time), flights per second, and the ratios against (a).  The per-requirement failure counts
of (a), (b) and (c) are printed too: they must be identical (the same seeds, any executor).
Not a test: the numbers depend on the machine and its load; on a shared machine compare
the CPU seconds.

Usage: ``python benchmarks/bench_campaign_executors.py [--flights 2000] [--chunk 500] [--workers 2]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench import pipeline
from workbench.controllers.rotor_failure import RotorFailureController

DESIGN = Path(__file__).resolve().parents[1] / "designs" / "flagship_campaign.toml"


def _counts(c):
    return [(s["variant"], [r["failed"] for r in s["requirements"]]) for s in c.summaries]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=2000)
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-reference", action="store_true", help="skip case (c)")
    args = ap.parse_args(argv)

    base = pipeline.load_design(DESIGN)
    veh = pipeline.build_vehicle(base)
    model = pipeline.build_model(base, veh)
    ctx = pipeline.variant_context(base, "hinf", veh, model)
    variants = {"hinf": (ctx, pipeline.run_variant(ctx))}

    def fly(flights, **kw):
        d = pipeline.with_changes(base, {"campaign.flights": flights, "campaign.chunk": args.chunk})
        t0, c0 = time.perf_counter(), time.process_time()
        c = pipeline.run_design_campaign(d, veh, model, variants, **kw)
        return time.perf_counter() - t0, time.process_time() - c0, c

    fly(min(args.chunk, 50))  # JIT warm-up
    rows = []
    wall_a, cpu_a, a = fly(args.flights)
    rows.append(("(a) in-process", args.flights, wall_a, cpu_a, a))
    wall_b, cpu_b, b = fly(args.flights, workers=args.workers)
    rows.append((f"(b) pool of {args.workers}", args.flights, wall_b, cpu_b, b))
    if not args.skip_reference:
        RotorFailureController._compiled = False
        try:
            wall_c, cpu_c, c = fly(args.flights)
        finally:
            RotorFailureController._compiled = True
        rows.append(("(c) NumPy controller", args.flights, wall_c, cpu_c, c))
    small = max(args.flights // 10, 1)
    wall_d, cpu_d, d = fly(small)
    rows.append(("(d) in-process, ÷10", small, wall_d, cpu_d, d))

    print(
        f"{'case':24s} {'flights':>8s} {'wall s':>8s} {'CPU s':>8s} {'flights/s':>10s} "
        f"{'wall ÷ (a)':>10s} {'s/flight ÷ (a)':>15s}"
    )
    for name, n, wall, cpu, _c in rows:
        print(
            f"{name:24s} {n:8d} {wall:8.2f} {cpu:8.2f} {n / wall:10.1f} {wall / wall_a:10.2f} "
            f"{(wall / n) / (wall_a / args.flights):15.2f}"
        )
    print("failure counts per requirement:")
    for name, _, _, _, c in rows:
        print(f"  {name:24s} {_counts(c)}")
    same = {repr(_counts(c)) for name, *_, c in rows if not name.startswith("(d)")}
    print("identical across (a), (b), (c):", len(same) == 1)


if __name__ == "__main__":
    main()
