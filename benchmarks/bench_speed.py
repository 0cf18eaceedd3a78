"""Speed at scale: the flagship scenario flown by thousands of vehicles in one process, and the
parts that make it (the rotor-failure controller kernel, the sensor noise, the batched ν-gap).

The flagship design (``designs/flagship.toml``: Bebop 2, rotor 4 lost, the H∞ loop-shaping
inner loop with its feedback-linearising law, altitude loop, priority clipping and force-rate
limit) is built through the pipeline (vehicle, model, synthesis, reduction; the certificates
are not needed to fly), and its ``recovery`` scenario (random attitudes and rates, 2 m/s wind
with Dryden turbulence) is flown at realistic fidelity for ``--duration`` s by N vehicles, in
chunks of ``--chunk`` vehicles per :func:`workbench.sim.simulate` call. Vehicle i uses the
seed ``vehicle_seed(seed, i)`` whatever the chunk, so the flights do not depend on the
chunking. Each chunk keeps only per-flight metrics (peak roll/pitch after 2 s, peak yaw-rate
error after 3 s), as a campaign does.

Cases, each in a fresh process (so its peak resident memory is its own):

* ``controller``: ``RotorFailureController.update`` per call at N = 1, 100, 1000: the compiled
  kernel against the NumPy reference path (the former implementation), same inputs.
* ``noise``: the sensor noise of a 5 s realistic flight (its rows, per vehicle) for N = 1000 and
  10,000: the counter-based stream against the former per-vehicle numpy generators with their
  (N, 1024, 3) buffer (set-up included), CPU time and the buffer's bytes.
* ``flights``: N = 1000, 10,000 (and ``--max-flights`` more, e.g. 100,000) flagship flights:
  wall and CPU time, per flight, vehicle-steps per CPU second, peak RSS. The baseline is the
  former configuration in the same process (reference controller path, per-vehicle numpy
  noise buffer) on the first N.
* ``certificates``: the flagship's certificate stage (Lyapunov and bounded-real LMIs, margins,
  loop functions) with Clarabel on one thread (``WORKBENCH_LMI_THREADS`` unset, the
  workbench's default) against Clarabel's own default of one thread per core
  (``WORKBENCH_LMI_THREADS=auto``), interleaved, median of 5; the certificate items of both.
* ``nugap``: ``reduce_controller(G, K, use_nugap=True)`` for the 19-state controller of the
  Crazyflie rotor-failure loop shaping (``workbench/synthesis/README.md``): the batched ν-gap
  against the per-frequency loop.

The machine these numbers come from may be shared: every case prints CPU time next to the
wall time (the CPU time moves much less with the load) and medians of repeats where repeated.

Usage: ``python benchmarks/bench_speed.py [--duration 5] [--chunk 1000] [--max-flights 10000]
[--cases controller noise flights certificates nugap]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- set-up
def flagship(duration: float):
    """(design, vehicle result, model result, variant context, variant results) of the flagship."""
    from workbench import pipeline

    design = pipeline.load_design(ROOT / "designs" / "flagship.toml")
    design = pipeline.with_changes(design, {"scenarios.recovery.duration": float(duration)})
    veh = pipeline.build_vehicle(design)
    model = pipeline.build_model(design, veh)
    ctx = pipeline.variant_context(design, "hinf", veh, model)
    vres = pipeline.run_variant(ctx)
    return design, veh, model, ctx, vres


class Flyer:
    """Fly the first N flights of the flagship's recovery scenario in chunks."""

    def __init__(self, duration: float):
        from workbench.pipeline import _scenarios as sc, _stages as st
        from workbench.pipeline._kinds import get_kind

        self.design, self.veh, self.model, self.ctx, self.vres = flagship(duration)
        self.scen = self.design.scenarios["recovery"]
        self.sim = self.design.simulation
        self.kind = get_kind(self.ctx.spec.kind)
        self.sensors = st._sensors(self.sim)
        self.fid = st._fidelity(self.design, "realistic")
        self.ref, _ = st._reference(self.design, self.model, self.scen)
        self.sc, self.st = sc, st
        self.duration = float(duration)

    def controller(self):
        return self.kind.controller(self.ctx, self.vres)

    def initial_states(self, n):
        from workbench.pipeline import with_changes

        d = with_changes(self.design, {"scenarios.recovery.initial_states.count": int(n)})
        scen = d.scenarios["recovery"]
        return self.sc.initial_states(self.sim.seed, scen, self.model.trim_state, self.model.r_bar)

    def fly(self, n, chunk, x0=None, compiled=True, threads=1):
        """Per-flight metrics (n, 2) and the physics steps flown; with ``threads`` > 1 the
        chunks are flown that many at a time in threads of this process (the numba kernels
        release the GIL)."""
        x0 = self.initial_states(n) if x0 is None else x0
        out = np.empty((n, 2))
        starts = list(range(0, n, chunk))

        def one(a):
            b = min(n, a + chunk)
            out[a:b] = self._chunk(a, b, x0, compiled)

        if threads > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(threads) as ex:
                list(ex.map(one, starts))
        else:
            for a in starts:
                one(a)
        steps = n * int(round(self.duration * self.sim.physics_hz))
        return out, steps

    def _chunk(self, a, b, x0, compiled):
        from workbench.sim import Bounds, simulate, vehicle_seed

        decimate = max(1, int(round(self.sim.physics_hz / self.sim.log_hz)))
        ctrl = self.controller()
        ctrl._compiled = compiled
        res = simulate(
            self.ctx.vehicle.sim_vehicle,
            ctrl,
            x0[a:b],
            self.duration,
            dt=1.0 / self.sim.physics_hz,
            fidelity=self.fid,
            ref=self.ref,
            disturbances=self.sc.disturbances(self.scen),
            faults=self.sc.faults(self.scen, self.model.failed_rotor),
            sensors=self.sensors,
            seed=[vehicle_seed(self.sim.seed, i) for i in range(a, b)],
            decimate=decimate,
            bounds=Bounds(box_lo=(-self.sim.box,) * 3, box_hi=(self.sim.box,) * 3),
        )
        out = np.empty((b - a, 2))
        q = res.x[:, :, 6:10]
        tilt = np.arccos(np.clip(1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2), -1.0, 1.0))
        out[:, 0] = tilt[:, res.t >= 2.0].max(axis=1)
        out[:, 1] = np.abs(res.x[:, res.t >= 3.0, 12] - self.model.r_bar).max(axis=1)
        return out


