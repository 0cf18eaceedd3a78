"""Kinds ``cascaded_pd`` (optionally with Razinkova adaptive wind terms) and ``pid``.

``cascaded_pd``: the cascaded position/attitude PD of
:class:`~workbench.controllers.CascadedPD`; with ``[controllers.<name>.adaptive]`` it
becomes :class:`~workbench.controllers.AdaptivePD`, whose adaptive terms
Ȧ = γ (r_T − r) on x and y remove the static error a constant wind force leaves;
γ = "auto" takes the analysed choice (largest decay rate inside the exact stability
region).  ``pid``: :class:`~workbench.controllers.pid.CascadedPID`, the same PD with
integral action on all three position axes.

One stage per variant, ``gains``: the gains, the linear-loop predictions (the PD's
static offset F/(m k_p) per newton of constant force) and, for the adaptive terms,
the γ analysis with its stability region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...results import Result, live
from .._base import Bool, Num, Spec, VariantBase, field
from .._kinds import Kind, VariantStage, register
from .._metrics import steady_checks

__all__ = [
    "CascadedPDSpec",
    "PIDSpec",
    "AdaptiveSpec",
    "GainsResult",
    "thrust_needed",
    "waypoint_times",
]

Vec3 = tuple[Num, Num, Num]


class AdaptiveSpec(Spec):
    """Razinkova adaptive terms on the horizontal position errors."""

    gamma: Literal["auto"] | Num | tuple[Num, Num] = field(
        "auto",
        unit="1/s³ (acceleration) or N m/(m s) (torque)",
        doc="adaptation gain, one or per axis (x, y); `auto`: the analysis' choice (largest "
        "decay rate inside the exact stability region)",
    )
    injection: Literal["acceleration", "torque"] = field(
        "acceleration",
        doc="where A enters: the desired acceleration, or a body torque as in the paper",
    )


class _PDGains(VariantBase):
    kp_pos: Vec3 = field((4.0, 4.0, 6.0), unit="1/s²", doc="position P gains (x, y, z)")
    kd_pos: Vec3 = field((3.0, 3.0, 4.0), unit="1/s", doc="position D gains")
    kp_att: Vec3 = field((625.0, 625.0, 64.0), unit="1/s²", doc="attitude P gains (φ, θ, ψ)")
    kd_att: Vec3 = field((35.0, 35.0, 12.8), unit="1/s", doc="attitude D gains")
    gyro_compensation: Bool = field(False, doc="add ω × Iω to the torque command")


class CascadedPDSpec(_PDGains):
    """A cascaded PD variant, with or without adaptive wind terms."""

    kind: Literal["cascaded_pd"]
    adaptive: AdaptiveSpec | None = field(None, doc="the adaptive terms; omitted: plain PD")


class PIDSpec(_PDGains):
    """A cascaded PID variant (integral action on the position errors)."""

    kind: Literal["pid"]
    ki_pos: Vec3 = field((1.0, 1.0, 1.0), unit="1/s³", doc="position I gains (x, y, z)")
    a_max: Num = field(3.0, gt=0, unit="m/s²", doc="anti-windup: largest integral acceleration")


@dataclass(frozen=True, eq=False)
class GainsResult(Result):
    """Stage ``<variant>/gains``."""

    kind: str
    rate_hz: float
    description: str
    gains: tuple  # ({name, value, unit}, ...)
    static_offset_per_newton: tuple  # m per N of constant force, (x, y, z); 0 with integral
    adaptive: dict | None
    scenarios: tuple = ()  # per scenario: waypoint arrivals and the thrust the flight needs
    controller: Any = live()


def _pd_kwargs(spec) -> dict:
    return dict(
        kp_pos=spec.kp_pos,
        kd_pos=spec.kd_pos,
        kp_att=spec.kp_att,
        kd_att=spec.kd_att,
        rate_hz=spec.rate_hz,
        gyro_compensation=spec.gyro_compensation,
    )


def waypoint_times(reference) -> tuple:
    """Times at which a reference arrives at rest at a waypoint (its goal included).

    Parameters
    ----------
    reference : a reference model of the design (``bang_bang``, ``circle``,
        ``min_jerk`` or ``waypoints``; other kinds have none)

    Returns
    -------
    tuple of float, s

    Examples
    --------
    >>> from workbench.pipeline._spec import CircleReference
    >>> waypoint_times(CircleReference())  # 5 s legs, 2 s dwell
    (5.0, 12.0, 19.0, 26.0)
    """
    from .. import _scenarios as sc

    if reference.kind == "bang_bang":
        return (float(reference.at + sc._bang_bang(reference)[1]),)
    if reference.kind == "circle":
        starts, dur, _ = sc._circle_legs(reference)
        return tuple(float(a + d) for a, d in zip(starts, dur))
    if reference.kind in ("min_jerk", "waypoints"):
        dur = np.asarray(reference.durations, float)
        stop = getattr(reference, "stop", 0.0)
        starts = np.concatenate([[0.0], np.cumsum(dur + stop)[:-1]])
        return tuple(float(a + d) for a, d in zip(starts, dur))
    return ()


def _force(scenario, t: np.ndarray) -> np.ndarray:
    """(T, 3) world-frame force on the body, N: the constant wind force and the force
    profiles (gusts and drag from the wind velocity are not included)."""
    f = np.tile(np.asarray(scenario.wind.force, float), (t.size, 1))
    for d in scenario.disturbances:
        if d.kind != "force":
            continue
        on = (t >= d.start)[:, None]
        wave = np.sin(2.0 * np.pi * d.frequency * (t - d.start))[:, None]
        f += on * (np.asarray(d.offset, float) + np.asarray(d.amplitude, float) * wave)
    return f


def thrust_needed(ctx, scenario) -> dict:
    """The thrust a flight of ``scenario`` needs against what the rotors give.

    To follow the reference acceleration a(t) against the force F(t) the thrust vector
    must be m (a + g e_z) − F; its largest norm over the flight (on a 5 ms grid, coarser
    for flights over 100 s) is set against Σ k_F ω_max² of the rotors.  The wind alone (the
    vehicle holding still) needs
    m √(g² + (|F_xy|/m)²) for the largest horizontal force.

    Parameters
    ----------
    ctx : VariantContext
    scenario : ScenarioSpec

    Returns
    -------
    dict
        ``needed`` and ``wind_only`` (N), ``available`` (N), ``fraction`` (needed /
        available), ``tilt_deg`` (tilt of the thrust at the worst time), ``t_worst`` (s),
        ``feasible`` and an ``explanation``.

    Examples
    --------
    Table II case 4 of the Crazyflie wind study, 0.5 sin t N: 101 % of the rotors' thrust
    from the wind alone.

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(
    ...     Path(wb.__file__).parents[1] / "designs" / "crazyflie_table2.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> ctx = pipeline.variant_context(design, "pd", veh, pipeline.build_model(design, veh))
    >>> th = thrust_needed(ctx, design.scenarios["case4"])
    >>> round(th["wind_only"], 4), round(th["available"], 4), th["feasible"]
    (0.5802, 0.575, False)
    """
    from .. import _scenarios as sc

    v = ctx.vehicle.vehicle
    m, g = float(v.mass), float(v.g)
    avail = float(sum(r.k_f * r.omega_max**2 for r in v.rotors))
    if v.thrust_cap is not None:
        avail = min(avail, float(v.thrust_cap))
    step = max(0.005, float(scenario.duration) / 20000)  # at most 20001 samples
    t = np.arange(0.0, float(scenario.duration) + 1e-9, step)
    f_ref = sc.reference_function(scenario, np.zeros(3))
    acc = np.array([f_ref(float(tt))[6:9] for tt in t])
    force = _force(scenario, t)
    vec = m * (acc + np.array([0.0, 0.0, g])) - force
    norm = np.linalg.norm(vec, axis=1)
    i = int(np.argmax(norm))
    fxy = float(np.linalg.norm(force[:, :2], axis=1).max())
    wind_only = m * math.sqrt(g**2 + (fxy / m) ** 2)
    tilt = math.degrees(math.atan2(float(np.linalg.norm(vec[i, :2])), float(vec[i, 2])))
    needed = float(norm[i])
    ok = needed <= avail
    expl = (
        f"needs up to {needed:.4g} N of thrust (t = {t[i]:.2f} s, tilt {tilt:.1f}°) of the "
        f"{avail:.4g} N the rotors give: {100 * needed / avail:.0f} %"
        + ("" if ok else ", physically impossible to follow")
        + f"; the wind alone needs {wind_only:.4g} N ({100 * wind_only / avail:.0f} %)"
    )
    return {
        "needed": needed,
        "wind_only": float(wind_only),
        "available": avail,
        "fraction": needed / avail,
        "tilt_deg": tilt,
        "t_worst": float(t[i]),
        "feasible": bool(ok),
        "explanation": expl,
    }


def _scenario_facts(ctx) -> tuple:
    out = []
    for sname, scen in ctx.design.scenarios.items():
        if scen.reference.kind == "attitude":
            continue
        th = thrust_needed(ctx, scen)
        out.append(
            {
                "scenario": sname,
                "reference": scen.reference.kind,
                "waypoint_times": list(waypoint_times(scen.reference)),
                "thrust": th,
            }
        )
    return tuple(out)


def build(ctx):
    """The controller of the variant (also what the simulator flies)."""
    from ...controllers import AdaptivePD, CascadedPD
    from ...controllers.pid import CascadedPID

    spec, v = ctx.spec, ctx.vehicle.vehicle
    if spec.kind == "pid":
        return CascadedPID(v, ki_pos=spec.ki_pos, a_max=spec.a_max, **_pd_kwargs(spec))
    if spec.adaptive is None:
        return CascadedPD(v, **_pd_kwargs(spec))
    return AdaptivePD(
        v, gamma=spec.adaptive.gamma, injection=spec.adaptive.injection, **_pd_kwargs(spec)
    )


def gains(ctx) -> GainsResult:
    """The gains, the linear predictions and (adaptive) the γ analysis of the variant."""
    spec = ctx.spec
    ctl = build(ctx)
    m = float(ctx.vehicle.mass)
    rows = []
    for name, unit in (
        ("kp_pos", "1/s²"),
        ("kd_pos", "1/s"),
        ("kp_att", "1/s²"),
        ("kd_att", "1/s"),
    ):
        rows.append({"name": name, "value": list(getattr(spec, name)), "unit": unit})
    if spec.kind == "pid":
        rows.append({"name": "ki_pos", "value": list(spec.ki_pos), "unit": "1/s³"})
        offset = (0.0, 0.0, 0.0)
        desc = (
            f"cascaded PID at {spec.rate_hz:g} Hz: integral action on x, y, z (clamped at "
            f"{spec.a_max:g} m/s²)"
        )
    else:
        # the linear outer loop at rest: 0 = −k_p e m + F, so e = F/(m k_p) per axis
        offset = tuple(1.0 / (m * k) for k in spec.kp_pos)
        desc = f"cascaded PD at {spec.rate_hz:g} Hz"
    adaptive = None
    if spec.kind == "cascaded_pd" and spec.adaptive is not None:
        offset = (0.0, 0.0, offset[2])
        analysis = []
        for axis, a in zip("xy", ctl.analysis):
            hi = max((h for lo, h in a.region if lo < a.gamma < h), default=float("nan"))
            analysis.append(
                {
                    "axis": axis,
                    "gamma": float(a.gamma),
                    "gamma_max": float(hi),
                    "decay_rate": float(a.decay_rate),
                    "gain_margin": float(a.gain_margin),
                    "stable": bool(a.contains(a.gamma)),
                    "explanation": (
                        f"{axis}: γ = {a.gamma:.4g} "
                        + ("inside" if a.contains(a.gamma) else "OUTSIDE")
                        + f" the stable region (0, {hi:.4g}); linear decay "
                        f"rate {a.decay_rate:.3g} 1/s, γ may grow "
                        f"×{a.gain_margin:.3g}"
                    ),
                }
            )
        adaptive = {
            "injection": spec.adaptive.injection,
            "gamma": [float(g) for g in np.asarray(ctl.gamma, float)],
            "gamma_choice": "auto" if spec.adaptive.gamma == "auto" else "given",
            "analysis": analysis,
        }
        desc += (
            f" + Razinkova adaptive terms on x and y ({spec.adaptive.injection} "
            f"injection, γ = "
            + ", ".join(f"{g:.4g}" for g in ctl.gamma)
            + (", the analysed choice" if spec.adaptive.gamma == "auto" else "")
            + ")"
        )
    return GainsResult(
        kind=spec.kind,
        rate_hz=float(spec.rate_hz),
        description=desc,
        gains=tuple(rows),
        static_offset_per_newton=offset,
        adaptive=adaptive,
        scenarios=_scenario_facts(ctx),
        controller=ctl,
    )


def analyse(ctx, results, sname, scenario, fidelity, sim, p_ref) -> list:
    """The PD's static offset under a constant wind force against F/(m k_p), per axis.

    x and y act through the tilt of the thrust T = m g − F_z, so there the prediction is
    F g / (m k_p (g − F_z/m)); it is F/(m k_p) when F_z = 0.
    Only for plain PD variants in scenarios whose one steady force is ``wind.force``
    (turbulence is zero-mean; no mean wind, no other disturbance, no fault).  Measured:
    the mean over runs and over the last quarter of the flight of p − p_ref.  It must be
    within 10 % (plus 5 mm) of the prediction on every axis with a force.
    """
    if ctx.spec.kind != "cascaded_pd" or ctx.spec.adaptive is not None:
        return []
    w = scenario.wind
    if (
        not any(w.force)
        or any(w.mean)
        or scenario.disturbances
        or scenario.faults
        or not sim.ok.any()
    ):
        return []
    g = results["gains"]
    pred = np.asarray(w.force, float) * np.asarray(g.static_offset_per_newton, float)
    # x and y act through the tilt of a thrust that also carries F_z: T = m g − F_z
    grav = float(ctx.vehicle.vehicle.g)
    pred[:2] *= grav / (grav - w.force[2] / ctx.vehicle.mass)
    kp = ctx.spec.kp_pos
    return steady_checks(
        sim,
        sim.x[:, :, :3] - p_ref[None],
        pred,
        axes="xyz",
        name="static offset in {axis} = F/(m k_p)",
        unit="m",
        slack=0.005,
        fidelity=fidelity,
        variant=ctx.name,
        scenario=sname,
        explain=lambda i, v, tol: (
            f"measured mean offset {v:.4g} m over the last quarter of the flight; the linear "
            f"loop predicts F/(m k_p) = {w.force[i]:g}/({ctx.vehicle.mass:g}·{kp[i]:g}) = "
            f"{pred[i]:.4g} m; allowed difference {tol:.3g} m"
        ),
    )


def controller(ctx, results):
    """The controller the gains stage built (its γ analysis is not run again)."""
    return results["gains"].controller


def describe(ctx, results) -> str:
    return results["gains"].description


for _name, _cfg, _summary in (
    (
        "cascaded_pd",
        CascadedPDSpec,
        "Cascaded position/attitude PD, optionally with Razinkova adaptive wind terms "
        "(principled γ from the exact stability region).",
    ),
    ("pid", PIDSpec, "Cascaded position PID / attitude PD (integral action on x, y, z)."),
):
    register(
        Kind(
            name=_name,
            config=_cfg,
            summary=_summary,
            plants=("hover",),
            needs="a rotor vehicle without flaps, flown about hover; position references",
            stages=(VariantStage("gains", gains, (), "gains and linear predictions"),),
            controller=controller,
            describe=describe,
            analyse=analyse,
        )
    )
