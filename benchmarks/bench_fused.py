"""A design's verification flights, per-event loop against compiled runs, in one process.

Runs the design's stages up to the verification stage, records the flights that stage flies
(the arguments of each ``workbench.sim.simulate`` call), and flies each again with the
simulator's per-event Python loop (``WORKBENCH_SIM_FUSED=0``, the baseline) and with its
compiled runs of events (``WORKBENCH_SIM_FUSED=1``, the default), alternately, on a fresh copy
of the controller each time. Prints each flight's median wall and CPU seconds both ways, their
ratio, how many events ran compiled, and whether the two results are the same bits (histories,
outcomes, end times). The first repeat also compiles or loads the kernels; it is not counted.

Usage: ``python benchmarks/bench_fused.py [DESIGN] [--repeat 3]``
(default design: ``designs/flagship.toml``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import copy
import os
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def recorded_flights(design):
    """[(args, kwargs)] of every simulate call of the design's verification stage."""
    import workbench.sim as sim
    from workbench import pipeline

    calls, real = [], sim.simulate

    def spy(*a, **k):
        calls.append(copy.deepcopy((a, k)))
        return real(*a, **k)

    done = {}
    sim.simulate = spy
    try:
        for stage in pipeline.design_stages(design):
            records, _, _ = pipeline.run_stages(design, [stage], inputs=done)
            done[stage.name] = records[-1].result
            if stage.name == "verification":
                break
    finally:
        sim.simulate = real
    return calls


def fly(call, fused):
    """(result, wall s, cpu s) of one flight on a fresh copy of its arguments."""
    from workbench.sim import simulate

    os.environ["WORKBENCH_SIM_FUSED"] = "1" if fused else "0"
    a, k = copy.deepcopy(call)
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate(*a, **k)
    return res, time.perf_counter() - t0, time.process_time() - c0


def same_bits(a, b) -> bool:
    arrays = ("x", "u", "u_cmd", "valid", "t_end")
    return (
        all(np.array_equal(getattr(a, n), getattr(b, n)) for n in arrays)
        and [o.value for o in a.outcome] == [o.value for o in b.outcome]
        and a.reason == b.reason
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default=str(ROOT / "designs" / "flagship.toml"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    from workbench import pipeline
    from workbench.sim import simulate

    design = pipeline.load_design(Path(args.design))
    flights = recorded_flights(design)
    print(
        f"{design.name}: {len(flights)} verification flights; {os.cpu_count()} cores, load "
        f"average {os.getloadavg()[0]:.1f}; medians of {args.repeat} alternating pairs"
    )
    print(
        f"{'flight':28s} {'N':>4} {'events':>7} {'compiled':>8} {'loop s':>7} {'runs s':>7} "
        f"{'ratio':>6} {'cpu ratio':>9}  same bits"
    )
    saved = os.environ.get("WORKBENCH_SIM_FUSED")
    try:
        for call in flights:
            walls = {False: [], True: []}
            cpus = {False: [], True: []}
            out = {}
            for rep in range(args.repeat + 1):
                for fused in (False, True):
                    res, w, c = fly(call, fused)
                    out[fused] = res
                    if rep:
                        walls[fused].append(w)
                        cpus[fused].append(c)
            slow, fast = out[False], out[True]
            fid = call[1].get("fidelity")
            name = getattr(fid, "name", fid)
            wl, wr = statistics.median(walls[False]), statistics.median(walls[True])
            cl, cr = statistics.median(cpus[False]), statistics.median(cpus[True])
            print(
                f"{str(name):28s} {fast.x.shape[0]:>4} {fast.info['events']:>7} "
                f"{fast.info['compiled_events']:>8} {wl:>7.3f} {wr:>7.3f} {wl / wr:>5.2f}x "
                f"{cl / cr:>8.2f}x  {same_bits(slow, fast)}"
            )
        # all at once, one thread per flight as the verification stage flies them: the
        # per-event loop's Python holds the GIL the other flight's thread waits for
        threads = min(os.cpu_count() or 1, len(flights))
        if threads > 1:
            at_once = {False: [], True: []}
            for rep in range(args.repeat + 1):
                for fused in (False, True):
                    os.environ["WORKBENCH_SIM_FUSED"] = "1" if fused else "0"
                    jobs = [copy.deepcopy(call) for call in flights]
                    t0 = time.perf_counter()
                    with cf.ThreadPoolExecutor(threads) as pool:
                        list(pool.map(lambda ak: simulate(*ak[0], **ak[1]), jobs))
                    if rep:
                        at_once[fused].append(time.perf_counter() - t0)
            wl, wr = statistics.median(at_once[False]), statistics.median(at_once[True])
            print(
                f"{f'all {len(flights)} at once, {threads} threads':28s} {'':>4} {'':>7} "
                f"{'':>8} {wl:>7.3f} {wr:>7.3f} {wl / wr:>5.2f}x"
            )
    finally:
        if saved is None:
            os.environ.pop("WORKBENCH_SIM_FUSED", None)
        else:
            os.environ["WORKBENCH_SIM_FUSED"] = saved
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
