"""Kinds ``attitude_pid`` and ``it2fnn``: the octorotor study's attitude controllers.

``attitude_pid``: :class:`~workbench.controllers.octorotor_attitude.AttitudePID`, the PID
(16)–(17) on (φ, θ, ψ) with an altitude hold (not the cascaded *position* PID of kind
``pid``).  ``it2fnn``: :class:`~workbench.controllers.octorotor_attitude.IT2FNNAttitude`, the
IT2 fuzzy-neural law (24) with the projected adaptive law (27), the paper's initial networks,
the projection bound M a design parameter and the radial clamp a design option.

One stage per variant, ``gains``.  ``it2fnn`` adds two checks per flight from the recorded
weights (``analyse``): the projection invariance max ‖w_i(t)‖/M_i ≤ 1 + 1e-12 over every run
and sample, and the Lyapunov function V(t) of (28) (docs/studies/octorotor_it2fnn.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...results import Check, Result, live
from .._base import Bool, Int, Num, Spec, VariantBase, field
from .._kinds import Kind, VariantStage, register

__all__ = ["AltitudeSpec", "AttitudePIDSpec", "IT2FNNSpec", "AttitudeGainsResult"]

Vec3 = tuple[Num, Num, Num]
PROJECTION_TOL = 1e-12


class AltitudeSpec(Spec):
    """The altitude hold (16) both attitude kinds share, with the feed-forward m g."""

    kp: Num = field(20.0, ge=0, unit="N/m", doc="K_p1 on z_ref − z")
    kd: Num = field(12.0, ge=0, unit="N s/m", doc="K_d1 on ż_ref − ż")
    ki: Num = field(5.0, ge=0, unit="N/(m s)", doc="K_i1 on ∫(z_ref − z)")
    tilt_max: Num = field(
        1.2, gt=0, lt=1.5707963, unit="rad", doc="the tilt compensation 1/(cφ cθ) stops here"
    )


class _AttitudeVariant(VariantBase):
    rate_hz: Num = field(
        50.0, gt=0, unit="Hz", doc="controller rate (realistic fidelity): the IMU's 50 Hz"
    )
    altitude: AltitudeSpec = field(AltitudeSpec, doc="the altitude hold")


class AttitudePIDSpec(_AttitudeVariant):
    """The attitude PID (16)–(17) with altitude hold."""

    kind: Literal["attitude_pid"]
    kp: Vec3 = field((3.24, 3.24, 0.94), unit="N m/rad", doc="K_pj on (φ, θ, ψ) errors")
    kd: Vec3 = field((0.54, 0.54, 0.375), unit="N m s/rad", doc="K_dj on the error rates")
    ki: Vec3 = field((6.5, 6.5, 0.78), unit="N m/(rad s)", doc="K_ij on ∫ of the errors")
    i_max: Num = field(0.5, gt=0, unit="N m", doc="anti-windup: largest |K_i ∫e| per axis")


class IT2FNNSpec(_AttitudeVariant):
    """The IT2 fuzzy-neural law (24) with the projected adaptive law (27)."""

    kind: Literal["it2fnn"]
    k: Num = field(
        5.0, gt=0, unit="1/(rad s)", doc="adaptation gain k of (27) (weights in table units)"
    )
    kd: Vec3 = field((0.5, 0.5, 0.4), unit="N m s/rad", doc="diagonal of K_d")
    lam: Vec3 = field((6.0, 6.0, 2.5), unit="1/s", doc="diagonal of Λ in ē = ė + Λ e")
    bound: Literal["initial"] | Vec3 = field(
        "initial",
        unit="table units",
        doc="projection radii M_i (φ, θ, ψ); `initial`: ‖w_i(0)‖, the paper's Γ_i",
    )
    clamp: Bool = field(
        True,
        doc="radial clamp w ← w M/‖w‖ after each Euler step of (27); false shows the bound "
        "is then lost",
    )
    output_scale: Num = field(
        0.02,
        gt=0,
        unit="N m per table unit",
        doc="torque of one unit of the paper's consequent weights (the paper gives no unit)",
    )
    psi_group: Int = field(2, ge=1, le=2, doc="consequent group the yaw network copies")
    residual: Literal["ebar", "paper"] = field(
        "ebar", doc="r_i = ē_i (Lyapunov-consistent) or (M_η ē)_i, the paper's (25)"
    )


@dataclass(frozen=True, eq=False)
class AttitudeGainsResult(Result):
    """Stage ``<variant>/gains``.

    Attributes
    ----------
    kind, description : str
    rate_hz : float, Hz
    gains : tuple of {name, value, unit}
    bound : tuple of float
        Projection radii M_i (φ, θ, ψ), N m (``it2fnn``; empty otherwise).
    w0_norm : tuple of float
        ‖w_i(0)‖, N m (``it2fnn``).
    k : float
        Adaptation gain (``it2fnn``; NaN otherwise).
    kd : tuple of float
        Diagonal of K_d, N m s/rad.
    inertia : tuple of float
        The vehicle's inertia diagonal the controller assumes, kg m² (for M₂ in V of (28)).
    clamp : bool
        Radial clamp on (``it2fnn``).
    """

    kind: str
    rate_hz: float
    description: str
    gains: tuple
    bound: tuple = ()
    w0_norm: tuple = ()
    k: float = float("nan")
    kd: tuple = ()
    inertia: tuple = ()
    clamp: bool = True
    controller: Any = live()


def _inertia_diagonal(inertia) -> np.ndarray:
    a = np.asarray(inertia, float)
    return np.diag(a) if a.ndim == 2 else a


def build(ctx):
    """The controller of the variant (also what the simulator flies)."""
    from ...controllers.octorotor_attitude import AttitudePID, IT2FNNAttitude

    s, v = ctx.spec, ctx.vehicle.vehicle
    alt = dict(
        kp_z=s.altitude.kp,
        kd_z=s.altitude.kd,
        ki_z=s.altitude.ki,
        tilt_max=s.altitude.tilt_max,
        rate_hz=s.rate_hz,
    )
    if s.kind == "attitude_pid":
        return AttitudePID(v, kp=s.kp, kd=s.kd, ki=s.ki, i_max=s.i_max, **alt)
    M = None if s.bound == "initial" else np.asarray(s.bound, float) * s.output_scale
    return IT2FNNAttitude(
        v,
        k=s.k,
        Kd=s.kd,
        Lam=s.lam,
        M=M,
        clamp=s.clamp,
        output_scale=s.output_scale,
        psi_group=s.psi_group,
        residual=s.residual,
        **alt,
    )


def gains(ctx) -> AttitudeGainsResult:
    """The gains of the variant and, for ``it2fnn``, its projection radii."""
    s = ctx.spec
    ctl = build(ctx)
    alt = [
        {"name": "altitude kp", "value": s.altitude.kp, "unit": "N/m"},
        {"name": "altitude kd", "value": s.altitude.kd, "unit": "N s/m"},
        {"name": "altitude ki", "value": s.altitude.ki, "unit": "N/(m s)"},
    ]
    if s.kind == "attitude_pid":
        rows = [
            {"name": "kp", "value": list(s.kp), "unit": "N m/rad"},
            {"name": "kd", "value": list(s.kd), "unit": "N m s/rad"},
            {"name": "ki", "value": list(s.ki), "unit": "N m/(rad s)"},
            {"name": "i_max", "value": s.i_max, "unit": "N m"},
        ]
        desc = (
            f"attitude PID (16)–(17) at {s.rate_hz:g} Hz on (φ, θ, ψ) with altitude hold "
            f"(feed-forward m g, tilt compensation)"
        )
        return AttitudeGainsResult(
            kind=s.kind,
            rate_hz=float(s.rate_hz),
            description=desc,
            gains=tuple(rows + alt),
            controller=ctl,
        )
    w0 = np.stack([net.w0 for net in ctl.law.networks])
    rows = [
        {"name": "k", "value": s.k, "unit": "1/(rad s)"},
        {"name": "K_d", "value": list(s.kd), "unit": "N m s/rad"},
        {"name": "Λ", "value": list(s.lam), "unit": "1/s"},
        {"name": "output_scale", "value": s.output_scale, "unit": "N m per table unit"},
        {"name": "M", "value": [float(m) for m in ctl.M], "unit": "N m"},
    ]
    desc = (
        f"IT2-FNN (24) with the projected adaptive law (27) at {s.rate_hz:g} Hz: the paper's "
        f"initial networks (consequents × {s.output_scale:g} N m), k = {s.k:g}, M = "
        + ("‖w(0)‖" if s.bound == "initial" else "given")
        + (", radial clamp" if s.clamp else ", NO radial clamp")
        + f", residual {s.residual}; altitude hold as for the PID"
    )
    return AttitudeGainsResult(
        kind=s.kind,
        rate_hz=float(s.rate_hz),
        description=desc,
        gains=tuple(rows + alt),
        bound=tuple(float(m) for m in ctl.M),
        w0_norm=tuple(float(x) for x in np.linalg.norm(w0, axis=1)),
        k=float(s.k),
        kd=tuple(float(x) for x in s.kd),
        inertia=tuple(float(x) for x in _inertia_diagonal(ctx.vehicle.vehicle.inertia)),
        clamp=bool(s.clamp),
        controller=ctl,
    )


def lyapunov_series(log: dict, inertia, k: float, Kd) -> dict:
    """V(t) of (28) and the theorem's bound on V̇ along recorded flights.

    Parameters
    ----------
    log : dict
        The recorded controller state: ``e`` and ``ebar`` (N, T, 3), ``w_phi``, ``w_theta``,
        ``w_psi`` (N, T, 6).
    inertia : (3,) array, kg m²
    k : float
        Adaptation gain.
    Kd : (3,) array, N m s/rad

    Returns
    -------
    dict
        ``V`` (N, T) with w* = w(T) of each run (the ideal weights are unknown in flight;
        the weights a run ends with lie in Γ), ``bound`` (N, T) = −ēᵀ K_d ē, the rate
        Theorem 1 asserts V̇ cannot exceed in the matched case.
    """
    from ...controllers.octorotor_attitude import euler_inertia

    e, eb = log["e"], log["ebar"]
    n, T, _ = e.shape
    eta = -e.reshape(-1, 3)  # η_d = (0, 0, ψ_ref): |ψ| is close enough for M₂ (ψ drops out)
    M2 = euler_inertia(eta, inertia).reshape(n, T, 3, 3)
    kin = 0.5 * np.einsum("nti,ntij,ntj->nt", eb, M2, eb)
    W = np.stack([log["w_phi"], log["w_theta"], log["w_psi"]], axis=2)  # (N, T, 3, 6)
    dW = W[:, -1:] - W
    V = kin + np.sum(dW**2, axis=(2, 3)) / (2.0 * k)
    bound = -np.einsum("nti,i,nti->nt", eb, np.asarray(Kd, float), eb)
    return {"V": V, "bound": bound, "W": W}


def analyse(ctx, results, sname, scenario, fidelity, sim, p_ref) -> list:
    """The projection invariance and the Lyapunov function (28) of an ``it2fnn`` flight."""
    from ...certify.trajectory import lyapunov_decrease, projection_invariance

    if ctx.spec.kind != "it2fnn":
        return []
    log = sim.info.get("controller_log", {})
    if "w_phi" not in log:
        return []
    g = results["gains"]
    ctl = g.controller
    s = ctx.spec
    lv = lyapunov_series(log, ctl.vehicle.inertia, s.k, np.asarray(s.kd))
    W = lv["W"]
    M = np.asarray(g.bound, float)
    t = sim.t
    proj = projection_invariance(t, np.moveaxis(W, 1, 0), M, tol=PROJECTION_TOL)
    out = [
        Check(
            "projection: max ‖w_i(t)‖/M_i",
            "certificate",
            proj.verdict,
            float(proj.max_ratio),
            1.0 + PROJECTION_TOL,
            "-",
            "<=",
            fidelity,
            ctx.name,
            sname,
            f"over {W.shape[0]} runs × {W.shape[1]} samples: "
            + proj.explanation
            + ("" if s.clamp else " (radial clamp off)"),
        )
    ]
    V = lv["V"]
    ok = sim.ok
    if not ok.any():
        return out
    Vr = V[ok].T  # (T, n_ok)
    dec = lyapunov_decrease(t, Vr, rtol=1e-6)
    dV = np.diff(Vr, axis=0) / np.diff(t)[:, None]
    tol = dec.tol_increase / float(np.median(np.diff(t)))
    rising = dV > tol
    frac = float(rising.mean())
    # the matched case allows at most V̇ ≤ −ēᵀK_d ē; the excess is the unmatched power
    bnd = 0.5 * (lv["bound"][ok].T[1:] + lv["bound"][ok].T[:-1])
    excess = dV - bnd
    kk, jj = np.unravel_index(int(np.argmax(dV)), dV.shape)
    runs = np.nonzero(ok)[0]
    nr = ctx.vehicle.sim_vehicle.n_rotors
    sat = sim.u_cmd[runs[jj], kk, :nr] >= sim.u_max[:nr] * (1 - 1e-9)
    sat_frac = float(
        np.mean((sim.u_cmd[ok][:, 1:, :nr] >= sim.u_max[:nr] * (1 - 1e-9)).any(axis=-1).T[rising])
        if rising.any()
        else 0.0
    )
    vmax, v0 = Vr.max(axis=0), Vr[0]
    worst = int(np.argmax(vmax / np.maximum(v0, 1e-300)))
    ratio = float(vmax[worst] / v0[worst])
    expl = (
        f"V(t) of (28) with w* = w(T): {dec.explanation} V rises on {100 * frac:.1f} % of the "
        f"sample steps; the largest rise, dV/dt = {dV[kk, jj]:.3g}, is at t = {t[kk + 1]:.3g} s "
        f"in run {int(runs[jj])} (rotors "
        + ("saturated" if sat.any() else "not saturated")
        + f" there), where the matched-case bound −ēᵀK_d ē is {bnd[kk, jj]:.3g}; the unmatched "
        f"power dV/dt + ēᵀK_d ē peaks at {float(excess.max()):.3g}. "
        f"{100 * sat_frac:.0f} % of the rising steps have a rotor at its limit. The theorem "
        f"assumes a matched disturbance w*ᵀΦ, continuous adaptation, τ_η applied in Euler "
        f"coordinates and no saturation; the flight has none of these. Worst max V/V(0) = "
        f"{ratio:.4g} (run {int(runs[worst])})."
    )
    out.append(
        Check(
            "Lyapunov (28): V(t) ≤ V(0)",
            "certificate",
            bool(ratio <= 1.0 + 1e-9),
            ratio,
            1.0,
            "× V(0)",
            "<=",
            fidelity,
            ctx.name,
            sname,
            expl,
        )
    )
    return out


def controller(ctx, results):
    return results["gains"].controller


def describe(ctx, results) -> str:
    return results["gains"].description


def check(design, name, spec) -> list:
    """The attitude kinds need a vehicle whose attitude they can regulate about hover."""
    out = []
    for sname, sc in design.scenarios.items():
        if sc.reference.kind not in ("hold", "schedule", "step"):
            out.append(
                (
                    "kind",
                    f"{spec.kind!r} regulates attitude and altitude only; scenario {sname!r} "
                    f"has a {sc.reference.kind!r} reference (expected hold, step or schedule)",
                )
            )
    return out


for _name, _cfg, _summary in (
    (
        "attitude_pid",
        AttitudePIDSpec,
        "Attitude PID on (φ, θ, ψ) with altitude hold (the octorotor study's (16)–(17)); not "
        "the cascaded position PID of kind `pid`.",
    ),
    (
        "it2fnn",
        IT2FNNSpec,
        "IT2 fuzzy-neural adaptive attitude law (24) with the projected adaptive law (27) and "
        "altitude hold (octorotor study); projection and Lyapunov (28) checks per flight.",
    ),
):
    register(
        Kind(
            name=_name,
            config=_cfg,
            summary=_summary,
            plants=("hover",),
            needs="a rotor vehicle without flaps, regulated about hover; altitude and yaw "
            "references (roll and pitch are regulated to zero)",
            stages=(VariantStage("gains", gains, (), "gains"),),
            controller=controller,
            describe=describe,
            analyse=analyse if _name == "it2fnn" else None,
            check=check,
        )
    )