def _peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


# ----------------------------------------------------------------------------- cases
def case_flights(args):
    """One N in this process: {n, wall, cpu, steps, rss_mb, metrics summary}."""
    import workbench.sim._engine as eng

    flyer = Flyer(args.duration)
    flyer.fly(4, 4)  # JIT (from the disk cache) and first-call set-up, not timed
    x0 = flyer.initial_states(args.n)
    legacy = args.legacy
    if legacy:
        eng._LEGACY_NOISE = True
    threads = int(args.threads[0])
    load = os.getloadavg()[0]
    sys0 = resource.getrusage(resource.RUSAGE_SELF).ru_stime
    wall, cpu, (m, steps) = _timed(
        lambda: flyer.fly(args.n, args.chunk, x0=x0, compiled=not legacy, threads=threads)
    )
    # kernel time (zeroing the pages of fresh histories, mostly): printed beside the CPU time
    system = resource.getrusage(resource.RUSAGE_SELF).ru_stime - sys0
    return {
        "sys": system,
        "n": args.n,
        "chunk": args.chunk,
        "legacy": legacy,
        "threads": threads,
        "load": load,
        "wall": wall,
        "cpu": cpu,
        "steps": steps,
        "rss_mb": _peak_rss_mb(),
        "max_tilt_after_2s": float(m[:, 0].max()),
        "max_yaw_rate_error_after_3s": float(m[:, 1].max()),
        "metrics_head": m[:3].tolist(),
    }


def case_controller(args):
    flyer = Flyer(args.duration)
    rows = []
    rng = np.random.default_rng(0)
    for n in (1, 100, 1000):
        x0 = flyer.initial_states(n)
        x0[:, 12] += rng.normal(0, 1, n)
        times = {}
        for compiled in (True, False):
            c = flyer.controller()
            c._compiled = compiled
            c.reset(n)
            c.update(0.0, x0, None)
            reps = 2000 if n == 1 else (300 if n == 100 else 60)
            samples = []
            for _ in range(5):
                c0 = time.process_time()
                for k in range(reps):
                    c.update(k * 0.002, x0, None)
                samples.append((time.process_time() - c0) / reps)
            times[compiled] = statistics.median(samples)
        rows.append((n, times[True], times[False]))
    return {"rows": rows}


