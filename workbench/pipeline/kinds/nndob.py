"""Kinds ``nndob`` and ``pi``: attitude control of the flap-vectored spherical UAV.

``nndob``: :class:`~workbench.controllers.spherical_attitude.SphericalAttitudeController`
with the RBF-NN disturbance observer, in the paper's two variants (``law``: the single
integrator (29) or NL-MIMO (40)); ``pi``: the same outer loop with a PI inner law (the
baseline; K_P = α, K_I = α²/4 by default, a choice: the paper gives no gains). Both
allocate [F_z, L, M, N] to rotor speeds and flap angles by linearised inversion (45)–(46)
(docs/studies/spherical_uav_nndob.md).

Stages per variant
    ``gains``: the gains and the linear predictions of each channel (outer P loop, inner
    law, actuator lag τ_m): closed-loop poles without and with the lag, and the gain
    |e/D| of the attitude error per unit of disturbance acceleration at the frequencies
    of the design's torque disturbances.
    ``observer`` (``nndob`` only): the V₂ check (eq. (30)) along an accurate ODE solve of
    the single integrator with a constant disturbance, the same for the time-varying
    one of the first torque disturbance (where V₂ need not decrease), and the Fig. 4
    sweep of step responses for α ∈ {6, 15} × η ∈ {0.2, 2, 6}.

``analyse`` adds, per flight, the peak attitude error after the transients, the flap
deflections, the fraction of samples with an allocation limit active and (with a torque
disturbance) the relative error of the disturbance estimate, from the controller's
recorded internal state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, Strict

from ...results import Check, Result, live
from .._base import Int, Num, VariantBase, field
from .._kinds import Kind, VariantStage, register

__all__ = [
    "NNDOBSpec",
    "PISpec",
    "SphericalGainsResult",
    "ObserverResult",
    "channel_loop",
    "hover_authority",
    "FIG4_ALPHA",
    "FIG4_ETA",
    "SETTLE",
]

Vec3 = tuple[Num, Num, Num]
Pos = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
Vec4 = tuple[Num, Num, Num, Num]
PosVec3 = tuple[Pos, Pos, Pos]
PosVec4 = tuple[Pos, Pos, Pos, Pos]
CHANNELS = ("v_z", "phi", "theta", "psi")
#: Fig. 4 of the paper: the single-integrator step responses it sweeps.
FIG4_ALPHA = (6.0, 15.0)
FIG4_ETA = (0.2, 2.0, 6.0)
FIG4_STEP = 1.5  # rad/s, the step of the r channel (the paper's axis; not given)
#: Time after each command step left out of "after the transients", s (5 / k_φ at the
#: paper's k_φ = 2: the outer loop's first-order response is then within 0.7 %).
SETTLE = 2.5


class _Common(VariantBase):
    rate_hz: Num = field(250.0, gt=0, unit="Hz", doc="controller rate (realistic fidelity)")
    alpha: PosVec4 = field((5.0, 6.0, 6.0, 6.0), unit="1/s", doc="α of the [Ṗ_D, φ, θ, ψ] channels")
    k_outer: PosVec3 = field(
        (2.0, 2.0, 4.0), unit="1/s", doc="outer P gains [k_φ, k_θ, k_ψ] on the Euler angles"
    )
    newton_steps: Int = field(
        1, ge=1, le=20, doc="allocation Newton steps (45)–(46) per sample; 1: as printed"
    )


class NNDOBSpec(_Common):
    """The NN-DOB attitude law of the spherical-UAV study."""

    kind: Literal["nndob"]
    law: Literal["single_integrator", "nl_mimo"] = field(
        "single_integrator",
        doc="`single_integrator`: eq. (29) on [v_z, p, q, r]; `nl_mimo`: eq. (40) on "
        "[v_z, φ̇, θ̇, ψ̇] with f, g of appendix B (corrected)",
    )
    eta: Num = field(2.0, gt=0, unit="1/s", doc="adaptation gains η₁ = η₂")
    neurons: Int = field(9, ge=1, le=101, doc="RBF neurons per channel, centres evenly in [−1, 1]")
    width: Num = field(0.25, gt=0, unit="channel unit", doc="RBF widths σ")


class PISpec(_Common):
    """The PI baseline on the same outer loop."""

    kind: Literal["pi"]
    kp: PosVec4 | None = field(None, unit="1/s", doc="K_P of the four channels; default α")
    ki: Vec4 | None = field(None, unit="1/s²", doc="K_I of the four channels; default α²/4")


@dataclass(frozen=True, eq=False)
class SphericalGainsResult(Result):
    """Stage ``<variant>/gains``."""

    kind: str
    law: str
    description: str
    gains: tuple  # ({name, value, unit}, ...)
    channels: tuple  # per channel: poles, stability, |e/D| at the disturbance frequencies
    authority: dict  # the largest torques the actuators give at hover thrust, N m
    controller: Any = live()


@dataclass(frozen=True, eq=False)
class ObserverResult(Result):
    """Stage ``<variant>/observer``: the V₂ checks and the Fig. 4 sweep."""

    constant: dict  # the V₂ check with a constant disturbance
    time_varying: dict  # the same with the first torque disturbance's profile
    fig4: tuple  # ({alpha, eta, iae}, ...)
    fig4_t: np.ndarray
    fig4_x: np.ndarray  # (6, T) responses x(t), rad/s
    v2_t: np.ndarray
    v2_constant: np.ndarray
    v2_time_varying: np.ndarray
    check_list: tuple = live(())

    def checks(self) -> tuple:
        return self.check_list


def _law(spec) -> str:
    if spec.kind == "pi":
        return "pi"
    return "si" if spec.law == "single_integrator" else "nlmimo"


def _eta_eff(spec) -> float:
    """η_eff = η₂ + η₁ ‖Φ(0)‖²: the integral gain of the linearised observer."""
    c = np.linspace(-1.0, 1.0, spec.neurons)
    return float(spec.eta * (1.0 + np.sum(np.exp(-((c / spec.width) ** 2)))))


def _pi_gains(spec):
    a = np.asarray(spec.alpha, float)
    kp = a if spec.kp is None else np.asarray(spec.kp, float)
    ki = a**2 / 4 if spec.ki is None else np.asarray(spec.ki, float)
    return kp, ki


def channel_loop(kind: str, alpha: float, k_outer: float, ki: float, tau: float = 0.0):
    """(A, b, c) of one linearised channel loop, and its error transfer.

    Channel: angle ψ, rate ω, ω̇ = a + D (a the applied input per unit inertia); inner law
    ν = α e + ff − D̂, Ḋ̂ = −ki e (the NN-DOB linearised about e = 0, ki = η_eff, ff the
    outer loop's derivative −k ω), or ν = α e + ki ∫e (PI, α = K_P, no feed-forward);
    e = k (ψ_C − ψ) − ω; actuator lag ȧ = (ν − a)/τ (τ = 0: a = ν). ``k_outer = 0`` is the
    vertical channel (x = v_z, no angle).

    Returns
    -------
    A : (n, n) array
        Closed-loop matrix, states [ψ, ω, z, (a)] (z: D̂ or ∫e); without ψ for k_outer = 0.
    b : (n,) array
        Where D enters.
    c : (n,) array
        The output: the angle ψ (rad), or v_z for the vertical channel.
    """
    k = float(k_outer)
    # ν = gψ ψ + gω ω + gz z; states [ψ, ω, z]
    if kind == "pi":
        g_psi, g_om, g_z = -alpha * k, -alpha, ki
        z_psi, z_om = -k, -1.0  # ż = e
    else:
        g_psi, g_om, g_z = -alpha * k, -alpha - k, -1.0
        z_psi, z_om = ki * k, ki  # Ḋ̂ = −ki e
    if tau > 0:
        A = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [z_psi, z_om, 0.0, 0.0],
                [g_psi / tau, g_om / tau, g_z / tau, -1.0 / tau],
            ]
        )
        b = np.array([0.0, 1.0, 0.0, 0.0])
    else:
        A = np.array([[0.0, 1.0, 0.0], [g_psi, g_om, g_z], [z_psi, z_om, 0.0]])
        b = np.array([0.0, 1.0, 0.0])
    c = np.zeros(A.shape[0])
    if k == 0.0:  # vertical channel: no angle state, output the rate
        keep = [i for i in range(A.shape[0]) if i != 0]
        A, b = A[np.ix_(keep, keep)], b[keep]
        c = np.zeros(A.shape[0])
        c[0] = 1.0
    else:
        c[0] = 1.0
    return A, b, c


def _gain(A, b, c, w):
    """|c (jw I − A)⁻¹ b|."""
    return float(abs(c @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, b)))


def hover_authority(vehicle) -> dict:
    """The largest torques at hover thrust F = m g, N m.

    Roll and pitch: d_V m g sin(π/4) (one flap at its limit); yaw: the reaction torque
    k_m (Ω_max² − Ω₂²) with Ω₂² = m g/k_f − Ω_max², one rotor at Ω_max (both rotors share
    the thrust, so the yaw torque at hover is less than the Table-1 range).
    """
    r = vehicle.rotors[0]
    w2 = vehicle.weight / r.k_f  # Ω₁² + Ω₂²
    hi = min(r.omega_max**2, w2 - r.omega_min**2)
    yaw = r.k_m * (2 * hi - w2)
    d_V = float(vehicle.flaps.d_V) if vehicle.flaps is not None else 0.0
    return {
        "roll_pitch": float(d_V * vehicle.weight * np.sin(np.pi / 4)),
        "yaw": float(yaw),
        "thrust": float(vehicle.weight),
    }


def _torque_frequencies(design) -> list:
    out = set()
    for sc in design.scenarios.values():
        for d in sc.disturbances:
            if getattr(d, "kind", "") == "torque" and any(d.amplitude):
                out.add(float(d.frequency))
    return sorted(out)


def gains(ctx) -> SphericalGainsResult:
    """The gains and each channel's linear predictions (poles, |e/D|)."""
    spec, v = ctx.spec, ctx.vehicle.vehicle
    ctl = controller(ctx, None)
    tau = max(float(r.tau_m) for r in v.rotors)
    if v.flaps is not None:
        tau = max(tau, float(v.flaps.tau))
    law = _law(spec)
    alpha = np.asarray(spec.alpha, float)
    if law == "pi":
        kp, ki = _pi_gains(spec)
    else:
        kp, ki = alpha, np.full(4, _eta_eff(spec))
    freqs = _torque_frequencies(ctx.design)
    chans = []
    kout = (0.0,) + tuple(spec.k_outer)
    for j, name in enumerate(CHANNELS):
        row = {"channel": name}
        for label, ta in (("ideal", 0.0), ("lag", tau)):
            A, b, c = channel_loop(law, float(kp[j]), kout[j], float(ki[j]), ta)
            p = np.linalg.eigvals(A)
            row[f"max_real_pole_{label}"] = float(p.real.max())
            row[f"stable_{label}"] = bool(p.real.max() < 0)
            row[f"gain_{label}"] = {f"{f:g}": _gain(A, b, c, 2 * np.pi * f) for f in freqs}
        chans.append(row)
    rows = [
        {"name": "alpha", "value": list(spec.alpha), "unit": "1/s"},
        {"name": "k_outer", "value": list(spec.k_outer), "unit": "1/s"},
    ]
    if law == "pi":
        rows += [
            {"name": "kp", "value": [float(x) for x in kp], "unit": "1/s"},
            {"name": "ki", "value": [float(x) for x in ki], "unit": "1/s²"},
        ]
        desc = (
            f"PI baseline at {spec.rate_hz:g} Hz: K_P = {list(map(float, kp))}, "
            f"K_I = {[round(float(x), 4) for x in ki]} on [v_z, p, q, r], outer P "
            f"{list(spec.k_outer)} on (φ, θ, ψ)"
        )
    else:
        rows += [
            {"name": "eta", "value": spec.eta, "unit": "1/s"},
            {"name": "eta_eff", "value": float(ki[0]), "unit": "1/s"},
            {"name": "neurons", "value": spec.neurons, "unit": ""},
            {"name": "width", "value": spec.width, "unit": ""},
        ]
        desc = (
            f"NN-DOB ({'single integrator (29)' if law == 'si' else 'NL-MIMO (40)'}) at "
            f"{spec.rate_hz:g} Hz: α = {list(spec.alpha)}, η₁ = η₂ = {spec.eta:g}, "
            f"{spec.neurons} neurons (σ = {spec.width:g}), outer P {list(spec.k_outer)}"
        )
    desc += f"; allocation by {spec.newton_steps} Newton step(s) (45)–(46) per sample"
    return SphericalGainsResult(
        authority=hover_authority(v),
        kind=spec.kind,
        law=law,
        description=desc,
        gains=tuple(rows),
        channels=tuple(chans),
        controller=ctl,
    )


def _closed_loop_v2(alpha, eta, D, T, n_t, layer):
    """Accurate solve of ẋ = u + D(t) with the law (27)–(29), x_C = 0, x(0) = 0.1."""
    from scipy.integrate import solve_ivp

    from ...adaptive import NNDOB

    dob = NNDOB(k=1.0, alpha=alpha, eta1=eta, eta2=eta, layer=layer, m=1)
    dob.reset(1)
    n = layer.n

    def rhs(t, s):
        dob.W[0, 0] = s[1 : 1 + n]
        dob.delta[0, 0] = s[1 + n]
        e = np.array([[-s[0]]])
        dW, dd = dob.derivatives(e)
        return np.concatenate([[dob.control(e)[0, 0] + D(t)], dW[0, 0], dd[0]])

    s0 = np.zeros(n + 2)
    s0[0] = 0.1
    sol = solve_ivp(rhs, (0, T), s0, rtol=1e-10, atol=1e-12, dense_output=True, max_step=0.05)
    t = np.linspace(0, T, n_t)
    S = sol.sol(t).T
    return t, -S[:, 0], S[:, 1 : 1 + n], S[:, 1 + n]


def observer(ctx, gains) -> ObserverResult:
    """V₂ along the single integrator (constant and time-varying disturbance); Fig. 4."""
    from ...adaptive import NNDOB, RBFLayer, nndob_lyapunov
    from ...certify.trajectory import lyapunov_decrease

    spec = ctx.spec
    c = np.linspace(-1.0, 1.0, spec.neurons)
    layer = RBFLayer(centres=c, widths=np.full(c.size, spec.width))
    a, eta = float(spec.alpha[3]), float(spec.eta)
    izz = float(np.asarray(ctx.vehicle.vehicle.inertia)[2, 2])
    prof = next(
        (
            d
            for sc in ctx.design.scenarios.values()
            for d in sc.disturbances
            if getattr(d, "kind", "") == "torque" and any(d.offset)
        ),
        None,
    )
    off = float(prof.offset[2]) / izz if prof is not None else 1.0
    amp = float(prof.amplitude[2]) / izz if prof is not None else 0.0
    f = float(prof.frequency) if prof is not None else 0.0
    out = {}
    V = {}
    t = None
    checks = []
    for label, D in (
        ("constant", lambda t: off),
        (
            "time_varying",
            lambda t: off + amp * np.sin(2 * np.pi * f * t),
        ),
    ):
        t, e, W, dh = _closed_loop_v2(a, eta, D, 20.0, 4001, layer)
        Dv = np.array([D(tt) for tt in t])
        # D = W*ᵀΦ + δ with W* = 0 and δ = D(t)
        V2 = nndob_lyapunov(
            e[:, None], W[:, None, :], dh[:, None], np.zeros((1, c.size)), Dv[:, None], eta, eta
        )
        res = lyapunov_decrease(t, V2)
        V[label] = V2
        out[label] = {
            "disturbance": f"{off:.4g} rad/s²"
            + (f" + {amp:.4g} sin(2π {f:g} t) rad/s²" if label == "time_varying" else ""),
            "verdict": bool(res.verdict),
            "max_increase": float(res.max_increase),
            "t_max_increase": float(res.t_max_increase),
            "final_error": float(abs(e[-1])),
            "explanation": res.explanation,
        }
        if label == "constant":
            checks.append(
                Check(
                    "V₂ non-increasing (eq. (30)), constant disturbance",
                    "certificate",
                    bool(res.verdict),
                    float(res.max_increase),
                    float(res.tol_increase),
                    "",
                    "<=",
                    "",
                    ctx.name,
                    "",
                    f"ψ channel, α = {a:g}, η = {eta:g}, D = {off:.4g} rad/s², accurate ODE "
                    f"solve over 20 s: {res.explanation}",
                )
            )
    # Fig. 4: sampled law at 1 kHz, six channels at once
    grid = [(al, et) for al in FIG4_ALPHA for et in FIG4_ETA]
    dob = NNDOB(
        k=1.0,
        alpha=[g[0] for g in grid],
        eta1=[g[1] for g in grid],
        eta2=[g[1] for g in grid],
        layer=layer,
        m=len(grid),
    )
    dob.reset(1)
    h, n_steps = 1e-3, 10000
    x = np.zeros((1, len(grid)))
    xs = np.empty((n_steps // 10 + 1, len(grid)))
    for i in range(n_steps + 1):
        if i % 10 == 0:
            xs[i // 10] = x[0]
        if i == n_steps:
            break
        u = dob.step(h, FIG4_STEP - x)
        x = x + h * (u + off)
    tf = np.arange(xs.shape[0]) * 10 * h
    iae = np.trapezoid(np.abs(FIG4_STEP - xs), tf, axis=0)
    fig4 = tuple({"alpha": al, "eta": et, "iae": float(v)} for (al, et), v in zip(grid, iae))
    return ObserverResult(
        constant=out["constant"],
        time_varying=out["time_varying"],
        fig4=fig4,
        fig4_t=tf,
        fig4_x=xs.T.copy(),
        v2_t=t,
        v2_constant=V["constant"],
        v2_time_varying=V["time_varying"],
        check_list=tuple(checks),
    )


def check(design, name, spec) -> list:
    """The vehicle must have flaps (the allocation (45)-(46) needs them)."""
    from ...errors import WorkbenchError
    from ...vehicles import load

    veh = getattr(design, "vehicle", None)  # None: checked without the vehicle section
    if veh is None:
        return []
    try:
        v = load(veh.preset, **dict(veh.overrides))
    except (WorkbenchError, TypeError, ValueError, KeyError, AttributeError):
        return []  # the vehicle's own errors are reported by the vehicle check
    if getattr(v, "flaps", None) is None:
        return [
            (
                "kind",
                f"{spec.kind!r} allocates to rotors and flaps; vehicle.preset = "
                f"{veh.preset!r} has no flaps (use 'spherical_uav')",
            )
        ]
    return []


def controller(ctx, results):
    """The controller the simulator flies."""
    from ...controllers.spherical_attitude import SphericalAttitudeController

    spec, v = ctx.spec, ctx.vehicle.vehicle
    law = _law(spec)
    kw = {}
    if law == "pi":
        kp, ki = _pi_gains(spec)
        kw = {"kp": kp, "ki": ki}
    else:
        kw = {
            "eta": spec.eta,
            "centres": np.linspace(-1.0, 1.0, spec.neurons),
            "widths": spec.width,
        }
    return SphericalAttitudeController(
        v,
        law,
        alpha=spec.alpha,
        k_outer=spec.k_outer,
        rate_hz=spec.rate_hz,
        newton_steps=spec.newton_steps,
        **kw,
    )


def describe(ctx, results) -> str:
    return results["gains"].description


def _steps(scenario) -> list:
    ref = scenario.reference
    return [float(t) for t in getattr(ref, "times", ())[1:]]


def attitude_errors(t, euler, command, steps, after=1.0, settle=SETTLE):
    """Peak |η − η_C| (rad, per axis) after ``after`` s and after the transients.

    Parameters
    ----------
    t : (T,) array, s
    euler : (N, T, 3) array, rad
    command : (T, 3) or (N, T, 3) array, rad
    steps : list of float
        Command step times, s; ``settle`` s after each is left out of the second value.

    Returns
    -------
    (peak after ``after``, peak after the transients) : two (3,) arrays, rad
    """
    err = np.abs(np.angle(np.exp(1j * (np.asarray(euler) - np.asarray(command)))))
    m1 = t >= after
    m2 = m1 & (t >= settle)
    for s in steps:
        m2 &= ~((t >= s) & (t < s + settle))
    return err[:, m1].max(axis=(0, 1)), err[:, m2].max(axis=(0, 1))


def applied_torque(scenario, t) -> np.ndarray:
    """(T, 3) body torque of the scenario's torque disturbances, N m."""
    out = np.zeros((np.size(t), 3))
    for d in scenario.disturbances:
        if getattr(d, "kind", "") != "torque":
            continue
        on = (np.asarray(t) >= d.start)[:, None]
        s = np.sin(2 * np.pi * d.frequency * (np.asarray(t) - d.start))[:, None]
        out += on * (np.asarray(d.offset) + np.asarray(d.amplitude) * s)
    return out


def analyse(ctx, results, sname, scenario, fidelity, sim, p_ref) -> list:
    """Per flight: the estimate against the applied torque, and the allocation."""
    log = sim.info.get("controller_log", {})
    out = []
    if not sim.ok.all() or not log:
        return out
    if (
        ctx.spec.kind == "nndob"
        and any(
            getattr(d, "kind", "") == "torque" and any(d.amplitude) for d in scenario.disturbances
        )
        and not scenario.faults
    ):
        tq = log["torque_estimate"]  # (N, T, 3)
        Td = applied_torque(scenario, sim.t)
        tail = sim.t >= 0.5 * sim.t[-1]
        rel = float(
            np.sqrt(((tq[:, tail] - Td[None, tail]) ** 2).mean()) / np.sqrt((Td[tail] ** 2).mean())
        )
        out.append(
            Check(
                "disturbance estimate follows the applied torque",
                "prediction",
                bool(rel <= 0.5),
                rel,
                0.5,
                "-",
                "<=",
                fidelity,
                ctx.name,
                sname,
                f"rms(T̂ − T_d)/rms(T_d) = {rel:.3g} over the second half of the flight "
                f"(T̂ = I₀ D̂ of the three attitude channels; the observer also sees ω × Iω, "
                f"the actuator lag and the allocation error); accepted ≤ 0.5",
            )
        )
    return out


for _name, _cfg, _summary, _stages in (
    (
        "nndob",
        NNDOBSpec,
        "Spherical-UAV attitude control: RBF-NN disturbance observer (single integrator or "
        "NL-MIMO), outer P loop on the Euler angles, flap allocation by linearised inversion.",
        (
            VariantStage("gains", gains, (), "gains and linear predictions"),
            VariantStage("observer", observer, ("gains",), "V₂ check and the Fig. 4 sweep"),
        ),
    ),
    (
        "pi",
        PISpec,
        "Spherical-UAV attitude control: PI baseline on the same outer loop and allocation.",
        (VariantStage("gains", gains, (), "gains and linear predictions"),),
    ),
):
    register(
        Kind(
            name=_name,
            config=_cfg,
            summary=_summary,
            plants=("hover",),
            needs="the flap-vectored spherical UAV (a vehicle with flaps), flown about "
            "hover; an attitude reference (roll, pitch, yaw schedule) or a yaw",
            stages=_stages,
            controller=controller,
            describe=describe,
            analyse=analyse,
            check=check,
        )
    )
