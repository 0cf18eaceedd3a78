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

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...results import Result, live
from .._base import Bool, Num, Spec, VariantBase, field
from .._kinds import Kind, VariantStage, register

__all__ = ["CascadedPDSpec", "PIDSpec", "AdaptiveSpec", "GainsResult"]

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
    from ...results import Check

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
    tail = sim.t >= 0.75 * sim.t[-1]
    err = (sim.x[:, :, :3] - p_ref[None])[sim.ok][:, tail].mean(axis=(0, 1))
    out = []
    for i, axis in enumerate("xyz"):
        if w.force[i] == 0:
            continue
        dev = abs(err[i] - pred[i])
        tol = 0.1 * abs(pred[i]) + 0.005
        out.append(
            Check(
                f"static offset in {axis} = F/(m k_p)",
                "prediction",
                bool(dev <= tol),
                float(err[i]),
                float(pred[i]),
                "m",
                "==",
                fidelity,
                ctx.name,
                sname,
                f"measured mean offset {err[i]:.4g} m over the last quarter of the "
                f"flight; the linear loop predicts F/(m k_p) = {w.force[i]:g}/"
                f"({ctx.vehicle.mass:g}·{ctx.spec.kp_pos[i]:g}) = {pred[i]:.4g} m; "
                f"allowed difference {tol:.3g} m",
            )
        )
    return out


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
