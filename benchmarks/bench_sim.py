"""Simulator speed: workbench.sim against rotorpy and a plain-numpy floor.

Cases (10 s of closed-loop Crazyflie hover in wind unless noted):

(a) workbench, N = 1: 1 kHz RK4 physics, cascaded PD at 500 Hz (realistic fidelity: ZOH,
    motor lag, saturation, noisy sampled sensors), a steady wind force.
(b) the same for N = 1000 vehicles in one call.
(a'), (b') the same with Dryden turbulence on top (sampled at the controller rate).
(c) rotorpy 3.0 (if importable): its Crazyflie, SE3 controller and hover trajectory through
    ``rotorpy.simulate.simulate`` with the default loop of ``rotorpy.environments.Environment``
    (100 Hz; scipy ``solve_ivp`` per step), constant 1 m/s wind. rotorpy is an optional
    benchmark dependency (``pip install "workbench[bench]"``).
(d) a plain-numpy batched RK4 of the same rigid-body + motor-lag model with the same PD law
    (1 kHz physics, 500 Hz control), N = 1 and N = 1000: the floor a direct vectorised
    implementation gives.

(b2) (b) with the RK4 kernel spread over numba threads (``Model.step(parallel=True)``; the
    simulator's default is serial).
(b3) the N = 1000 vehicles of (b), same seeds, as two batches of 500 flown at once in two
    threads of this process (the numba kernels release the GIL); checked to end where (b) does.
(b10k) (b) for N = 10,000 (``--big-duration`` simulated seconds, one run).

Prints, per case, the wall time and the process CPU time (all threads) of the fastest of
``--repeat`` runs, vehicle-steps per second (vehicles × physics steps / time) from each,
the real-time factor (simulated time / wall time, per call) and the target ratios (from wall
time; on a shared machine the CPU-time figures are the steadier ones). JIT compilation is
excluded (a warm-up run first). Not a test: numbers depend on the machine and its load.

Usage: ``python benchmarks/bench_sim.py [--repeat 3] [--duration 10] [--big-duration 1]``
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import workbench.dynamics._model as _model
from workbench.controllers.pd import CascadedPD
from workbench.dynamics import Model
from workbench.dynamics.disturbances import ConstantWind, DrydenTurbulence
from workbench.sim import Fidelity, simulate, vehicle_seed
from workbench.vehicles import load


def best_of(fn, repeat):
    """((wall s, cpu s) of the fastest run, its output)."""
    best = None
    out = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        t = (time.perf_counter() - t0, time.process_time() - c0)
        if best is None or t[0] < best[0]:
            best = t
    return best, out


# ----------------------------------------------------------------------------- workbench
def workbench_case(n, duration, repeat, turbulence=False, threads=False):
    """((wall, cpu), vehicle-steps, (N, 3) positions at the end)."""
    saved = _model.PARALLEL_MIN_N
    _model.PARALLEL_MIN_N = 1 if threads else None
    try:
        return _workbench_case(n, duration, repeat, turbulence)
    finally:
        _model.PARALLEL_MIN_N = saved


def _workbench_case(n, duration, repeat, turbulence, split=1):
    cf = load("crazyflie21")
    model = Model(cf)

    def one(d, idx):
        wind = [ConstantWind([0.005, 0.0, 0.0])]
        if turbulence:
            wind.append(
                DrydenTurbulence([0.5, 0.5, 0.2], [20.0, 20.0, 5.0], airspeed=2.0, force_gain=0.01)
            )
        return simulate(
            model,
            CascadedPD(cf, rate_hz=500.0),
            model.hover_state(len(idx)),
            d,
            fidelity=Fidelity.realistic(),
            disturbances=wind,
            seed=1 if split == 1 else [vehicle_seed(1, i) for i in idx],
            decimate=10,
        )

    def run(d=duration):
        if split == 1:
            r = one(d, range(n))
            return r.outcome, r.x[:, -1, :3]
        # the same N vehicles (same seeds) as ``split`` batches flown at once in threads
        parts = np.array_split(np.arange(n), split)
        with ThreadPoolExecutor(split) as ex:
            rs = list(ex.map(lambda idx: one(d, idx), parts))
        return sum((r.outcome for r in rs), ()), np.concatenate([r.x[:, -1, :3] for r in rs])

    run(0.02)  # JIT warm-up (numba caches to disk as well)
    wall, (outcome, end) = best_of(run, repeat)
    assert all(o.value == "ok" for o in outcome), outcome[:3]
    return wall, n * int(round(duration / 1e-3)), end


def split_case(n, duration, repeat, split=2):
    """(b3): the N vehicles of (b) as ``split`` batches in threads of this process."""
    return _workbench_case(n, duration, repeat, False, split=split)


# ----------------------------------------------------------------------------- rotorpy
def rotorpy_case(duration, repeat):
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.estimators.nullestimator import NullEstimator
        from rotorpy.sensors.external_mocap import MotionCapture
        from rotorpy.sensors.imu import Imu
        from rotorpy.simulate import simulate as rp_simulate
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        from rotorpy.wind.default_winds import ConstantWind as RPWind
        from rotorpy.world import World
    except ImportError as exc:
        return None, f"rotorpy not importable ({exc}); pip install 'workbench[bench]'"
    sim_rate = 100  # rotorpy.environments.Environment default
    mocap_params = {  # Environment's default mocap
        "pos_noise_density": 0.0005 * np.ones(3),
        "vel_noise_density": 0.0010 * np.ones(3),
        "att_noise_density": 0.0005 * np.ones(3),
        "rate_noise_density": 0.0005 * np.ones(3),
        "vel_artifact_max": 5,
        "vel_artifact_prob": 0.001,
        "rate_artifact_max": 1,
        "rate_artifact_prob": 0.0002,
    }

    def run():
        veh = Multirotor(quad_params)
        out = rp_simulate(
            World.empty((-3, 3, -3, 3, -3, 3)),
            veh.initial_state,
            veh,
            SE3Control(quad_params),
            HoverTraj(),
            RPWind(1.0, 0.0, 0.0),
            Imu(p_BS=np.zeros(3), R_BS=np.eye(3), sampling_rate=sim_rate),
            MotionCapture(sampling_rate=sim_rate, mocap_params=mocap_params, with_artifacts=False),
            NullEstimator(),
            duration,
            1.0 / sim_rate,
            0.25,
            False,
            terminate=False,
        )
        return out

    wall, out = best_of(run, repeat)
    steps = len(out[0]) - 1
    return (wall, steps, sim_rate), str(out[-2])


# ----------------------------------------------------------------------------- numpy floor
class NumpyQuad:
    """The same physics as workbench.dynamics for a "+" quadrotor without drag terms other
    than k_r: rigid body (quaternion), first-order motors with clipping, wind force;
    batched numpy RK4."""

    def __init__(self, v):
        self.m, self.g = v.mass, v.g
        self.J = np.diag(v.inertia).copy()
        self.kr = np.asarray(v.k_r, float)
        self.pos = np.array([r.position for r in v.rotors])
        self.spin = np.array([r.spin for r in v.rotors], float)
        self.kf, self.km = v.rotors[0].k_f, v.rotors[0].k_m
        self.tau, self.wmax = v.rotors[0].tau_m, v.rotors[0].omega_max

    def rhs(self, x, u, wf):
        w = x[:, 13:17]
        c = np.clip(u, 0.0, self.wmax)
        f = self.kf * w * w
        T = f.sum(1)
        tau = np.stack(
            [f @ self.pos[:, 1], -(f @ self.pos[:, 0]), (self.km * w * w) @ self.spin], 1
        )
        qw, qx, qy, qz = x[:, 6], x[:, 7], x[:, 8], x[:, 9]
        zb = np.stack(
            [2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)], 1
        )
        acc = zb * (T / self.m)[:, None] + wf / self.m
        acc[:, 2] -= self.g
        p, q, r = x[:, 10], x[:, 11], x[:, 12]
        qd = 0.5 * np.stack(
            [
                -qx * p - qy * q - qz * r,
                qw * p + qy * r - qz * q,
                qw * q + qz * p - qx * r,
                qw * r + qx * q - qy * p,
            ],
            1,
        )
        om = x[:, 10:13]
        wd = (tau - np.cross(om, self.J * om) - self.kr * om) / self.J
        return np.concatenate([x[:, 3:6], acc, qd, wd, (c - w) / self.tau], 1)

    def step(self, x, u, dt, wf):
        k1 = self.rhs(x, u, wf)
        k2 = self.rhs(x + 0.5 * dt * k1, u, wf)
        k3 = self.rhs(x + 0.5 * dt * k2, u, wf)
        k4 = self.rhs(x + dt * k3, u, wf)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def numpy_pd(v, pd, x, Minv):
    """The cascaded PD of workbench.controllers.pd, vectorised in numpy (ref = origin)."""
    a = -pd.kd_pos * x[:, 3:6] - pd.kp_pos * x[:, 0:3]
    phid, thed = -a[:, 1] / v.g, a[:, 0] / v.g
    qw, qx, qy, qz = x[:, 6], x[:, 7], x[:, 8], x[:, 9]
    phi = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    the = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1, 1))
    psi = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    al = np.stack(
        [
            -pd.kp_att[0] * (phi - phid) - pd.kd_att[0] * x[:, 10],
            -pd.kp_att[1] * (the - thed) - pd.kd_att[1] * x[:, 11],
            -pd.kp_att[2] * psi - pd.kd_att[2] * x[:, 12],
        ],
        1,
    )
    W = np.column_stack([v.mass * (v.g + a[:, 2]), al * np.diag(v.inertia)])
    return np.sqrt(np.maximum(W @ Minv.T, 0.0))


def numpy_case(n, duration, repeat):
    v = load("crazyflie21")
    model, quad, pd = Model(v), NumpyQuad(v), CascadedPD(v)
    Minv = np.linalg.pinv(model.M)
    wf = np.tile([0.005, 0.0, 0.0], (n, 1))
    steps = int(round(duration / 1e-3))

    def run():
        x = model.hover_state(n)
        for k in range(steps):
            if k % 2 == 0:
                u = numpy_pd(v, pd, x, Minv)
            x = quad.step(x, u, 1e-3, wf)
        return x

    wall, x = best_of(run, repeat)
    return wall, n * steps, float(np.abs(x[:, :3]).max())


# ----------------------------------------------------------------------------- peak
#: floating-point operations of one RK4 vehicle-step of the realistic Crazyflie (four lagged,
#: saturated rotors, no translational drag), counted by hand from workbench/dynamics/_kernel.py:
#: per derivative 16 per rotor (motor lag, thrust, torques, rotor momentum), 39 for the rotation
#: matrix, 22 translational, 24 quaternion kinematics, 61 rotational (with the rotor gyroscopic
#: term) = 210; four derivatives, three stage updates (2 per state entry, 17 entries) and the
#: weighted sum (7 per entry)
FLOPS_PER_VEHICLE_STEP = 4 * 210 + 3 * 2 * 17 + 7 * 17


def dgemm_peak(n=1000, repeat=5):
    """Single-core dgemm rate, flop/s: best of ``repeat`` n x n products on one BLAS thread."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    with threadpool_limits(limits=1, user_api="blas"):
        a @ b
        best = min(best_of(lambda: a @ b, 1)[0][1] for _ in range(repeat))
    return 2.0 * n**3 / best


