"""Loop functions of the flagship's loops: the cost the certificates stage adds for the report.

Cases, in one process, on the flagship's design plant G (11 states) with its full and
reduced controller, over the 400-frequency grid the stage saves:

(a) ``loop_functions``: the responses G(jω), K(jω) once, then S_o, T_o, S_i, T_i, K S_o,
    S_o G by batched 3×3 matrix algebra at every frequency (what the stage does);
(b) the baseline: each of the six closed loops built as a state-space system by
    python-control (``feedback``) and its frequency response evaluated;
(c) the two disturbance steps (``disturbance_steps``) over the stage's time grid;
(d) the whole addition to the stage (``_loops``: both controllers, peaks refined, steps).

Prints wall and CPU seconds (best of ``--repeat``) and the ratio (b)/(a), and checks that
(a) and (b) agree (largest relative difference of the singular values).  Not a test: the
numbers depend on the machine and its load; on a shared machine compare the CPU seconds.

Usage: ``python benchmarks/bench_loop_functions.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import control as ct
import numpy as np

from workbench import pipeline
from workbench.pipeline.kinds.hinf_loopsyn import _loops, disturbance_steps, loop_functions

DESIGN = Path(__file__).resolve().parents[1] / "designs" / "flagship.toml"


def _state_space_loops(G, K, w):
    """The baseline: six closed loops as state-space systems, then their responses."""
    G, K = ct.ss(G), ct.ss(K)
    ny, nu = G.noutputs, G.ninputs
    Io, Ii = ct.ss([], [], [], np.eye(ny)), ct.ss([], [], [], np.eye(nu))
    systems = {
        "S_out": ct.feedback(Io, G * K),
        "T_out": ct.feedback(G * K, Io),
        "S_in": ct.feedback(Ii, K * G),
        "T_in": ct.feedback(K * G, Ii),
        "KS": ct.feedback(K, G),
        "SG": ct.feedback(G, K),
    }
    out = {}
    for k, s in systems.items():
        r = np.moveaxis(np.asarray(s(1j * w, squeeze=False)), -1, 0)
        out[k] = np.linalg.svd(r, compute_uv=False).T
    return out


def _best(fn, repeat):
    wall, cpu, res = [], [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu), res


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    design = pipeline.load_design(DESIGN)
    stages = [s for s in pipeline.design_stages(design) if s.name != "verification"]
    records, _, _ = pipeline.run_stages(design, stages)
    res = {r.name: r.result for r in records}
    syn, red = res["hinf/synthesis"], res["hinf/reduction"]
    G, Kr = syn.G, red.K_reduced
    w = res["hinf/certificates"].loops["omega"]
    t = res["hinf/certificates"].loops["t"]
    print(
        f"flagship: G {G.nstates} states, K {red.full_order} → K_r {red.order}; {w.size} frequencies"
    )
    a = _best(lambda: loop_functions(G, Kr, w), args.repeat)
    b = _best(lambda: _state_space_loops(G, Kr, w), args.repeat)
    c = _best(lambda: disturbance_steps(G, Kr, t), args.repeat)
    d = _best(
        lambda: _loops(syn, red, design.controllers["hinf"].rate_hz), max(1, args.repeat // 2)
    )
    err = max(
        float(np.max(np.abs(a[2][k] - b[2][k]) / np.maximum(np.abs(b[2][k]), 1e-300))) for k in a[2]
    )
    rows = (
        ("(a) loop_functions, batched", a),
        ("(b) state-space closed loops (baseline)", b),
        ("(c) disturbance steps", c),
        ("(d) the stage's whole addition (_loops)", d),
    )
    print(f"{'case':44s} {'wall (s)':>9s} {'CPU (s)':>9s}")
    for name, (wall, cpu, _) in rows:
        print(f"{name:44s} {wall:9.4f} {cpu:9.4f}")
    print(f"ratio (b)/(a): wall {b[0] / a[0]:.1f}x, CPU {b[1] / a[1]:.1f}x")
    print(f"largest relative difference of the singular values, (a) against (b): {err:.1e}")


if __name__ == "__main__":
    main()
