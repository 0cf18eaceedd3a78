"""Interim demo: a short closed-loop Crazyflie simulation with a readable summary.

``python -m workbench.demo`` (the ``make demo`` target until the design pipeline exists):
the cascaded PD controller (docs/studies/crazyflie_wind_and_rotor_failure.md) flies a
Crazyflie 2.1 from hover at the origin to a point 0.5 m forward, 0.3 m left, 1 m up with a
30° yaw, in a steady wind force and Dryden turbulence, at both fidelity levels, then 100 vehicles from scattered starts at realistic fidelity in
one batched call.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .controllers.pd import CascadedPD
from .dynamics import Model
from .dynamics.disturbances import ConstantWind, DrydenTurbulence
from .sim import Fidelity, simulate
from .vehicles import load

__all__ = ["main"]

TARGET = np.array([0.5, 0.3, 1.0, np.deg2rad(30.0)])  # x, y, z m, yaw rad


def _wind():
    return [
        ConstantWind([0.003, -0.002, 0.0]),
        DrydenTurbulence([0.5, 0.5, 0.2], [20.0, 20.0, 5.0], airspeed=2.0, force_gain=0.01),
    ]


def _row(name, r, wall):
    i = 0
    err = r.x[i, -1, :3] - TARGET[:3]
    ts = r.settling_time(2, TARGET[2], tol=0.05)[i]
    os_ = 100 * r.overshoot(2, TARGET[2])[i]
    tilt = np.rad2deg(np.abs(r.euler()[i, :, :2]).max())
    return (
        f"  {name:10s} {str(r.outcome[i]):9s} {1000 * np.linalg.norm(err):9.1f} "
        f"{1000 * r.rms_error(t0=4.0)[i]:9.1f} {ts:9.2f} {os_:9.1f} {tilt:9.1f} "
        f"{100 * r.saturated_fraction()[i]:7.1f} {r.t[-1] / wall:8.0f}x"
    )


def main(argv=None) -> int:
    """Run the demo and print its summary; returns 0 when every vehicle ran to the end."""
    cf = load("crazyflie21")
    model = Model(cf)
    duration = 6.0
    print("workbench demo: Crazyflie 2.1, cascaded PD (Crazyflie study, eqs. 6-9)")
    print(
        f"  hover at the origin -> x, y, z = {TARGET[:3].tolist()} m, yaw 30 deg, "
        f"{duration:g} s, steady wind + Dryden turbulence"
    )
    print("  physics RK4 at 1 kHz; PD at 500 Hz (realistic) or every step (ideal)\n")
    print(
        f"  {'fidelity':10s} {'outcome':9s} {'final mm':>9s} {'rms mm':>9s} {'t_s(z) s':>9s} "
        f"{'OS(z) %':>9s} {'tilt deg':>9s} {'sat %':>7s} {'speed':>9s}"
    )
    simulate(model, CascadedPD(cf), model.hover_state(1), 0.01, fidelity="realistic")  # JIT warm-up
    ok = True
    for fid in (Fidelity.ideal(), Fidelity.realistic()):
        t0 = time.perf_counter()
        r = simulate(
            model,
            CascadedPD(cf),
            model.hover_state(1),
            duration,
            fidelity=fid,
            ref=TARGET,
            disturbances=_wind(),
            seed=1,
            decimate=10,
        )
        print(_row(fid.name, r, time.perf_counter() - t0))
        ok &= bool(r.ok.all())
    print("  (final: distance to the target at the end; rms: position error after t = 4 s;")
    print("   t_s: 5 % settling time of z; OS: overshoot of z; speed: simulated / wall time)\n")

    n = 100
    rng = np.random.default_rng(7)
    x0 = model.hover_state(n)
    x0[:, :3] += rng.uniform(-0.2, 0.2, (n, 3))
    print(
        f"  {n} vehicles, realistic fidelity, one call: start within ±0.2 m of the origin, "
        f"independent turbulence and sensor noise per vehicle:"
    )
    t0 = time.perf_counter()
    r = simulate(
        model,
        CascadedPD(cf),
        x0,
        duration,
        fidelity="realistic",
        ref=TARGET,
        disturbances=_wind(),
        seed=2,
        decimate=10,
    )
    wall = time.perf_counter() - t0
    d = r.to_dict()
    err = r.rms_error(t0=4.0) * 1000
    print(
        f"    outcomes {d['outcomes']}; rms error after 4 s: median {np.median(err):.1f} mm, "
        f"worst {err.max():.1f} mm; {n * r.info['physics_steps'] / wall:.2e} vehicle-steps/s"
    )
    print("  (the PD has no integral action: the steady wind leaves a few cm of offset)")
    ok &= bool(r.ok.all())
    print("\nall vehicles ran to the end" if ok else "\nsome vehicles did not run to the end")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