def bare_step(n=1000, steps=1000, repeat=5):
    """(median, best) CPU s of ``steps`` RK4 steps of N realistic Crazyflies, no controller."""
    from workbench.sim import _plant

    fid = Fidelity.realistic()
    model, _ = _plant.build_model(load("crazyflie21"), fid)
    env = _plant.make_env(model, n, fid)
    x, u = model.hover_state(n), model.hover_input(n)
    model.step(x, u, 1e-3, env, nsteps=2)
    cpu = []
    for _ in range(repeat):
        c0 = time.process_time()
        model.step(x, u, 1e-3, env, nsteps=steps)
        cpu.append(time.process_time() - c0)
    return float(np.median(cpu)), min(cpu)


# ----------------------------------------------------------------------------- report
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    ap.add_argument(
        "--numpy-duration",
        type=float,
        default=2.0,
        help="simulated seconds of the numpy floor (scaled)",
    )
    ap.add_argument(
        "--big-duration",
        type=float,
        default=1.0,
        help="simulated seconds of the N = 10,000 case (0 skips it)",
    )
    args = ap.parse_args(argv)
    T = args.duration
    rows = []

    ta, sa, _ = workbench_case(1, T, args.repeat)
    rows.append(("(a) workbench, N=1, realistic, 1 kHz / 500 Hz, steady wind", 1, T, ta, sa))
    tb, sb, end_b = workbench_case(1000, T, args.repeat)
    rows.append(("(b) workbench, N=1000, same", 1000, T, tb, sb))
    tb2, sb2, _ = workbench_case(1000, T, args.repeat, threads=True)
    rows.append(("(b2) as (b), RK4 kernel on numba threads", 1000, T, tb2, sb2))
    tb3, sb3, end3 = split_case(1000, T, args.repeat)
    rows.append(("(b3) as (b), two batches of 500 in two threads", 1000, T, tb3, sb3))
    ta2, sa2, _ = workbench_case(1, T, args.repeat, turbulence=True)
    rows.append(("(a') as (a) + Dryden turbulence sampled at 500 Hz", 1, T, ta2, sa2))
    tbt, sbt, _ = workbench_case(1000, T, args.repeat, turbulence=True)
    rows.append(("(b') as (b) + Dryden turbulence sampled at 500 Hz", 1000, T, tbt, sbt))
    if args.big_duration > 0:
        Tk = args.big_duration
        tk, sk, _ = workbench_case(10000, Tk, 1)
        rows.append(("(b10k) as (b), N=10000 (one run)", 10000, Tk, tk, sk))
    rp, status = rotorpy_case(T, args.repeat)
    if rp is not None:
        tc, sc, rate = rp
        rows.append((f"(c) rotorpy 3.0, N=1, Environment default {rate} Hz loop", 1, T, tc, sc))
    Td = args.numpy_duration
    td1, sd1, _ = numpy_case(1, Td, args.repeat)
    rows.append(("(d) numpy RK4 floor, N=1, 1 kHz / 500 Hz", 1, Td, td1, sd1))
    td, sd, _ = numpy_case(1000, Td, max(1, args.repeat - 2))
    rows.append(("(d) numpy RK4 floor, N=1000, same", 1000, Td, td, sd))

    print(
        f"{'case':58s} {'N':>5s} {'sim s':>6s} {'wall s':>8s} {'cpu s':>8s} "
        f"{'veh-steps/s':>11s} {'(per cpu s)':>11s} {'x real time':>11s}"
    )
    for name, n, sim_t, (wall, cpu), steps in rows:
        print(
            f"{name:58s} {n:5d} {sim_t:6.1f} {wall:8.3f} {cpu:8.3f} {steps / wall:11.3e} "
            f"{steps / cpu:11.3e} {sim_t / wall:11.1f}"
        )
    print()
    wa, wb, wb2 = ta[0], tb[0], tb2[0]
    va, vb, vb2 = sa / wa, sb / wb, sb2 / wb2
    print("targets (wall time):")
    print(
        f"  one vehicle >= 100x real time: (a) {T / wa:.0f}x  [{'met' if T / wa >= 100 else 'NOT met'}]"
        f"   (per CPU s: {T / ta[1]:.0f}x)"
    )
    print(
        f"  batch >= 5e6 vehicle-steps/s closed loop: (b) {vb:.2e} [{'met' if vb >= 5e6 else 'NOT met'}],"
        f" (b2) threads {vb2:.2e} [{'met' if vb2 >= 5e6 else 'NOT met'}],"
        f" (b3) two batches in threads {sb3 / tb3[0]:.2e} [{'met' if sb3 / tb3[0] >= 5e6 else 'NOT met'}]"
        f"   (per CPU s: {sb / tb[1]:.2e}, {sb2 / tb2[1]:.2e}, {sb3 / tb3[1]:.2e});"
        f" (b3) flies the vehicles of (b) exactly: {bool(np.array_equal(end_b, end3))};"
        f" (b3)/(b) wall {tb[0] / tb3[0]:.2f}x, load average {os.getloadavg()[0]:.1f}"
    )
    if rp is not None:
        vc = sc / tc[0]
        print(
            f"  >= 100x rotorpy per vehicle-step: N=1 {va / vc:.0f}x, N=1000 {vb / vc:.0f}x  "
            f"[{'met' if va / vc >= 100 else 'NOT met'}]  (rotorpy exit: {status}; rotorpy steps at "
            f"{rate} Hz, workbench at 1 kHz: per simulated second N=1 is {tc[0] / wa:.0f}x)"
        )
    else:
        print(f"  rotorpy: {status}")
    print(
        f"ratios to the numpy floor (wall): N=1 {va / (sd1 / td1[0]):.1f}x, "
        f"N=1000 {vb / (sd / td[0]):.1f}x"
    )
    peak = dgemm_peak()
    med, best = bare_step()
    rate = 1000 * 1000 / med
    print(
        f"bare RK4 step, N=1000, no controller: {rate:.2e} vehicle-steps per CPU s (median of 5; "
        f"best {1e6 / best:.2e}) x {FLOPS_PER_VEHICLE_STEP} flop = {rate * FLOPS_PER_VEHICLE_STEP / 1e9:.2f} "
        f"Gflop/s, {100 * rate * FLOPS_PER_VEHICLE_STEP / peak:.0f} % of this core's measured dgemm "
        f"peak {peak / 1e9:.1f} Gflop/s (1000 x 1000, one BLAS thread)"
    )


if __name__ == "__main__":
    main()
