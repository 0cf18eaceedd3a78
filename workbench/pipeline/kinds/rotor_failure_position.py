"""Kind ``rotor_failure_position``: the H∞ loop-shaping inner loop of a quadrotor that has lost
a rotor, plus an outer position loop (PD, optionally Razinkova's adaptive wind terms) acting
through the tilt of the spinning vehicle.

Stages per variant: the three of ``hinf_loopsyn`` (``synthesis``, ``reduction``,
``certificates``, the same functions) and ``outer_loop``: the closed inner loop's world-frame
tilt response P_w(s) and its low-order fit, the γ analysis on the reduced outer loop (double
integrator × fit, largest decay rate inside the exact stability interval, as the hover PD's
"auto"), the eigenvalue check of the full linear closed loop at that γ (time-invariant in the
frame that spins with the body) on the design plant and on the bare plant that ideal fidelity
flies (no motor lag, no delay), the PD's static offset per newton and the tilt the vehicle
needs against each scenario's steady wind.  Flown as
:class:`~workbench.controllers.rotor_failure_position.RotorFailurePositionController`
around the inner loop that ``hinf_loopsyn`` flies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...results import Check, Result, live
from .._base import Int, Num, Spec, field
from .._kinds import Kind, VariantStage, register
from .._metrics import steady_checks
from . import hinf_loopsyn as _hinf

__all__ = ["RotorFailurePositionSpec", "PositionLoopSpec", "OuterLoopResult"]


class AdaptiveGammaSpec(Spec):
    """Razinkova adaptive terms on the horizontal position errors (acceleration injection)."""

    gamma: Literal["auto"] | Num = field(
        "auto",
        unit="1/s³",
        doc="adaptation gain on x and y; `auto`: the largest decay rate inside the stability "
        "interval of the outer loop on the reduced inner loop",
    )


class PositionLoopSpec(Spec):
    """The outer position loop around the rotor-failure inner loop."""

    kp: Num = field(2.0, gt=0, unit="1/s²", doc="horizontal position P gain")
    kd: Num = field(2.5, gt=0, unit="1/s", doc="horizontal velocity D gain")
    tilt_max: Num = field(0.35, gt=0, lt=1.5, unit="rad", doc="largest commanded tilt")
    adaptive: AdaptiveGammaSpec | None = field(None, doc="the adaptive terms; omitted: PD only")
    fit_order: Int = field(
        2, ge=1, le=6, doc="poles of the complex-coefficient fit of the world-frame tilt response"
    )
    fit_band: Num = field(
        15.0, gt=0, unit="rad/s", doc="the fit covers world-frame frequencies |ω| ≤ fit_band"
    )
    tilt_feedback: Num = field(
        0.0,
        ge=0,
        doc="k_a: the tilt command is a_des + k_a (a_des − a_meas), a_meas the horizontal "
        "acceleration of the measured thrust axis; the world-frame tilt response becomes "
        "(1 + k_a) P_w/(1 + k_a P_w)",
    )


class RotorFailurePositionSpec(_hinf.HinfLoopsynSpec):
    """An H∞ inner loop after a rotor failure with an outer position loop."""

    kind: Literal["rotor_failure_position"]  # type: ignore[assignment]
    position: PositionLoopSpec = field(PositionLoopSpec, doc="the outer position loop")


@dataclass(frozen=True, eq=False)
class OuterLoopResult(Result):
    """Stage ``<variant>/outer_loop``."""

    kp: float
    kd: float
    gamma: float
    adaptive: bool
    gamma_choice: str
    fit_order: int
    fit_max_error: float
    fit_poles: tuple
    q_max: float
    region: tuple
    decay_rate: float
    gain_margin: float
    full_abscissa: float
    full_region: tuple
    rotation_margin: tuple  # (δ_lo, δ_hi) rad of tilt-command rotation, full loop at γ
    delay_rotation: float  # r̄ / rate_hz: what a one-sample computation delay gives, rad
    static_offset_per_newton: float
    wind: tuple  # per scenario: force, tilt needed, offset predicted
    description: str
    omega: np.ndarray
    p_world: np.ndarray  # (2, m): |P_w|, phase (deg)
    p_fit: np.ndarray  # (2, m)
    check_list: tuple = live(())
    analysis: Any = live()
    # the same full loop on the plant without motor lag and delay (what ideal fidelity flies):
    # max Re λ, 1/s, and its rotation margin (NaN, () when the design plant has no actuators)
    ideal_abscissa: float = math.nan
    ideal_rotation_margin: tuple = ()
    tilt_feedback: float = 0.0  # k_a

    def checks(self) -> tuple:
        return self.check_list


def _drag(ctx) -> float:
    v = ctx.vehicle.vehicle
    return float(np.asarray(getattr(v, "drag", np.zeros(3)), float)[0]) / float(v.mass)


def _loop_matrix(ctx, plant, K, gamma, *, adaptive=True, rotation=0.0):
    """:func:`~workbench.controllers.rotor_failure_position.full_loop_matrix` of this variant's
    outer loop (its gains and tilt feedback) around ``plant`` and K; without ``adaptive`` the
    two adaptive states are dropped (with γ = 0 their eigenvalues sit on the axis at ±j r̄)."""
    from ...controllers import rotor_failure_position as rp

    pos, rf = ctx.spec.position, ctx.model.linear
    A = rp.full_loop_matrix(
        plant,
        K,
        rf.r_bar,
        pos.kp,
        pos.kd,
        gamma,
        _drag(ctx),
        float(ctx.vehicle.vehicle.g),
        rf.scaling.y,
        rotation=rotation,
        tilt_feedback=float(pos.tilt_feedback),
    )
    return A if adaptive else A[:-2, :-2]


def _ideal_plant_loop(ctx, K, gamma, adaptive, checks) -> tuple:
    """The full linear loop on the bare plant (no motor lag, no delay), which ideal fidelity
    flies: K was shaped on the plant with actuators and, flown without the motor lag, its
    phase lead lifts the world-frame tilt response (|P_w| up to 1.5 near −4 rad/s for the
    as-built rotors' design), so outer gains that are stable on the design plant can be
    unstable there.  Appends a certificate to ``checks``; returns (max Re λ, rotation margin).
    """
    from ...controllers import rotor_failure_position as rp

    if ctx.model.actuator is None:
        return math.nan, ()
    pos = ctx.spec.position

    def bare(d):
        return _loop_matrix(ctx, ctx.model.scaled, K, gamma, adaptive=adaptive, rotation=d)

    ab = _abscissa_of(bare(0.0))
    margin = rp.rotation_margin(bare) if ab < 0 else ()
    checks.append(
        Check(
            "full linear closed loop stable without motor lag and delay (ideal fidelity)",
            "certificate",
            bool(ab < 0),
            ab,
            0.0,
            "1/s",
            "<",
            "",
            ctx.name,
            "",
            f"max Re λ of the bare plant (instantaneous motors, no delay, as flown at ideal "
            f"fidelity) with the reduced K and the outer loop (k_p = {pos.kp:g}, "
            f"k_d = {pos.kd:g}, γ = {gamma:.4g})"
            + (
                f"; stable for tilt-command rotations in ({margin[0]:.3g}, {margin[1]:.3g}) rad"
                if margin
                else ""
            ),
        )
    )
    return ab, tuple(float(x) for x in margin)


def _abscissa_of(A) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def outer_loop(ctx, synthesis, reduction) -> OuterLoopResult:
    """The outer loop's analysis: tilt response and its fit, γ, the full-loop eigenvalues."""
    from ...controllers import rotor_failure_position as rp

    pos = ctx.spec.position
    rf = ctx.model.linear
    G, K = synthesis.G, reduction.K_reduced
    v = ctx.vehicle.vehicle
    g, m, drag = float(v.g), float(v.mass), _drag(ctx)
    w = np.linspace(-pos.fit_band, pos.fit_band, 161)
    P, Q = rp.tilt_response(G, K, rf.r_bar, w, rf.scaling.y)
    ka = float(pos.tilt_feedback)
    P = (1.0 + ka) * P / (1.0 + ka * P)  # the tilt feedback closes around the P part
    fit = rp.fit_tilt_response(w, P, pos.fit_order)

    def full(gm):
        return _loop_matrix(ctx, G, K, gm)

    given = None
    if pos.adaptive is not None and pos.adaptive.gamma != "auto":
        given = float(pos.adaptive.gamma)
    a = rp.analyse_outer_gamma(fit, pos.kp, pos.kd, drag=drag, gamma=given, full=full)
    adaptive = pos.adaptive is not None
    gamma = a.gamma if adaptive else 0.0
    full_abs = _abscissa_of(_loop_matrix(ctx, G, K, gamma, adaptive=adaptive))
    # the reduced PD loop without the adaptive states
    A_pd = rp.outer_loop_matrix(fit, pos.kp, pos.kd, 0.0, drag)[:-2, :-2]
    pd_decay = float(-np.max(np.linalg.eigvals(A_pd).real))
    checks = [
        Check(
            "full linear closed loop stable (eigenvalues)",
            "certificate",
            bool(full_abs < 0),
            full_abs,
            0.0,
            "1/s",
            "<",
            "",
            ctx.name,
            "",
            f"max Re λ of the design plant with actuators, the reduced K and the outer loop "
            f"(k_p = {pos.kp:g}, k_d = {pos.kd:g}, γ = {gamma:.4g}), time-invariant in the "
            f"frame spinning at r̄ = {rf.r_bar:.4g} rad/s",
        )
    ]
    if adaptive:
        lo, hi = next(((x, y) for x, y in a.region if x < gamma < y), (math.nan, math.nan))
        checks.append(
            Check(
                "γ inside the stability interval of the reduced outer loop",
                "certificate",
                bool(a.contains(gamma)),
                gamma,
                float(hi),
                "1/s³",
                "<",
                "",
                ctx.name,
                "",
                f"stable for {lo:.4g} < γ < {hi:.4g} on the double integrator × the order-"
                f"{fit.order} fit of the tilt response (fit error {fit.max_error:.3g}); the full "
                f"linear loop's interval is "
                + ", ".join(f"({x:.4g}, {y:.4g})" for x, y in a.full_region),
            )
        )

    def rotated(d):
        return _loop_matrix(ctx, G, K, gamma, adaptive=adaptive, rotation=d)

    margin = rp.rotation_margin(rotated)
    delay_rot = float(rf.r_bar / ctx.spec.rate_hz)
    ideal_abs, ideal_margin = _ideal_plant_loop(ctx, K, gamma, adaptive, checks)
    checks.append(
        Check(
            "tilt-command rotation of a one-sample delay inside the full loop's margin",
            "certificate",
            bool(margin[0] < delay_rot < margin[1]),
            delay_rot,
            float(margin[0] if delay_rot < 0 else margin[1]),
            "rad",
            ">" if delay_rot < 0 else "<",
            "",
            ctx.name,
            "",
            f"a yaw measurement one sample (1/{ctx.spec.rate_hz:g} Hz) late rotates the tilt "
            f"command by r̄/rate = {delay_rot:.3g} rad; the full linear loop stays stable for "
            f"rotations in ({margin[0]:.3g}, {margin[1]:.3g}) rad",
        )
    )
    per_n = 1.0 / (m * pos.kp)
    wind = []
    for sname, scen in ctx.design.scenarios.items():
        F = np.asarray(scen.wind.force[:2], float) + float(v.drag[0]) * np.asarray(
            scen.wind.mean[:2], float
        )
        f = float(np.linalg.norm(F))
        tilt = math.atan2(f, m * g)
        wind.append(
            {
                "scenario": sname,
                "force": f,
                "tilt_needed": tilt,
                "tilt_max": float(pos.tilt_max),
                "pd_offset": 0.0 if adaptive else f * per_n,
                "feasible": bool(tilt < pos.tilt_max),
            }
        )
    desc = (
        f"outer position loop: a_des = −{pos.kp:g}(p − p_ref) − {pos.kd:g}(v − v_ref)"
        + (f" + A, Ȧ = {gamma:.4g}(p_ref − p)" if adaptive else "")
        + (f", tilt feedback a_des + {ka:g}(a_des − a_meas)" if ka else "")
        + f", thrust direction (a_des, g), tilt ≤ {pos.tilt_max:g} rad, rotated by the measured "
        "yaw into the inner loop's roll/pitch references"
    )
    ph = lambda z: np.degrees(np.unwrap(np.angle(z)))  # noqa: E731
    fr = fit.response(w)
    return OuterLoopResult(
        kp=float(pos.kp),
        kd=float(pos.kd),
        gamma=float(gamma),
        adaptive=adaptive,
        gamma_choice=("given" if given is not None else "auto") if adaptive else "none",
        fit_order=fit.order,
        fit_max_error=fit.max_error,
        fit_poles=tuple({"re": p.real, "im": p.imag} for p in fit.poles),
        q_max=float(np.max(np.abs(Q))),
        region=tuple(a.region),
        decay_rate=float(a.decay_rate) if adaptive else pd_decay,
        gain_margin=float(a.gain_margin) if adaptive else math.inf,
        full_abscissa=full_abs,
        full_region=tuple(a.full_region),
        rotation_margin=tuple(float(x) for x in margin),
        delay_rotation=delay_rot,
        ideal_abscissa=ideal_abs,
        ideal_rotation_margin=ideal_margin,
        tilt_feedback=ka,
        static_offset_per_newton=0.0 if adaptive else per_n,
        wind=tuple(wind),
        description=desc,
        omega=w,
        p_world=np.vstack([np.abs(P), ph(P)]),
        p_fit=np.vstack([np.abs(fr), ph(fr)]),
        check_list=tuple(checks),
        analysis=a,
    )


def controller(ctx, results):
    """The inner loop that ``hinf_loopsyn`` flies, inside the outer position loop."""
    from ...controllers.rotor_failure_position import RotorFailurePositionController

    inner = _hinf.controller(ctx, results)
    pos = ctx.spec.position
    ol = results["outer_loop"]
    return RotorFailurePositionController(
        inner,
        kp=pos.kp,
        kd=pos.kd,
        gamma=ol.gamma,
        tilt_max=pos.tilt_max,
        tilt_feedback=pos.tilt_feedback,
    )


def describe(ctx, results) -> str:
    return _hinf.describe(ctx, results) + "; " + results["outer_loop"].description


def _steady_force(ctx, scenario):
    """The steady horizontal force (N) of a scenario on a vehicle at rest, or None.

    None also when the scenario has turbulence: the Dryden gusts' correlation time L/V
    (25 s for L = 50 m at 2 m/s) is as long as a flight, so a flight's mean is not the
    steady force.
    """
    w = scenario.wind
    if scenario.disturbances or scenario.faults or w.force[2] != 0 or w.turbulence > 0:
        return None
    F = np.asarray(w.force[:2], float) + float(ctx.vehicle.vehicle.drag[0]) * np.asarray(
        w.mean[:2], float
    )
    return F if np.any(F) else None


def analyse(ctx, results, sname, scenario, fidelity, sim, p_ref) -> list:
    """Flight checks against the outer loop's linear predictions.

    PD only: the mean horizontal offset over the runs and the last quarter of the flight
    against F/(m k_p), F the scenario's steady force (``wind.force`` plus drag × mean wind
    on a vehicle at rest; only scenarios without turbulence, whose gusts are correlated
    over a whole flight), within 10 % plus 1 cm.  Adaptive: the
    adaptive term's mean over the same window against −F/m, within 10 % plus 0.01 m/s².
    """
    F = _steady_force(ctx, scenario)
    if F is None or not sim.ok.any():
        return []
    m = float(ctx.vehicle.mass)
    ol = results["outer_loop"]
    where = dict(fidelity=fidelity, variant=ctx.name, scenario=sname, axes="xy")
    if not ol.adaptive:
        pred = F / (m * ol.kp)
        return steady_checks(
            sim,
            sim.x[:, :, :2] - p_ref[None, :, :2],
            pred,
            name="PD static offset in {axis} = F/(m k_p)",
            unit="m",
            slack=0.01,
            explain=lambda i, v, tol: (
                f"measured mean offset {v:.4g} m over the last quarter; F/(m k_p) = "
                f"{F[i]:.4g}/({m:g}·{ol.kp:g}) = {pred[i]:.4g} m; allowed difference {tol:.3g} m"
            ),
            **where,
        )
    log = sim.info.get("controller_log", {}).get("A")
    if log is None:
        return []
    pred = -F / m
    return steady_checks(
        sim,
        log,
        pred,
        name="adaptive estimate A_{axis} = −F_{axis}/m",
        unit="m/s²",
        slack=0.01,
        explain=lambda i, v, tol: (
            f"mean adaptive term {v:.4g} m/s² over the last quarter; the steady force "
            f"{F[i]:.4g} N gives −F/m = {pred[i]:.4g} m/s²; allowed difference {tol:.3g}"
        ),
        **where,
    )


def _check(design, name, spec) -> list:
    errs = _hinf._check(design, name, spec)
    if design.model is not None and design.model.kind != "rotor_failure":
        errs.append(("kind", "rotor_failure_position needs model.kind = 'rotor_failure'"))
    return errs


register(
    Kind(
        name="rotor_failure_position",
        config=RotorFailurePositionSpec,
        summary="H∞ loop-shaping inner loop after a rotor failure plus an outer position loop "
        "(PD, optionally Razinkova adaptive wind terms) through the tilt of the spinning vehicle.",
        plants=("rotor_failure",),
        needs="model.kind = rotor_failure (a quadrotor that can hold the spinning hover), "
        "[synthesis], [position]",
        stages=(
            VariantStage("synthesis", _hinf.synthesise, (), "H∞ loop-shaping synthesis"),
            VariantStage("reduction", _hinf.reduce_order, ("synthesis",), "order reduction"),
            VariantStage(
                "certificates",
                _hinf.certify,
                ("synthesis", "reduction"),
                "certificates",
                checks_only=True,
            ),
            VariantStage(
                "outer_loop",
                outer_loop,
                ("synthesis", "reduction"),
                "outer position loop: tilt response, γ analysis, full-loop eigenvalues",
            ),
        ),
        controller=controller,
        describe=describe,
        analyse=analyse,
        check=_check,
    )
)
