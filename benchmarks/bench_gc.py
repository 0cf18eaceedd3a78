"""Garbage-collector pauses during a design's stages: the runner's freeze against none.

``workbench.pipeline.run_stages`` freezes the objects made before each stage (``gc.freeze``),
so a full collection walks only what the running stage made. The baseline, in the same
process kind, is the plain collector (``_runner.FREEZE_OLD_OBJECTS = False``). Each run is a
fresh interpreter (the stages' imports are what the full collections walked), the two kinds
interleaved; the collector's pauses are timed through ``gc.callbacks``.

Usage: ``python benchmarks/bench_gc.py [DESIGN] [--pairs 4]`` (default design:
``designs/flagship.toml``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import gc, json, sys, time
pauses = {0: 0.0, 1: 0.0, 2: 0.0}
counts = {0: 0, 1: 0, 2: 0}
start = []
def timer(phase, info):
    if phase == "start":
        start.append(time.perf_counter())
    else:
        g = info["generation"]
        pauses[g] += time.perf_counter() - start.pop()
        counts[g] += 1
gc.callbacks.append(timer)
from workbench import pipeline
from workbench.pipeline import _runner
_runner.FREEZE_OLD_OBJECTS = sys.argv[2] == "freeze"
design = pipeline.load_design(sys.argv[1])
for g in pauses:
    pauses[g], counts[g] = 0.0, 0
t0 = time.perf_counter()
records, checks, code = pipeline.run_stages(design)
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "pauses": pauses, "counts": counts, "code": code,
                  "checks": [[c.name, c.value] for c in checks]}))
"""


def one(design: str, kind: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, design, kind],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default=str(ROOT / "designs" / "flagship.toml"))
    ap.add_argument("--pairs", type=int, default=4)
    args = ap.parse_args(argv)
    runs: dict[str, list[dict]] = {"plain": [], "freeze": []}
    for k in range(args.pairs):
        for kind in ("plain", "freeze") if k % 2 == 0 else ("freeze", "plain"):
            runs[kind].append(one(args.design, kind))
    print(
        f"{Path(args.design).name}: {args.pairs} interleaved pairs, each a fresh process; "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}"
    )
    print(f"{'collector':10s} {'pauses s (median)':>18} {'full pauses s':>14} {'full':>5} "
          f"{'stages wall s (median)':>23}")  # fmt: skip
    med = {}
    for kind, rs in runs.items():
        total = [sum(r["pauses"].values()) for r in rs]
        full = [r["pauses"]["2"] for r in rs]
        walls = [r["wall"] for r in rs]
        med[kind] = (statistics.median(total), statistics.median(walls))
        print(
            f"{kind:10s} {med[kind][0]:>18.3f} {statistics.median(full):>14.3f} "
            f"{rs[0]['counts']['2']:>5d} {med[kind][1]:>23.2f}"
        )
    pairs = [
        p / f
        for p, f in zip((r["wall"] for r in runs["plain"]), (r["wall"] for r in runs["freeze"]))
    ]
    print("stages wall, plain/freeze in each pair: " + " ".join(f"{x:.2f}" for x in pairs))
    same = all(r["checks"] == runs["plain"][0]["checks"] for rs in runs.values() for r in rs)
    print(
        f"ratio plain/freeze: pauses {med['plain'][0] / max(med['freeze'][0], 1e-9):.1f}x, "
        f"stages wall {med['plain'][1] / med['freeze'][1]:.2f}x; "
        f"pauses saved {med['plain'][0] - med['freeze'][0]:.3f} s; same checks: {same}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
