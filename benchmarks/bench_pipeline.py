"""Pipeline stage times of a design: wall and CPU seconds per stage, best and median of repeats.

Runs the design's stages one at a time (``workbench.pipeline.run_stages`` with the earlier
results given), in this process, without writing a run folder or a report, and prints each
stage's wall and process CPU time. Meant for before/after comparisons: run it with
``PYTHONPATH`` pointing at two checkouts (e.g. a ``git worktree`` of an older commit), or
through ``farm-bench --vs`` for whole-process times. The first repeat also loads the numba
kernels from their disk cache; it is reported but not used for the best and the median.

Usage: ``python benchmarks/bench_pipeline.py [DESIGN] [--repeat 3] [--json OUT]``
(default design: ``designs/flagship.toml``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def stage_times(design):
    """{stage name: (wall s, cpu s)} of one run of every stage, and the exit code."""
    from workbench import pipeline

    done, times, code = {}, {}, 0
    for stage in pipeline.design_stages(design):
        t0, c0 = time.perf_counter(), time.process_time()
        records, _, c = pipeline.run_stages(design, [stage], inputs=done)
        times[stage.name] = (time.perf_counter() - t0, time.process_time() - c0)
        rec = records[-1]
        if rec.status == "ok":
            done[stage.name] = rec.result
        code = max(code, c)
    return times, code


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default=str(ROOT / "designs" / "flagship.toml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="also write the times to this file")
    args = ap.parse_args(argv)
    from workbench import pipeline

    design = pipeline.load_design(Path(args.design))
    runs = []
    for _ in range(args.repeat + 1):
        times, code = stage_times(design)
        runs.append(times)
    warm = runs[1:] or runs
    print(
        f"{design.name}: {len(runs[0])} stages, exit code {code}; {os.cpu_count()} cores, load "
        f"average {os.getloadavg()[0]:.1f}; package at {Path(pipeline.__file__).parents[1]}"
    )
    print(
        f"{'stage':28s} {'wall best':>10} {'wall med':>9} {'cpu best':>9} {'cpu med':>8}  first run"
    )
    out = {}
    for name in runs[0]:
        w = [r[name][0] for r in warm]
        c = [r[name][1] for r in warm]
        out[name] = {"wall": w, "cpu": c, "first": runs[0][name]}
        print(
            f"{name:28s} {min(w):>10.3f} {statistics.median(w):>9.3f} {min(c):>9.3f} "
            f"{statistics.median(c):>8.3f}  {runs[0][name][0]:.3f} / {runs[0][name][1]:.3f}"
        )
    tw = [sum(r[n][0] for n in r) for r in warm]
    tc = [sum(r[n][1] for n in r) for r in warm]
    print(
        f"{'all stages':28s} {min(tw):>10.3f} {statistics.median(tw):>9.3f} {min(tc):>9.3f} "
        f"{statistics.median(tc):>8.3f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
