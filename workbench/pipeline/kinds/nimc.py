"""Kind ``nimc``: the Bebop 2 SIL study's nonlinear internal-model control and nested saturation.

Flown as :class:`~workbench.controllers.nimc.NIMCController`: the PD laws (9)–(10) (or the
nested saturation (14)–(15) on the position loop), the thrust/attitude inversion as
released (no sign check), attitude at ``rate_hz`` (200 Hz) and position every
``position_every`` attitude samples (100 Hz), derivative on the measurement, and the mixer
(6) with naive clipping or Algorithm 1.  At ideal fidelity both loops run every physics
step (the continuous MIL model).

Stages per variant:

``tuning``
    With ``[controllers.<v>.tuning]``: the ISE (11) over the 12 gains, or the cost (16)
    over the 6 inner gains, minimised by differential evolution on batched simulations
    (every generation's candidates in one simulator call) of one design scenario at a
    chosen fidelity; otherwise the gains as given.
``gains``
    The gains flown, their closed-loop poles, the sampled attitude loop's spectral radii
    with and without a one-sample delay, the 1-D vertical check of the law, and (nested
    law) the constraints (13a)–(13c) with their numbers.

Each flight adds a check of the paper's claim about it (``expect_runaway``): whether the
loop reached u_z < −2 m g, with the flight's min u_z, thrust-cap and clipping times and
altitude spike; with Algorithm 1, a check that the clipping left the torques unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...errors import ModelError
from ...results import Check, Result, live
from .._base import Bool, Int, Num, Spec, Str, VariantBase, field
from .._kinds import Kind, VariantStage, register
from ._tuning import tune

__all__ = ["NIMCSpec", "TuningSpec", "TuningResult", "NIMCGainsResult", "ise_cost"]

Six = tuple[Num, Num, Num, Num, Num, Num]
Three = tuple[Num, Num, Num]
AXES = ("x", "y", "z", "φ", "θ", "ψ")
_T3 = (
    (1.0, 1.0, 1.0, 0.09, 0.26, 0.05),
    (-26.4259, -26.3627, -27.2277, -14.8134, -16.1561, -14.3431),
)


class TuningSpec(Spec):
    """Gain tuning by a cost on batched simulations (differential evolution)."""

    cost: Literal["ise", "inner"] = field(
        "ise",
        doc="`ise`: (11), ‖e_η‖² + ‖e_ξ‖² over the 12 gains; `inner`: (16), "
        "‖e_ξ‖² + weight ‖u_η‖² over the 6 inner (φ, θ, ψ) gains",
    )
    scenario: Str = field("", doc="the design scenario flown (default: the first)")
    fidelity: Literal["ideal", "realistic"] = field("realistic", doc="fidelity of the flights")
    delay: Bool = field(True, doc="with the one-sample computation delay (realistic only)")
    weight: Num = field(
        100.0, ge=0, unit="m²/(N m)²", doc="(16): the weight of ‖u_η‖² (unspecified in the paper)"
    )
    runs: Int = field(1, ge=1, le=100, doc="initial states of the scenario per candidate")
    duration: Num | None = field(
        None, gt=0, unit="s", doc="flight length (default: the scenario's)"
    )
    span: Num = field(3.0, gt=1, unit="-", doc="search box: each μ and β within [x0/span, x0·span]")
    iterations: Int = field(6, ge=1, le=200, doc="generations of differential evolution")
    population: Int = field(3, ge=1, le=50, doc="candidates per tuned gain and generation")
    stable_with_delay: Bool = field(
        True, doc="reject gain sets whose sampled attitude loop with delay has ρ ≥ 1"
    )
    seed: Int = field(0, ge=0, doc="seed of the optimiser")


class NIMCSpec(VariantBase):
    """A NIMC variant: law, gains, bounds, clipping and (optionally) tuning."""

    kind: Literal["nimc"]
    rate_hz: Num = field(200.0, gt=0, unit="Hz", doc="attitude-loop rate (realistic fidelity)")
    position_every: Int = field(
        2, ge=1, le=100, doc="the position loop runs every this many attitude samples"
    )
    law: Literal["pd", "nested"] = field(
        "pd", doc="position law: `pd` (9) or `nested` saturation (14)–(15)"
    )
    mu: Six = field(_T3[0], unit="s", doc="μ of x, y, z, φ, θ, ψ (default: Table III, μ_x = 1)")
    beta: Six = field(_T3[1], unit="-", doc="β of x, y, z, φ, θ, ψ (default: Table III)")
    U: Three = field((1.181, 1.181, 4.667), unit="m/s²", doc="bounds U_x, U_y, U_z of (14)")
    eps_c: Num = field(18.0, gt=0, lt=90, unit="deg", doc="largest tilt ε_c of (13b)")
    tilt_max: Num = field(30.0, gt=0, lt=90, unit="deg", doc="limit on φ_r and θ_r (Table II)")
    clipping: Literal["naive", "compensate"] = field(
        "naive", doc="mixer clipping: each rotor alone, or Algorithm 1 (torques kept)"
    )
    expect_runaway: tuple[Literal["ideal", "realistic"], ...] = field(
        (),
        doc="fidelities at which the paper reports the u_z < −2 m g runaway for this "
        "variant; each flight checks that it agrees",
    )
    tuning: TuningSpec | None = field(None, doc="tune the gains first; omitted: fly them as given")


# ------------------------------------------------------------------ results


@dataclass(frozen=True, eq=False)
class TuningResult(Result):
    """Stage ``<variant>/tuning``."""

    requested: bool
    cost: str
    scenario: str
    fidelity: str
    delay: bool
    tuned: tuple  # names of the tuned gains
    mu: tuple
    beta: tuple
    mu_start: tuple
    beta_start: tuple
    cost_start: float
    cost_found: float
    cost_ideal_start: float
    cost_ideal_found: float
    calls: int
    candidates: int
    seconds: float
    spectral: tuple
    explanation: str
    history: np.ndarray = None


@dataclass(frozen=True, eq=False)
class NIMCGainsResult(Result):
    """Stage ``<variant>/gains``."""

    law: str
    rate_hz: float
    position_hz: float
    clipping: str
    description: str
    gains: tuple  # {axis, mu, beta, alpha, poles}
    spectral: tuple  # {axis, rho, rho_delay, stable, stable_delay}
    constraints: tuple  # {name, lhs, rhs, unit, relation, verdict, explanation}
    vertical: tuple  # {law, zdot0, min_u_z, max_abs_z, runaway}
    controller: Any = live()
    check_list: tuple = ()


# ------------------------------------------------------------------ helpers


def spectral_rows(mu, beta, tau_m, rate_hz) -> tuple:
    """Spectral radii of the sampled φ, θ, ψ loops, with and without a one-sample delay."""
    from ...controllers.nimc import attitude_spectral_radius

    rows = []
    for i, ax in enumerate(AXES[3:]):
        kw = dict(tau_m=tau_m, ts=1.0 / rate_hz)
        r0 = attitude_spectral_radius(mu[3 + i], beta[3 + i], **kw)
        r1 = attitude_spectral_radius(mu[3 + i], beta[3 + i], delay=True, **kw)
        rows.append(
            {
                "axis": ax,
                "mu": float(mu[3 + i]),
                "beta": float(beta[3 + i]),
                "rho": r0,
                "rho_delay": r1,
                "stable": r0 < 1,
                "stable_delay": r1 < 1,
            }
        )
    return tuple(rows)


def _tau_m(ctx) -> float:
    return max(float(r.tau_m) for r in ctx.vehicle.vehicle.rotors)


def _controller(ctx, mu, beta):
    from ...controllers.nimc import NIMCController

    s = ctx.spec
    return NIMCController(
        ctx.vehicle.vehicle,
        mu,
        beta,
        law=s.law,
        U=s.U,
        rate_hz=s.rate_hz,
        position_every=s.position_every,
        tilt_max=math.radians(s.tilt_max),
        clipping=s.clipping,
    )


def ise_cost(
    ctx,
    scenario_name,
    mu,
    beta,
    *,
    cost="ise",
    fidelity="realistic",
    delay=True,
    weight=100.0,
    runs=1,
    duration=None,
) -> np.ndarray:
    """The cost (11) or (16) of S gain sets flown in one batched simulation.

    Parameters
    ----------
    ctx : VariantContext
    scenario_name : str
    mu, beta : (S, 6) arrays
        Candidate gains (μ in s).
    cost : {"ise", "inner"}
        (11): mean of ‖e_η‖² + ‖e_ξ‖² (rad², m²); (16): mean of ‖e_ξ‖² + weight ‖u_η‖².
    fidelity : {"ideal", "realistic"}
    delay : bool
    weight : float, m²/(N m)²
    runs : int
        Initial states of the scenario per candidate (the same for each candidate).
    duration : float, s, optional

    Returns
    -------
    (S,) array
        The cost per candidate, averaged over its runs; a run that did not reach the end
        costs 1e6.
    """
    from ...sim import Fidelity, simulate
    from .. import _scenarios as sc
    from .._stages import _sensors

    d = ctx.design
    scen = d.scenarios[scenario_name]
    mu = np.atleast_2d(np.asarray(mu, float))
    beta = np.atleast_2d(np.asarray(beta, float))
    S = mu.shape[0]
    x0 = sc.initial_states(d.simulation.seed, scen, ctx.model.trim_state, 0.0)[:runs]
    X0 = np.repeat(x0, S, axis=0)  # candidate-major: rows s*runs .. s*runs+runs-1
    ctl = _controller(ctx, np.repeat(mu, runs, axis=0), np.repeat(beta, runs, axis=0))
    f = sc.reference_function(scen, ctx.model.trim_state[:3])
    fid = (
        Fidelity.ideal()
        if fidelity == "ideal"
        else Fidelity.realistic(controller_delay=bool(delay))
    )
    T = float(duration or scen.duration)
    dec = max(1, int(round(d.simulation.physics_hz / 100.0)))
    res = simulate(
        ctx.vehicle.sim_vehicle,
        ctl,
        X0,
        T,
        dt=1.0 / d.simulation.physics_hz,
        fidelity=fid,
        ref=f,
        sensors=_sensors(d.simulation),
        seed=d.simulation.seed,
        decimate=dec,
    )
    rec = ctl.record()
    p_ref = np.array([f(float(t))[:3] for t in res.t])
    e_pos = np.sum((res.x[..., :3] - p_ref[None]) ** 2, axis=-1)
    e_pos = np.where(res.valid, e_pos, 0.0).mean(axis=1)
    second = rec["e_att2"] if cost == "ise" else weight * rec["tau2"]
    second = second.mean(axis=1) if second.size else 0.0
    c = e_pos + second
    c = np.where(res.ok & np.isfinite(c), c, 1e6)
    return c.reshape(S, runs).mean(axis=1)


# ------------------------------------------------------------------ stages


def tuning(ctx) -> TuningResult:
    """Tune the gains (when asked) by the cost on batched simulations; else the gains as given."""
    from ...controllers.nimc import attitude_spectral_radius

    s = ctx.spec
    mu0, beta0 = np.asarray(s.mu, float), np.asarray(s.beta, float)
    tm = _tau_m(ctx)
    if s.tuning is None:
        return TuningResult(
            requested=False,
            cost="",
            scenario="",
            fidelity="",
            delay=False,
            tuned=(),
            mu=tuple(mu0),
            beta=tuple(beta0),
            mu_start=tuple(mu0),
            beta_start=tuple(beta0),
            cost_start=math.nan,
            cost_found=math.nan,
            cost_ideal_start=math.nan,
            cost_ideal_found=math.nan,
            calls=0,
            candidates=0,
            seconds=0.0,
            spectral=spectral_rows(mu0, beta0, tm, s.rate_hz),
            explanation="no tuning: the gains as given",
            history=np.zeros(0),
        )
    t = s.tuning
    sname = t.scenario or next(iter(ctx.design.scenarios))
    if sname not in ctx.design.scenarios:
        raise ModelError(f"controllers.{ctx.name}.tuning.scenario: no scenario {sname!r}")
    idx = list(range(6)) if t.cost == "ise" else [3, 4, 5]
    # parameters: log μ and log(−β) of the tuned axes
    p0 = np.r_[np.log(mu0[idx]), np.log(-beta0[idx])]
    k = len(idx)
    span = math.log(t.span)

    def gains_of(P):
        P = np.atleast_2d(P)
        mu = np.tile(mu0, (P.shape[0], 1))
        beta = np.tile(beta0, (P.shape[0], 1))
        mu[:, idx] = np.exp(P[:, :k])
        beta[:, idx] = -np.exp(P[:, k:])
        return mu, beta

    def evaluate(P):
        mu, beta = gains_of(P)
        c = ise_cost(
            ctx,
            sname,
            mu,
            beta,
            cost=t.cost,
            fidelity=t.fidelity,
            delay=t.delay,
            weight=t.weight,
            runs=t.runs,
            duration=t.duration,
        )
        if t.stable_with_delay:
            for j in range(mu.shape[0]):
                for a in (3, 4, 5):
                    r = attitude_spectral_radius(
                        mu[j, a], beta[j, a], tau_m=tm, ts=1.0 / s.rate_hz, delay=True
                    )
                    if r >= 1.0:
                        c[j] += 1e3 * (1.0 + r)
        return c

    out = tune(
        evaluate,
        p0,
        p0 - span,
        p0 + span,
        iterations=t.iterations,
        population=t.population,
        seed=t.seed,
    )
    mu, beta = gains_of(out.x)
    mu, beta = mu[0], beta[0]
    # the same cost at ideal fidelity (MIL), start and found in one batched call
    ideal = ise_cost(
        ctx,
        sname,
        np.vstack([mu0, mu]),
        np.vstack([beta0, beta]),
        cost=t.cost,
        fidelity="ideal",
        weight=t.weight,
        runs=t.runs,
        duration=t.duration,
    )
    names = tuple(f"{n}_{AXES[i]}" for n in ("μ", "β") for i in idx)
    return TuningResult(
        requested=True,
        cost=t.cost,
        scenario=sname,
        fidelity=t.fidelity,
        delay=bool(t.delay and t.fidelity == "realistic"),
        tuned=names,
        mu=tuple(float(v) for v in mu),
        beta=tuple(float(v) for v in beta),
        mu_start=tuple(mu0),
        beta_start=tuple(beta0),
        cost_start=out.cost_start,
        cost_found=out.cost,
        cost_ideal_start=float(ideal[0]),
        cost_ideal_found=float(ideal[1]),
        calls=out.calls,
        candidates=out.candidates,
        seconds=round(out.seconds, 2),
        spectral=spectral_rows(mu, beta, tm, s.rate_hz),
        explanation=(
            f"differential evolution over {len(names)} gains ({'ISE (11)' if t.cost == 'ise' else 'cost (16)'} "
            f"on scenario {sname!r} at {t.fidelity} fidelity"
            + (" with the one-sample delay" if t.delay and t.fidelity == "realistic" else "")
            + f"): cost {out.cost_start:.4g} at the start, {out.cost:.4g} found "
            f"(1e6 is the penalty of a run that did not reach the end); at ideal fidelity "
            f"{ideal[0]:.4g} and {ideal[1]:.4g}; "
            f"{out.calls} batched simulator calls, {out.candidates} candidates, "
            f"{out.seconds:.1f} s"
        ),
        history=out.history,
    )


def gains(ctx, tuning) -> NIMCGainsResult:
    """The gains flown, poles, spectral radii, 1-D vertical check and (nested) (13)."""
    from ...controllers.nimc import constraint_check, vertical_check

    s = ctx.spec
    v = ctx.vehicle.vehicle
    mu, beta = np.asarray(tuning.mu, float), np.asarray(tuning.beta, float)
    tm = _tau_m(ctx)
    rows = []
    for i, ax in enumerate(AXES):
        rows.append(
            {
                "axis": ax,
                "mu": float(mu[i]),
                "beta": float(beta[i]),
                "alpha": float(1.0 - beta[i]),
                "poles": [-1.0 / float(mu[i]), float(beta[i] / mu[i])],
            }
        )
    cons = ()
    checks = []
    cap = v.thrust_cap if v.thrust_cap is not None else math.inf
    if s.law == "nested":
        cons = tuple(
            {
                "name": c.name,
                "lhs": c.lhs,
                "rhs": c.rhs,
                "unit": c.unit,
                "relation": c.relation,
                "verdict": bool(c.verdict),
                "explanation": c.explanation,
            }
            for c in constraint_check(s.U, s.eps_c, float(v.mass), float(v.g), cap)
        )
        for c in cons:
            checks.append(
                Check(
                    c["name"],
                    "feasibility",
                    c["verdict"],
                    c["lhs"],
                    c["rhs"],
                    c["unit"],
                    c["relation"],
                    "",
                    ctx.name,
                    "",
                    c["explanation"],
                )
            )
    pos_hz = s.rate_hz / s.position_every
    vert = []
    for z0 in (0.3, 0.6, 1.0):
        vc = vertical_check(
            s.law,
            z0,
            mu=mu[2],
            beta=beta[2],
            U=s.U[2],
            m=float(v.mass),
            g=float(v.g),
            tau_m=tm,
            thrust_max=cap,
            rate_hz=pos_hz,
            physics_hz=ctx.design.simulation.physics_hz,
        )
        vert.append(
            {
                "law": s.law,
                "zdot0": z0,
                "min_u_z": vc.min_u_z,
                "max_abs_z": vc.max_abs_z,
                "runaway": bool(vc.runaway),
            }
        )
    law = "PD (9)" if s.law == "pd" else "nested saturation (14)–(15)"
    desc = (
        f"NIMC, position {law} at {pos_hz:g} Hz, attitude (10) at {s.rate_hz:g} Hz, "
        f"{'naive' if s.clipping == 'naive' else 'Algorithm 1'} clipping"
        + (f", gains tuned by {tuning.cost}" if tuning.requested else "")
    )
    return NIMCGainsResult(
        law=s.law,
        rate_hz=float(s.rate_hz),
        position_hz=float(pos_hz),
        clipping=s.clipping,
        description=desc,
        gains=tuple(rows),
        spectral=spectral_rows(mu, beta, tm, s.rate_hz),
        constraints=cons,
        vertical=tuple(vert),
        controller=_controller(ctx, mu, beta),
        check_list=tuple(checks),
    )


def controller(ctx, results):
    return results["gains"].controller


def describe(ctx, results) -> str:
    return results["gains"].description


def analyse(ctx, results, sname, scenario, fidelity, sim, p_ref) -> list:
    """The paper's claim about the flight (runaway or not) with its numbers; Algorithm 1's torques.

    Runaway: the position loop asked for u_z < −2 m g in some run (the commanded thrust
    then exceeds the weight while the loop wants down).  The altitude spike is the largest
    |z − z_ref| once the reference has been constant for 4 s (the whole flight for a hold).
    """
    ctl = results["gains"].controller
    rec = sim.info.get("controller_record") or ctl.record()
    if rec["u_z"].size == 0:
        return []
    m, g = ctl.m, ctl.g
    uz = rec["u_z"]
    min_uz = float(np.min(uz))
    below1 = float(np.mean(uz < -m * g))
    below2 = float(np.mean(uz < -2 * m * g))
    cap = float(np.mean(rec["cap"]))
    clip = float(np.mean(rec["clip"]))
    zr = p_ref[:, 2]
    changes = np.nonzero(np.abs(np.diff(zr)) > 0)[0]
    t_last = float(sim.t[changes[-1] + 1]) if changes.size else 0.0
    settle = t_last + 4.0 if changes.size else 0.0
    late = sim.t >= settle
    dz = np.abs(sim.x[..., 2] - zr[None])
    # a run that ended early: its largest deviation after the last reference change
    after = sim.t >= (t_last if changes.size else 0.0)
    window = np.where(sim.ok[:, None], late[None, :], after[None, :]) & sim.valid
    spike = float(np.max(np.where(window, dz, 0.0))) if window.any() else math.nan
    n_bad = int((~sim.ok).sum())
    expect = fidelity in ctx.spec.expect_runaway
    got = min_uz < -2 * m * g
    nums = (
        f"min u_z = {min_uz:.4g} N against −m g = {-m * g:.4g} N and −2 m g = {-2 * m * g:.4g} N; "
        f"u_z < −m g in {100 * below1:.1f} % and < −2 m g in {100 * below2:.1f} % of the position "
        f"samples; thrust at the cap {100 * cap:.1f} %, a rotor clipped {100 * clip:.1f} % of the "
        f"attitude samples; altitude spike {spike:.4g} m after t = {settle:g} s; "
        f"{n_bad} of {sim.n} runs did not reach the end"
    )
    out = [
        Check(
            "u_z < −2 m g runaway, as the paper reports"
            if expect
            else "no u_z < −2 m g runaway, as the paper reports",
            "prediction",
            bool(got == expect),
            min_uz,
            -2 * m * g,
            "N",
            "<" if expect else ">=",
            fidelity,
            ctx.name,
            sname,
            nums,
        )
    ]
    if ctl.clipping == "compensate":
        dt = float(np.max(rec["dtau"])) if rec["dtau"].size else 0.0
        wide = float(np.mean(rec["spread"])) if rec["spread"].size else 0.0
        out.append(
            Check(
                "Algorithm 1 keeps u_φ, u_θ, u_ψ where the speeds' spread fits",
                "prediction",
                bool(dt <= 1e-9),
                dt,
                1e-9,
                "N m",
                "<=",
                fidelity,
                ctx.name,
                sname,
                f"largest change of a torque by the clipping over {rec['dtau'].size} samples: "
                f"{dt:.3g} N m (the shift is along the torque rows' null direction); in "
                f"{100 * wide:.1f} % of the samples the squared speeds spread more than Ω_max², "
                f"so the final clip changed the torques there",
            )
        )
    return out


def check(design, name, spec) -> list:
    """Cross-field checks: the tuning scenario exists."""
    out = []
    t = spec.tuning
    if t is not None and t.scenario and t.scenario not in design.scenarios:
        out.append(
            (
                "tuning.scenario",
                f"no scenario {t.scenario!r}; the design has "
                + ", ".join(sorted(design.scenarios)),
            )
        )
    return out


register(
    Kind(
        name="nimc",
        config=NIMCSpec,
        summary="Bebop 2 SIL study: nonlinear internal-model PD (9)-(10) or nested saturation "
        "(14)-(15), two rates, naive or Algorithm 1 clipping, optional ISE/(16) tuning.",
        plants=("hover",),
        needs="a quadrotor about hover with a mixer (6); position references",
        stages=(
            VariantStage("tuning", tuning, (), "gain tuning by a cost on batched simulations"),
            VariantStage("gains", gains, ("tuning",), "gains, spectral radii, (13), 1-D check"),
        ),
        controller=controller,
        describe=describe,
        analyse=analyse,
        check=check,
    )
)