def case_noise(args):
    import workbench.sim._engine as eng
    from workbench.sim._noise import NoiseStream, keys_from_seeds

    # rows a realistic flight draws: one per sensor group per sample it reads
    flyer = Flyer(args.duration)
    s = flyer.sensors
    hz = flyer.sim.physics_hz
    ctrl_hz = flyer.ctx.spec.rate_hz
    per_s = sum(min(r, ctrl_hz) for r in (s.position_hz, s.velocity_hz, s.attitude_hz, s.rate_hz))
    rows = int(per_s * args.duration)
    out = []
    for n in (1000, 10000):
        res = {}
        for legacy in (True, False):
            samples = []
            nbytes = 0
            for _ in range(3):
                _, per = eng._vehicle_seeds(1, n)
                c0 = time.process_time()
                seeds = [eng.child_seed(p, 0) for p in per]
                if legacy:
                    src = eng._NoiseBuffer([np.random.default_rng(q) for q in seeds], 3, 1024)
                    for _ in range(rows):
                        src.next()
                    nbytes = src.buf.nbytes
                else:
                    src = NoiseStream(keys_from_seeds(seeds), 3)
                    for _ in range(rows // 2):
                        src.take(2)
                    nbytes = src.buf.nbytes
                samples.append(time.process_time() - c0)
                del src
            res[legacy] = (statistics.median(samples), nbytes)
        out.append((n, rows, res[True], res[False]))
    return {"rows": out, "physics_hz": hz}


def case_nugap(args):
    sys.path.insert(0, str(ROOT / "tests" / "synthesis"))
    from syn_systems import rotor_plant

    import workbench.synthesis._margins as mg
    from workbench.synthesis import loopsyn, reduce_controller, target_loop

    G = rotor_plant(sigma=1)
    K = loopsyn(G, target_loop(60, 100, -20)).K
    reduce_controller(G, K, use_nugap=True)
    res = {}
    for name, ev in (("batched", mg._evals), ("loop", mg._evals_loop)):
        saved = mg._evals
        mg._evals = ev
        try:
            samples = [
                _timed(lambda: reduce_controller(G, K, use_nugap=True))
                for _ in range(3 if name == "batched" else 1)
            ]
        finally:
            mg._evals = saved
        wall = statistics.median(s[0] for s in samples)
        cpu = statistics.median(s[1] for s in samples)
        tab = samples[-1][2]
        res[name] = (wall, cpu, tab.chosen_order, [r.nugap for r in tab.rows])
    diff = float(
        np.nanmax(np.abs(np.array(res["batched"][3], float) - np.array(res["loop"][3], float)))
    )
    return {"states": K.nstates, "res": {k: v[:3] for k, v in res.items()}, "max_nugap_diff": diff}


def case_certificates(args):
    from workbench.pipeline.kinds import hinf_loopsyn as H

    design, veh, model, ctx, vres = flagship(args.duration)
    syn, red = vres["synthesis"], vres["reduction"]
    H.certify(ctx, syn, red)  # cvxpy's and Clarabel's first-call costs out of the way
    samples = {"1": [], "auto": []}
    items = {}
    for _ in range(5):
        for setting in samples:
            if setting == "1":
                os.environ.pop("WORKBENCH_LMI_THREADS", None)
            else:
                os.environ["WORKBENCH_LMI_THREADS"] = setting
            wall, cpu, res = _timed(lambda: H.certify(ctx, syn, red))
            samples[setting].append((wall, cpu))
            items[setting] = [(i["name"], i["value"], bool(i["verdict"])) for i in res.items]
    med = {
        k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for k, v in samples.items()
    }
    os.environ.pop("WORKBENCH_LMI_THREADS", None)
    return {
        "median": med,
        "same": items["1"] == items["auto"],
        "cores": os.cpu_count(),
        "python_beside_solve": _python_beside(lambda: H.certify(ctx, syn, red)),
    }


def _python_beside(work, seconds=0.5):
    """How fast a pure-Python loop runs while ``work()`` runs in another thread, as a fraction
    of its speed alone (1: ``work`` leaves the interpreter lock free; near 0: it holds it)."""
    import threading

    def spin(stop):
        k, t0 = 0, time.perf_counter()
        while not stop():
            k += 1
        return k / (time.perf_counter() - t0)

    t_end = time.perf_counter() + seconds
    alone = spin(lambda: time.perf_counter() > t_end)
    th = threading.Thread(target=work)
    th.start()
    beside = spin(lambda: not th.is_alive())
    th.join()
    return beside / alone


CASES = {
    "flights": case_flights,
    "controller": case_controller,
    "noise": case_noise,
    "certificates": case_certificates,
    "nugap": case_nugap,
}


def _subprocess(case, args, before=None, **extra):
    """Run a case in a fresh process; with ``before``, on the checkout at that path (its
    ``workbench`` first on the path), this script's own driver code."""
    cmd = [sys.executable, __file__, "--run-case", case, "--duration", str(args.duration)]
    cmd += ["--chunk", str(extra.get("chunk", args.chunk))]
    for k, v in extra.items():
        if k == "chunk":
            continue
        cmd += [f"--{k}"] if v is True else ([] if v is False else [f"--{k}", str(v)])
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    if before is not None:
        env["PYTHONPATH"] = str(Path(before).resolve())
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"case {case} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- report
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per flight")
    ap.add_argument("--chunk", type=int, default=1000, help="vehicles per simulate call")
    ap.add_argument("--max-flights", type=int, default=10000)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--run-case", choices=list(CASES), help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument("--legacy", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1, 2],
        help="flights: chunks flown this many at a time in threads of one process",
    )
    ap.add_argument(
        "--before",
        metavar="PATH",
        help="flights: also fly N = 1000 on the checkout at PATH (e.g. a git worktree of an "
        "older commit) as the baseline of the per-flight cost, in --pairs interleaved pairs",
    )
    ap.add_argument("--pairs", type=int, default=3, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.run_case:
        print(json.dumps(CASES[args.run_case](args)))
        return 0
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start "
        f"(a shared machine: compare CPU times); BLAS threads 1"
    )
    if "controller" in args.cases:
        r = _subprocess("controller", args)
        print("\nRotorFailureController.update, per call (CPU, median of 5)")
        print(f"{'N':>6} {'kernel us':>10} {'reference us':>13} {'ratio':>7}")
        for n, tk, tr in r["rows"]:
            print(f"{n:>6} {tk * 1e6:>10.1f} {tr * 1e6:>13.1f} {tr / tk:>7.1f}")
    if "noise" in args.cases:
        r = _subprocess("noise", args)
        print(
            f"\nsensor noise of one {args.duration:g} s flight (CPU, median of 3; set-up included)"
        )
        print(
            f"{'N':>6} {'rows':>6} {'numpy buffer s':>15} {'buffer MB':>10} "
            f"{'counter-based s':>16} {'buffer MB':>10} {'ratio':>6}"
        )
        for n, rows, (tl, bl), (tn, bn) in r["rows"]:
            print(
                f"{n:>6} {rows:>6} {tl:>15.3f} {bl / 1e6:>10.1f} {tn:>16.3f} {bn / 1e6:>10.2f} "
                f"{tl / tn:>6.2f}"
            )
    if "flights" in args.cases:
        print(
            f"\nflagship recovery flights, {args.duration:g} s, realistic, chunks of {args.chunk} "
            "(each N in a fresh process)"
        )
        print(
            f"{'N':>7} {'config':>12} {'threads':>7} {'load':>5} {'wall s':>8} {'cpu s':>8} "
            f"{'cpu ms/flight':>14} {'wall ms/flight':>15} {'veh-steps/cpu s':>16} {'peak RSS MB':>12}"
            f" {'sys s':>6}"
        )
        base = _subprocess("flights", args, n=1000, legacy=True, threads=1)
        base["config"] = "former"
        rows = [base]
        before = None
        if args.before:
            # interleaved pairs (before, now), so that both see the same load on average
            pairs = []
            for _ in range(args.pairs):
                pb = _subprocess("flights", args, before=args.before, n=1000, threads=1)
                pn = _subprocess("flights", args, n=1000, threads=1)
                pb["config"], pn["config"] = "before", "now (pair)"
                pairs.append((pb, pn))
                rows += [pb, pn]
            before = pairs
        ns = [1000, 10000] + ([args.max_flights] if args.max_flights > 10000 else [])
        for th in args.threads:
            for n in ns:
                if n > args.max_flights:
                    continue
                r = _subprocess("flights", args, n=n, threads=th)
                r["config"] = "now"
                rows.append(r)
        for r in rows:
            print(
                f"{r['n']:>7} {r['config']:>12} {r.get('threads', 1):>7} {r.get('load', 0):>5.1f} "
                f"{r['wall']:>8.2f} {r['cpu']:>8.2f} {1e3 * r['cpu'] / r['n']:>14.3f} "
                f"{1e3 * r['wall'] / r['n']:>15.3f} {r['steps'] / r['cpu']:>16.3e} {r['rss_mb']:>12.0f}"
                f" {r.get('sys', float('nan')):>6.2f}"
            )
        now = [r for r in rows if r["config"] == "now"]  # the pairs' "now" rows are apart
        one = [r for r in now if r["threads"] == 1] or now
        same = base["metrics_head"] == now[0]["metrics_head"]
        per = [r["cpu"] / r["n"] for r in one]
        print(
            f"ratio former/now at N = 1000 (CPU): {base['cpu'] / one[0]['cpu']:.2f}x; "
            f"per-flight CPU cost from N = {one[0]['n']} to {one[-1]['n']}: "
            f"{per[-1] / per[0]:.2f}x (flat within 20 %: {'yes' if abs(per[-1] / per[0] - 1) <= 0.2 else 'no'})"
        )
        if before is not None:
            cb = statistics.median(p[0]["cpu"] for p in before)
            cn = statistics.median(p[1]["cpu"] for p in before)
            each = ", ".join(f"{p[0]['cpu'] / p[1]['cpu']:.2f}" for p in before)
            print(
                f"ratio before/now at N = 1000, one thread, {len(before)} interleaved pairs (median "
                f"CPU): {cb / cn:.2f}x (pairs: {each}); same metrics: "
                f"{all(p[0]['metrics_head'] == p[1]['metrics_head'] for p in before)}"
            )
        big_n = max(r["n"] for r in now)  # several chunks, so that threads have work to share
        for th in args.threads:
            t1 = [r for r in now if r["threads"] == 1 and r["n"] == big_n]
            tk = [r for r in now if r["threads"] == th and r["n"] == big_n]
            if th > 1 and t1 and tk:
                print(
                    f"{th} threads against 1 at N = {big_n}: wall {t1[0]['wall'] / tk[0]['wall']:.2f}x, "
                    f"CPU {tk[0]['cpu'] / t1[0]['cpu']:.2f}x the one-thread CPU; same metrics: "
                    f"{t1[0]['metrics_head'] == tk[0]['metrics_head']}"
                )
        for b in (r for r in now if r["n"] == 10000):
            print(
                f"10,000 flights, {b['threads']} thread(s): {b['wall']:.1f} s wall, {b['cpu']:.1f} s "
                f"CPU (target <= 15 s wall), peak RSS {b['rss_mb']:.0f} MB (target <= 1024 MB), "
                f"load average {b['load']:.1f} at its start"
            )
        print(
            f"first flights' metrics identical in both configurations: {same} "
            "(different noise streams: the former draws from numpy generators)"
        )
    if "certificates" in args.cases:
        r = _subprocess("certificates", args)
        (w1, c1), (wa, ca) = r["median"]["1"], r["median"]["auto"]
        print(
            "\nflagship certificates stage (wall / CPU, median of 5 interleaved, after a first call)"
        )
        print(f"  Clarabel on 1 thread (the default): {w1:.3f} s / {c1:.3f} s")
        print(f"  Clarabel's own default ({r['cores']} threads): {wa:.3f} s / {ca:.3f} s")
        print(
            f"  ratio default/one thread: CPU {ca / c1:.2f}x, wall {wa / w1:.2f}x; the same "
            f"certificate values and verdicts: {r['same']}"
        )
        print(
            f"  a Python loop in another thread runs at {r['python_beside_solve']:.2f} of its "
            "speed alone while the stage runs (1 would leave the interpreter lock free): the "
            "reason the pipeline runs the stage in a forked copy"
        )
    if "nugap" in args.cases:
        r = _subprocess("nugap", args)
        (wb, cb, ob), (wl, cl, ol) = r["res"]["batched"], r["res"]["loop"]
        print(
            f"\nreduce_controller(G, K, use_nugap=True), K with {r['states']} states "
            "(wall / CPU, median of 3 for the batched ν-gap)"
        )
        print(f"  batched ν-gap: {wb:.3f} s / {cb:.3f} s, chosen order {ob}")
        print(f"  per-frequency loop: {wl:.3f} s / {cl:.3f} s, chosen order {ol}")
        print(
            f"  ratio loop/batched (CPU) {cl / cb:.1f}x; largest ν-gap difference "
            f"{r['max_nugap_diff']:.1e}; target <= 1 s: {'met' if wb <= 1.0 else 'NOT met (wall)'}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
