"""Stress the run folders: SIGKILL at random points, and many runs finishing together.

``python tools/stress_runs.py --kills 20 --concurrent 30`` (a few minutes on 2 cores) prints,
for the kills, whether the previous good run stayed intact after each and whether the next
run left only complete folders; for the races, every exit code and whether every run folder
reads back. The test suite runs smaller versions of both (tests/test_reliability.py).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))
from pipeline_toys import toy_text  # noqa: E402

from workbench.runs import load_run  # noqa: E402

CMD = [sys.executable, "-m", "workbench.cli", "run"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def kills(n: int, folder: Path) -> None:
    design = folder / "toy.toml"
    design.write_text(toy_text(), encoding="utf-8")
    out = folder / "out"
    subprocess.run(
        [*CMD, str(design), "--out", str(out)], env=ENV, check=True, stdout=subprocess.DEVNULL
    )
    intact = 0
    rng = np.random.default_rng(20)
    for delay in rng.uniform(0.2, 8.0, n):
        p = subprocess.Popen(
            [*CMD, str(design), "--out", str(out)],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        try:
            load_run(out / "toy-seed3")
            intact += 1
        except Exception as exc:  # noqa: BLE001 - reported, it is what is measured
            print(f"  after a kill at {delay:.2f} s the previous run does not read: {exc}")
    left = sorted(q.name for q in out.iterdir() if q.name != "toy-seed3")
    subprocess.run(
        [*CMD, str(design), "--out", str(out)], env=ENV, check=True, stdout=subprocess.DEVNULL
    )
    after = sorted(q.name for q in out.iterdir())
    print(
        f"kills: {n}; previous good run intact after {intact} of {n}; leftovers before the "
        f"next run: {len(left)}; after it: {after}"
    )


def races(n: int, folder: Path) -> None:
    out = folder / "race"
    procs = []
    for i in range(n):
        p = folder / f"r{i % 5}.toml"
        p.write_text(toy_text().replace('name = "toy"', f'name = "r{i % 5}"'), encoding="utf-8")
        procs.append(
            subprocess.Popen(
                [*CMD, str(p), "--out", str(out)],
                env=ENV,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
            )
        )
    codes = [p.wait() for p in procs]
    names = sorted(q.name for q in out.iterdir())
    ok = sum(1 for q in out.iterdir() if load_run(q))
    print(
        f"races: {n} runs of 5 designs at once; exit codes {sorted(set(codes))} "
        f"({codes.count(0)} × 0); folders {names}; {ok} read back complete"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--concurrent", type=int, default=30)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        kills(a.kills, Path(d))
        races(a.concurrent, Path(d))


if __name__ == "__main__":
    main()
