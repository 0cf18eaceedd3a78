"""Kind ``hinf_loopsyn``: Glover–McFarlane H∞ loop shaping, certified reduction, certificates.

Stages per variant: ``synthesis`` (loopsyn to a target loop, or ncfsyn with a weight),
``reduction`` (certified coprime-factor order reduction, Tustin discretisation at the
variant's rate) and ``certificates`` (ncfmargin, Lyapunov and bounded-real LMIs, disk
margins, b(G_s, K_s)).  All three work on the model stage's scaled plant, in series
with the actuator model when ``model.actuator``.

Flown as :class:`~workbench.controllers.RotorFailureController` on a rotor-failure
model (feedback-linearising law, altitude loop, allocation to the remaining rotors)
or :class:`~workbench.controllers.HoverLoopController` on a hover model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ...errors import ModelError, NumericalError
from ...results import Check, Result, live
from .._base import Bool, Int, Num, Spec, Str, VariantBase, field, rationale_field
from .._kinds import Kind, VariantStage, register
from ._lti import diag_tf, frequency_grid, response, sigma, step

__all__ = [
    "HinfLoopsynSpec",
    "SynthesisResult",
    "ReductionResult",
    "CertificatesResult",
    "loop_functions",
    "disturbance_steps",
]


# ------------------------------------------------------------------ the design-file table


class TargetSpec(Spec):
    """Target loop shape G_d(s), the same on every channel."""

    rationale: Str | None = rationale_field()
    kind: Literal["integrator", "lag", "pid"] = field(
        "integrator",
        doc="`integrator`: G_d = ω_c/s; `lag`: G_d = gain/(tau s + 1); `pid` "
        "(hover models): the double-integrator shape k/(s + a) · Π(s + ω_j)/s · "
        "1/(s/ω_r + 1)², −20 dB/decade at the crossover, integral action below "
        "the corners, each channel with its own rotational damping a",
    )
    crossover: Num | None = field(
        None, gt=0, unit="rad/s", doc="ω_c of the integrator or pid target (default 10)"
    )
    corners: tuple[Num, ...] | None = field(
        None,
        unit="rad/s",
        doc="pid: corner frequencies ω_j, each below the crossover (default ω_c/3, ω_c/5)",
    )
    rolloff: Num | None = field(
        None,
        gt=0,
        unit="rad/s",
        doc="pid: roll-off corner ω_r above the crossover (default 8 ω_c); lag: when given, "
        "G_d gains the same second-order roll-off 1/(s/ω_r + 1)²",
    )
    gain: Num | None = field(None, gt=0, unit="-", doc="DC gain of the lag target (lag only)")
    tau: Num | None = field(None, gt=0, unit="s", doc="time constant of the lag target (lag only)")

    def resolved(self) -> tuple:
        if self.kind in ("integrator", "pid"):
            return (self.crossover if self.crossover is not None else 10.0,)
        return (
            self.gain if self.gain is not None else 1000.0,
            self.tau if self.tau is not None else 10.0,
        )


class WeightSpec(Spec):
    """ncfsyn pre-compensator W1 = gain (s + zero)/s on every channel (zero = 0: W1 = gain)."""

    gain: Num = field(1.0, gt=0, unit="-", doc="W1 gain")
    zero: Num = field(0.0, ge=0, unit="rad/s", doc="W1 PI zero; 0 for a static W1")


class ScalingSpec(Spec):
    """Input and output scalings of the design plant, G_scaled = Dy⁻¹ G Du."""

    inputs: Literal["auto"] | tuple[Num, ...] = field(
        "auto",
        unit="plant input units",
        doc="Du diagonal; `auto` takes the model's physical scales",
    )
    outputs: Literal["auto"] | tuple[Num, ...] = field(
        "auto",
        unit="plant output units",
        doc="Dy diagonal; `auto` takes the model's physical scales",
    )


class SynthesisSpec(Spec):
    """H∞ loop-shaping synthesis."""

    rationale: Str | None = rationale_field()
    method: Literal["loopsyn", "ncfsyn"] = field(
        doc="`loopsyn`: shape to a target loop; `ncfsyn`: Glover–McFarlane with the weight W1"
    )
    gamma_factor: Num = field(1.1, ge=1.0, unit="-", doc="γ = gamma_factor · γ_min")
    target: TargetSpec = field(TargetSpec, doc="loopsyn target loop")
    weights: WeightSpec = field(WeightSpec, doc="ncfsyn weight W1")
    scaling: ScalingSpec = field(ScalingSpec, doc="plant scalings (rotor_failure models)")


class ReductionSpec(Spec):
    """Controller order reduction."""

    rationale: Str | None = rationale_field()
    method: Literal["certified", "fixed", "none"] = field(
        "certified",
        doc="`certified`: smallest order whose closed loop is stable and keeps "
        "the margin; `fixed`: the given order; `none`: keep the full order",
    )
    order: Int | None = field(None, ge=1, doc="the order for method = 'fixed'")
    nugap: Bool = field(False, doc="also certify with the ν-gap (less conservative, slower)")
    margin_keep: Num = field(
        2 / 3,
        gt=0,
        le=1,
        unit="-",
        doc="the reduced loop must keep this fraction of the full loop's ncfmargin (certified)",
    )


class CertificatesSpec(Spec):
    """Certificates computed on the reduced, discretised loop."""

    rationale: Str | None = rationale_field()
    lyapunov: Bool = field(True, doc="Lyapunov LMI: the discrete closed loop is stable")
    bounded_real: Bool = field(
        True,
        doc="bounded-real LMI: a certified bound on the peak sensitivity M_s = ‖(I + G K_r)⁻¹‖∞",
    )
    hinf_max: Num = field(
        2.0, gt=0, unit="-", doc="the certified M_s bound must not exceed this (2 = 6 dB)"
    )
    ncfmargin_min: Num = field(
        0.01,
        gt=0,
        lt=1,
        unit="-",
        doc="the reduced loop's b(G, K_r) on the scaled design plant must "
        "be at least this (it depends on the scaling)",
    )
    disk_margin_min: Num | None = field(
        None,
        gt=0,
        unit="-",
        doc="smallest loop-at-a-time disk margin α at the plant input "
        "(0.54 guarantees ±30° and ±4.8 dB); omitted: reported only",
    )
    disk_margin_multiloop_min: Num | None = field(
        None,
        gt=0,
        unit="-",
        doc="smallest multiloop disk margin α at the plant input (0.5: "
        "±28° and ±4.4 dB); omitted: reported only",
    )
    b_shaped_min: Num | None = field(
        None,
        gt=0,
        lt=1,
        unit="-",
        doc="b(G_s, K_s) of the shaped design must be at least this "
        "(0.3, i.e. γ ≤ 3.3, is the usual rule); omitted: "
        "reported only",
    )


class InnerLoopSpec(Spec):
    """The loop that runs in the simulator around the reduced K."""

    rationale: Str | None = rationale_field()
    law: Literal["rates", "exact"] = field(
        "rates",
        doc="rotor_failure: feedback-linearising law u = α(x) + β(x) v; `rates` "
        "cancels the gyroscopic terms, `exact` also the attitude kinematics",
    )
    clipping: Literal["priority", "naive", "none"] = field(
        "priority",
        doc="when a rotor would need negative thrust: `priority` holds it at 0 and "
        "keeps thrust and the free moment; `naive` clips each force alone; "
        "`none`: no zero-thrust floor, signed speed commands (for "
        "`vehicle.reversible_rotors`)",
    )
    force_rate_max: Num = field(
        0.0, ge=0, unit="N/s", doc="largest rate of change of each rotor force; 0: none"
    )
    altitude_kp: Num = field(4.0, ge=0, unit="1/s²", doc="altitude loop P gain (rotor_failure)")
    altitude_kd: Num = field(3.0, ge=0, unit="1/s", doc="altitude loop D gain (rotor_failure)")
    altitude_ki: Num = field(0.0, ge=0, unit="1/s³", doc="altitude loop I gain (rotor_failure)")
    ref_filter: tuple[Num, ...] = field(
        (),
        unit="rad/s",
        doc="hover: reference prefilter poles Π ω/(s + ω), so a "
        "set-point step does not saturate the rotors (the "
        "loop itself is unchanged); empty: none",
    )


class HinfLoopsynSpec(VariantBase):
    """An H∞ loop-shaping controller variant."""

    kind: Literal["hinf_loopsyn"]
    synthesis: SynthesisSpec = field(doc="the synthesis")
    reduction: ReductionSpec = field(ReductionSpec, doc="order reduction")
    certificates: CertificatesSpec = field(CertificatesSpec, doc="certificates")
    inner_loop: InnerLoopSpec = field(InnerLoopSpec, doc="the loop around K in the simulator")


# ------------------------------------------------------------------ stage results


@dataclass(frozen=True, eq=False)
class SynthesisResult(Result):
    """Stage ``<variant>/synthesis``."""

    method: str
    target: str
    design_plant: str
    crossover: float
    order: int
    gamma_min: float
    gamma: float
    ncfmargin: float
    b_shaped: float
    quantities: tuple
    fit: tuple
    omega: np.ndarray
    sv_plant: np.ndarray
    sv_shaped: np.ndarray
    sv_loop: np.ndarray
    cl_poles: np.ndarray
    sv_target: np.ndarray | None = None
    K: Any = live()
    result: Any = live()
    Gs: Any = live()
    Ks: Any = live()
    G: Any = live()


@dataclass(frozen=True, eq=False)
class ReductionResult(Result):
    """Stage ``<variant>/reduction``."""

    method: str
    full_order: int
    order: int
    table: tuple
    columns: tuple
    b_full: float
    rule: str
    rate_hz: float
    discretisation: str
    hsv: np.ndarray
    omega: np.ndarray
    sv_full: np.ndarray
    sv_reduced: np.ndarray
    t_step: np.ndarray
    step_full: np.ndarray
    step_reduced: np.ndarray
    K_full: Any = live()
    K_reduced: Any = live()
    K_discrete: Any = live()
    order_table: Any = live()


@dataclass(frozen=True, eq=False)
class CertificatesResult(Result):
    """Stage ``<variant>/certificates``."""

    items: tuple
    margins: dict
    cl_poles_discrete: np.ndarray
    loops: dict = dataclasses.field(default_factory=dict)
    loops_summary: dict = dataclasses.field(default_factory=dict)
    sensitivity: Any = live()
    closed_loop_discrete: Any = live()
    check_list: tuple = live(())

    def checks(self) -> tuple:
        return self.check_list


# ------------------------------------------------------------------ stages


def _plant(ctx):
    """The design plant of this variant: scaled, with actuators when model.actuator."""
    return ctx.model.design_plant(ctx.spec.rate_hz)


def _design_plant_text(ctx) -> str:
    m, rate = ctx.model, ctx.spec.rate_hz
    G = _plant(ctx)
    base = (
        "the scaled rotor-failure model" if m.kind == "rotor_failure" else "the scaled hover model"
    )
    if m.actuator is None:
        return f"{base} alone ({m.plant.nstates} states): no motor lag and no sampling delay"
    return (
        f"{base} in series with, on each of its {m.scaled.ninputs} inputs, the motor lag "
        f"1/({m.actuator['tau_m']:g} s + 1) and a first-order Padé approximation of "
        f"{1e3 * 1.5 / rate:g} ms of delay (1.5 samples at {rate:g} Hz: ZOH plus the "
        f"one-sample computation delay); {G.nstates} states. The controller runs on the "
        f"model's scaled inputs and outputs; the lag and delay states are only in the "
        f"design plant"
    )


def synthesise(ctx) -> SynthesisResult:
    """H∞ loop-shaping controller for the variant's design plant.

    ``loopsyn`` shapes the plant to the target loop and robustifies it with the
    Glover–McFarlane design; ``ncfsyn`` uses the given weight W1.  The returned K is
    for the design plant, negative feedback.
    """
    import control as ct

    from ... import synthesis as syn

    G = _plant(ctx)
    n = G.noutputs
    spec = ctx.spec.synthesis
    if spec.method == "loopsyn":
        tg = spec.target
        if tg.kind == "integrator":
            (wc0,) = tg.resolved()
            Gd, tdesc = ct.tf([wc0], [1.0, 0.0]), f"G_d = {wc0:g}/s per loop"
        elif tg.kind == "pid":
            (wc0,) = tg.resolved()
            Gd = ctx.model.linear.target_loop(wc0, tg.corners, tg.rolloff)
            corners = tg.corners if tg.corners is not None else (wc0 / 3, wc0 / 5)
            tdesc = (
                "G_d = k/(s + a) · "
                + "".join(f"(s + {w:g})" for w in corners)
                + f"/s^{len(corners)} · 1/(s/{tg.rolloff or 8 * wc0:g} + 1)² per loop, "
                f"|G_d(j{wc0:g})| = 1, a = the channel's rotational damping"
            )
        else:
            gain, tau = tg.resolved()
            Gd, tdesc = ct.tf([gain], [tau, 1.0]), f"G_d = {gain:g}/({tau:g} s + 1) per loop"
            if tg.rolloff is not None:  # second-order roll-off: less noise through K
                wr = float(tg.rolloff)
                Gd = Gd * ct.tf([1.0], [1.0 / wr, 1.0]) ** 2
                tdesc = f"G_d = {gain:g}/({tau:g} s + 1) · 1/(s/{wr:g} + 1)² per loop"
        res = syn.loopsyn(G, Gd, factor=spec.gamma_factor)
        Gs, Ks, wc = res.design.Gs, res.design.Ks, float(res.crossover)
        m_out, m_in = res.margins_output, res.margins_input
    else:
        w = spec.weights
        W1 = diag_tf([w.gain, w.gain * w.zero], [1.0, 0.0], n) if w.zero > 0 else w.gain
        res = syn.ncfsyn(G, W1=W1, factor=spec.gamma_factor)
        Gd, Gs, Ks = None, res.Gs, res.Ks
        tdesc = f"W1 = {w.gain:g}(s + {w.zero:g})/s per loop" if w.zero else f"W1 = {w.gain:g}"
        m_out, m_in = syn.margins(G * res.K), syn.margins(res.K * G)
        wc = float(
            np.median(
                [lm.pm_frequency for lm in m_out.loops if math.isfinite(lm.pm_frequency)] or [10.0]
            )
        )
    K = res.K
    if not m_out.stable:
        raise NumericalError("synthesis: the designed closed loop is unstable")
    omega = frequency_grid(wc)
    sv_target = None
    if Gd is not None:
        sv_target = np.abs(np.asarray(ct.frequency_response(Gd, omega).magnitude)).reshape(1, -1)
    b = float(syn.ncfmargin(G, K))
    b_shaped = float(syn.ncfmargin(Gs, Ks))
    q = [
        {
            "name": "γ_min (optimal for the shaped plant)",
            "value": float(res.gamma_min),
            "unit": "-",
        },
        {"name": "γ (achieved)", "value": float(res.gamma), "unit": "-"},
        {"name": "b(G_s, K_s) of the shaped design", "value": b_shaped, "unit": "-"},
        {"name": "b(G, K) = ncfmargin", "value": b, "unit": "-"},
        {
            "name": "multiloop disk margin at the plant output",
            "value": float(m_out.disk_margin_multiloop),
            "unit": "-",
        },
        {
            "name": "multiloop disk margin at the plant input",
            "value": float(m_in.disk_margin_multiloop),
            "unit": "-",
        },
    ]
    for where, m in (("output", m_out), ("input", m_in)):
        for lm in m.loops:
            ch = f"loop {lm.channel + 1} at the plant {where}"
            q += [
                {"name": f"{ch}: gain margin", "value": float(lm.gain_margin), "unit": "×"},
                {"name": f"{ch}: phase margin", "value": float(lm.phase_margin), "unit": "deg"},
                {"name": f"{ch}: disk margin α", "value": float(lm.disk_margin), "unit": "-"},
            ]
    return SynthesisResult(
        method=spec.method,
        target=tdesc,
        design_plant=_design_plant_text(ctx),
        crossover=wc,
        order=int(K.nstates),
        gamma_min=float(res.gamma_min),
        gamma=float(res.gamma),
        ncfmargin=b,
        b_shaped=b_shaped,
        quantities=tuple(q),
        fit=tuple(r.to_dict() for r in getattr(res, "fit_achieved", ())),
        omega=omega,
        sv_plant=sigma(G, omega),
        sv_shaped=sigma(Gs, omega),
        sv_loop=sigma(G * K, omega),
        cl_poles=np.asarray(m_out.closed_loop_poles),
        sv_target=sv_target,
        K=K,
        result=res,
        Gs=Gs,
        Ks=Ks,
        G=G,
    )


def reduce_order(ctx, synthesis: SynthesisResult) -> ReductionResult:
    """Certified order reduction of the controller and its Tustin discretisation.

    ``certified`` takes the smallest order whose coprime-factor reduction is
    guaranteed to stabilise the plant and keeps ``margin_keep`` of b(G, K)
    (:func:`workbench.synthesis.reduce_controller`); ``fixed`` takes the given order
    from the same table (certified or not, which the table shows).
    """
    import control as ct

    from ... import synthesis as syn

    spec = ctx.spec.reduction
    G, K = synthesis.G, synthesis.K
    full = int(K.nstates)
    table = syn.reduce_controller(G, K, min_fraction=spec.margin_keep, use_nugap=spec.nugap)
    rows = tuple(r.to_dict() for r in table.rows)
    if spec.method == "none":
        Kr, order, rule = K, full, "No reduction asked for."
    elif spec.method == "fixed":
        if spec.order is None:
            raise ModelError(
                f"controllers.{ctx.name}.reduction.order: missing; expected an "
                f"integer >= 1 when method = 'fixed'"
            )
        if spec.order > full:
            raise ModelError(
                f"controllers.{ctx.name}.reduction.order = {spec.order}: the "
                f"controller has {full} states"
            )
        order = spec.order
        Kr = syn.ncfmr(K, order).K if order < full else K
        row = next(r for r in table.rows if r.order == order)
        rule = f"Fixed order {order}: " + (
            "certified." if row.verdict else "NOT certified by the table's rule."
        )
    else:
        Kr, order = table.K_reduced, int(table.chosen_order)
        crit = "the coprime-factor bound 2Σσ_i" + (" or the ν-gap" if spec.nugap else "")
        rule = (
            f"Smallest certified order: {crit} below b(G, K) = {table.b_full:.4g}, the "
            f"reduced loop stable and b(G, K_r) ≥ {table.min_fraction:.3g}·b(G, K)."
        )
    rate = ctx.spec.rate_hz
    Kd = ct.sample_system(ct.ss(Kr), 1.0 / rate, method="tustin")
    omega = synthesis.omega
    n = G.noutputs
    t_step = np.linspace(0.0, 8.0 / max(synthesis.crossover, 1e-3), 400)
    T_full = ct.feedback(G * K, np.eye(n))
    T_red = ct.feedback(G * Kr, np.eye(n))
    return ReductionResult(
        method=spec.method,
        full_order=full,
        order=order,
        table=rows,
        columns=("order", "bound", "nugap", "b_reduced", "stable", "verdict"),
        b_full=float(table.b_full),
        rule=rule,
        rate_hz=rate,
        discretisation="Tustin",
        hsv=np.asarray(table.hsv, float),
        omega=omega,
        sv_full=sigma(K, omega),
        sv_reduced=sigma(Kr, omega),
        t_step=t_step,
        step_full=step(T_full, t_step),
        step_reduced=step(T_red, t_step),
        K_full=K,
        K_reduced=Kr,
        K_discrete=Kd,
        order_table=table,
    )


def _sv(M: np.ndarray) -> np.ndarray:
    """(k, W) singular values of a (W, p, q) response, largest first."""
    return np.linalg.svd(M, compute_uv=False).T


def loop_functions(G, K, omega) -> dict:
    """Singular values of the closed-loop functions of the loop G K (negative feedback).

    Each function is formed at every frequency from the responses G(jω) and K(jω):
    S_o = (I + G K)⁻¹ and T_o = G K S_o at the plant output, S_i = (I + K G)⁻¹ and
    T_i = K G S_i at the plant input, K S_o (output disturbance or sensor noise to the
    plant input: the control effort) and S_o G (input disturbance to the output).

    Parameters
    ----------
    G : LTI system
        Continuous plant, ny outputs and nu inputs.
    K : LTI system
        Continuous controller, nu outputs and ny inputs.
    omega : (W,) array
        Frequencies, rad/s.

    Returns
    -------
    dict of str -> (k, W) array
        ``S_out``, ``T_out`` (k = ny), ``S_in``, ``T_in`` (k = nu), ``KS``, ``SG``
        (k = min(ny, nu)): singular values, largest first.

    Examples
    --------
    G = 1/(s + 1) with K = 2: S = (s + 1)/(s + 3), 1/3 at low frequency.

    >>> import control, numpy as np
    >>> f = loop_functions(control.tf([1], [1, 1]), control.tf([2], [1]), np.array([1e-4, 1e4]))
    >>> [round(float(x), 4) for x in f["S_out"][0]], round(float(f["KS"][0, -1]), 4)
    ([0.3333, 1.0], 2.0)
    """
    w = np.asarray(omega, float)
    return _functions(response(G, w), response(K, w), _FUNCTIONS)


_FUNCTIONS = ("S_out", "T_out", "S_in", "T_in", "KS", "SG")


def _functions(Gw: np.ndarray, Kw: np.ndarray, names) -> dict:
    """The singular values of the loop functions ``names`` from the responses (W, ny, nu) of G
    and (W, nu, ny) of K (:func:`loop_functions`); each sensitivity formed only if needed."""
    ny, nu = Gw.shape[1], Gw.shape[2]
    So = Si = None
    if {"S_out", "T_out", "KS", "SG"} & set(names):
        So = np.linalg.inv(np.eye(ny) + Gw @ Kw)
    if {"S_in", "T_in"} & set(names):
        Si = np.linalg.inv(np.eye(nu) + Kw @ Gw)
    make = {
        "S_out": lambda: So,
        "T_out": lambda: Gw @ Kw @ So,
        "S_in": lambda: Si,
        "T_in": lambda: Kw @ Gw @ Si,
        "KS": lambda: Kw @ So,
        "SG": lambda: So @ Gw,
    }
    return {name: _sv(make[name]()) for name in names}


def disturbance_steps(G, K, t) -> dict:
    """Responses of the plant output to unit disturbance steps, loop G K closed.

    Parameters
    ----------
    G : LTI system
        Continuous plant.
    K : LTI system
        Continuous controller (negative feedback).
    t : (T,) array
        Times, s, from 0.

    Returns
    -------
    dict of str -> (T, ny, n) array
        ``output``: y = S_o d for a step d added to the output (n = ny); ``input``:
        y = S_o G d for a step d added to the plant input (n = nu).

    Examples
    --------
    G = 1/(s + 1) with K = 2: an output step is first seen whole, then 1/3 of it stays;
    an input step settles at G S (0) = 1/3.

    >>> import control, numpy as np
    >>> r = disturbance_steps(control.tf([1], [1, 1]), control.tf([2], [1]), np.linspace(0, 8, 81))
    >>> round(float(r["output"][0, 0, 0]), 3), round(float(r["output"][-1, 0, 0]), 3)
    (1.0, 0.333)
    >>> round(float(r["input"][-1, 0, 0]), 3)
    0.333
    """
    import control as ct

    G, K = ct.ss(G), ct.ss(K)
    n = G.noutputs
    S = ct.feedback(ct.ss([], [], [], np.eye(n)), G * K)
    return {"output": step(S, t), "input": step(ct.feedback(G, K), t)}


def _peaks(G, K, omega, f: dict) -> dict:
    """Largest σ of each loop function and its frequency, refined around the grid's peak.

    ``f`` holds the functions' singular values on ``omega`` (:func:`loop_functions`); each is
    refined on 201 frequencies between the grid's neighbours of its peak, the responses of G
    and K at all of them evaluated once. Returns name -> (peak, frequency rad/s).
    """
    names = list(f)
    grid, fine = [], []
    for name in names:
        i = int(np.argmax(f[name][0]))
        lo, hi = omega[max(i - 1, 0)], omega[min(i + 1, len(omega) - 1)]
        grid.append(i)
        fine.append(np.geomspace(lo, hi, 201))
    w = np.concatenate(fine)
    Gw, Kw = response(G, w), response(K, w)
    out = {}
    for k, (name, i, wf) in enumerate(zip(names, grid, fine)):
        part = slice(201 * k, 201 * (k + 1))
        svf = _functions(Gw[part], Kw[part], (name,))[name][0]
        j = int(np.argmax(svf))
        sv = f[name][0]
        out[name] = (
            (float(svf[j]), float(wf[j])) if svf[j] > sv[i] else (float(sv[i]), float(omega[i]))
        )
    return out


def _loops(synthesis, reduction, rate_hz: float) -> tuple[dict, dict]:
    """The loop functions and disturbance steps of the full and the reduced loop."""
    import control as ct

    G = synthesis.G
    K, Kr = reduction.K_full, reduction.K_reduced
    w0 = np.asarray(synthesis.omega, float)
    nyquist = math.pi * rate_hz
    omega = np.geomspace(w0[0], max(w0[-1], 2.0 * nyquist), 400)
    wc = max(float(synthesis.crossover), 1e-3)
    # long enough for the slowest closed-loop mode of either loop to settle (5 time
    # constants), at least 15/ω_c, at most 400/ω_c
    slow = min(
        float(np.min(np.abs(np.linalg.eigvals(np.asarray(ct.feedback(ct.ss(G), ct.ss(C)).A)).real)))
        for C in (K, Kr)
    )
    t_end = min(max(15.0 / wc, 5.0 / max(slow, 1e-12)), 400.0 / wc)
    t = np.linspace(0.0, t_end, 1200)
    arrays: dict = {"omega": omega, "t": t}
    summary: dict = {
        "nyquist": nyquist,
        "crossover": wc,
        "slowest_time_constant": 1.0 / max(slow, 1e-12),
        "settled": bool(t_end >= 5.0 / max(slow, 1e-12)),
    }
    for tag, C in (("full", K), ("reduced", Kr)):
        f = loop_functions(G, C, omega)
        for k, v in f.items():
            arrays[f"{k}_{tag}"] = v
        d = disturbance_steps(G, C, t)
        arrays[f"dist_output_{tag}"] = d["output"]
        arrays[f"dist_input_{tag}"] = d["input"]
        for which, (peak, wpk) in _peaks(G, C, omega, f).items():
            summary[f"peak_{which}_{tag}"] = peak
            summary[f"peak_{which}_{tag}_frequency"] = wpk
        summary[f"KS_nyquist_{tag}"] = float(loop_functions(G, C, np.array([nyquist]))["KS"][0, 0])
        Dk = np.asarray(ct.ss(C).D, float)
        summary[f"K_D_{tag}"] = float(np.linalg.norm(Dk, 2)) if Dk.size else 0.0
        summary[f"dist_output_final_{tag}"] = float(np.max(np.abs(d["output"][-1])))
        summary[f"dist_input_peak_{tag}"] = float(np.max(np.abs(d["input"])))
        summary[f"dist_input_final_{tag}"] = float(np.max(np.abs(d["input"][-1])))
    scale = max(float(np.max(arrays["S_out_full"])), 1e-12)
    summary["input_output_differ"] = bool(
        arrays["S_out_full"].shape != arrays["S_in_full"].shape
        or np.max(np.abs(arrays["S_out_full"] - arrays["S_in_full"])) > 1e-6 * scale
        or np.max(np.abs(arrays["S_out_reduced"] - arrays["S_in_reduced"])) > 1e-6 * scale
    )
    return arrays, summary


def closed_loops(G, K, rate_hz: float):
    """The loops the certificates are about.

    Returns
    -------
    S : StateSpace
        Output sensitivity (I + G K)⁻¹ (negative feedback), continuous time: its H∞
        norm is the peak sensitivity M_s.
    discrete : StateSpace
        The loop G (I + K G)⁻¹ with G discretised by zero-order hold and K by Tustin at
        ``rate_hz`` (what the controller runs); its state matrix is the closed loop's.
    """
    import control as ct

    dt = 1.0 / rate_hz
    n = G.noutputs
    S = ct.feedback(ct.ss([], [], [], np.eye(n)), ct.ss(G) * ct.ss(K))
    disc = ct.feedback(
        ct.sample_system(ct.ss(G), dt, method="zoh"),
        ct.sample_system(ct.ss(K), dt, method="tustin"),
    )
    return S, disc


def certify(ctx, synthesis: SynthesisResult, reduction: ReductionResult) -> CertificatesResult:
    """Certificates of the reduced loop on the design plant G.

    * ncfmargin b(G, K_r) against ``certificates.ncfmargin_min``;
    * a Lyapunov LMI certificate that the discrete loop (G by ZOH, K_r by Tustin at the
      controller rate) is stable;
    * a bounded-real LMI certificate of an upper bound on M_s = ‖(I + G K_r)⁻¹‖∞,
      against ``certificates.hinf_max``;
    * the loop-at-a-time and multiloop disk margins at the plant input (loop K_r G);
    * b(G_s, K_s) of the shaped design against ``certificates.b_shaped_min``.
    The last two are checks only when their threshold is set.
    """
    from ... import synthesis as syn
    from ...certify import lmi

    spec = ctx.spec.certificates
    rate = ctx.spec.rate_hz
    G, Kr = synthesis.G, reduction.K_reduced
    S, disc = closed_loops(G, Kr, rate)
    items = []
    b_shaped = synthesis.b_shaped
    if spec.b_shaped_min is not None:
        lim = spec.b_shaped_min
        items.append(
            {
                "name": "b(G_s, K_s) of the shaped design",
                "value": float(b_shaped),
                "verdict": float(b_shaped) >= lim,
                "limit": lim,
                "relation": ">=",
                "explanation": f"1/b = {1.0 / float(b_shaped):.4g}, at most the achieved γ = "
                f"{synthesis.gamma:.4g} (b ≥ 1/γ for the central controller); b ≥ 0.3 (γ ≤ 3.3) "
                f"is the usual rule for a robust loop-shaping design",
            }
        )
    b = float(syn.ncfmargin(G, Kr))
    items.append(
        {
            "name": "ncfmargin b(G, K_r) of the reduced loop",
            "verdict": b >= spec.ncfmargin_min,
            "value": b,
            "limit": spec.ncfmargin_min,
            "relation": ">=",
            "explanation": "robust stability to normalised coprime-factor perturbations "
            "of this size",
        }
    )
    rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(disc.A)))))
    if spec.lyapunov:
        c = lmi.lyapunov_certificate(disc)
        items.append(
            {
                "name": "Lyapunov LMI: discrete closed loop stable",
                "verdict": bool(c.verdict),
                "value": rho,
                "limit": 1.0,
                "relation": "<",
                "explanation": (
                    f"P ≻ 0 with AᵀPA − P ≺ 0 at {rate:g} Hz (value: spectral "
                    f"radius; eigenvalues agree: "
                    f"{'yes' if c.agrees else 'NO'}). {c.explanation}"
                ),
            }
        )
    if spec.bounded_real:
        c = lmi.bounded_real_certificate(S)
        bound = float(c.gamma)
        items.append(
            {
                "name": "bounded-real LMI: peak sensitivity ‖(I + G K_r)⁻¹‖∞",
                "verdict": bool(c.verdict) and bound <= spec.hinf_max,
                "value": bound,
                "limit": spec.hinf_max,
                "relation": "<=",
                "explanation": (
                    f"certified upper bound on M_s (output disturbance to "
                    f"output); the Hamiltonian method gives "
                    f"{float(c.hinf_norm):.5g} (relative difference "
                    f"{float(c.rel_error):.1e})"
                ),
            }
        )
    m_in = syn.margins(Kr * G)
    loop_dm = float(min(lm.disk_margin for lm in m_in.loops))
    for name, value, lim, detail in (
        (
            "loop-at-a-time disk margin at the plant input",
            loop_dm,
            spec.disk_margin_min,
            "smallest symmetric disk margin α = 2/‖S − T‖∞ of one input loop of K_r G broken "
            "with the others closed; per loop α = "
            + ", ".join(f"{lm.disk_margin:.3g} (PM {lm.phase_margin:.0f}°)" for lm in m_in.loops),
        ),
        (
            "multiloop disk margin at the plant input",
            float(m_in.disk_margin_multiloop),
            spec.disk_margin_multiloop_min,
            "α = 2/‖S − T‖∞ of the MIMO loop K_r G: simultaneous independent gain and phase "
            "changes on every input",
        ),
    ):
        if lim is None:
            continue
        a = max(min(value, 1.999), 0.0)
        deg, db = math.degrees(2 * math.atan(a / 2)), 20 * math.log10((2 + a) / (2 - a))
        items.append(
            {
                "name": name,
                "value": value,
                "limit": lim,
                "verdict": bool(m_in.stable) and value >= lim,
                "relation": ">=",
                "explanation": f"{detail}; the disk guarantees ±{deg:.0f}° and ±{db:.1f} dB",
            }
        )
    checks = tuple(
        Check(
            i["name"],
            "certificate",
            bool(i["verdict"]),
            float(i["value"]),
            float(i["limit"]),
            "",
            i["relation"],
            "",
            ctx.name,
            "",
            i["explanation"],
        )
        for i in items
    )
    margins = {
        "b_shaped": float(b_shaped),
        "disk_margin_input_loops": [float(lm.disk_margin) for lm in m_in.loops],
        "disk_margin_input_multiloop": float(m_in.disk_margin_multiloop),
        "phase_margin_input_loops": [float(lm.phase_margin) for lm in m_in.loops],
        "plant_states": int(G.nstates),
    }
    loops, loops_summary = _loops(synthesis, reduction, rate)
    return CertificatesResult(
        items=tuple(items),
        margins=margins,
        cl_poles_discrete=np.linalg.eigvals(np.asarray(disc.A)),
        loops=loops,
        loops_summary=loops_summary,
        sensitivity=S,
        closed_loop_discrete=disc,
        check_list=checks,
    )


# ------------------------------------------------------------------ the controller flown


def controller(ctx, results):
    """The reduced K inside its inner loop, as the simulator flies it."""
    red = results["reduction"]
    il = ctx.spec.inner_loop
    m = ctx.model
    if m.kind == "rotor_failure":
        from ...controllers.rotor_failure import RotorFailureController
        from ...linearize import rotor_failure_model

        rf = m.linear
        if ctx.design.model.ignore_limits:  # the controller clips to the limits of what it flies
            rf = rotor_failure_model(
                ctx.vehicle.sim_vehicle,
                ctx.design.model.failed_rotor,
                ignore_limits=True,
                scaling={"u": list(rf.scaling.u), "y": list(rf.scaling.y)},
                geometry=ctx.design.model.geometry,
            )
        return RotorFailureController(
            rf,
            red.K_reduced,
            rate_hz=ctx.spec.rate_hz,
            law=il.law,
            clipping=il.clipping,
            force_rate_max=il.force_rate_max or None,
            altitude={"kp": il.altitude_kp, "kd": il.altitude_kd, "ki": il.altitude_ki},
        )
    from ...controllers import HoverLoopController

    return HoverLoopController(
        ctx.vehicle.vehicle,
        m.linear,
        red.K_reduced,
        rate_hz=ctx.spec.rate_hz,
        clipping="naive" if il.clipping == "priority" else il.clipping,
        ref_filter=il.ref_filter,
    )


def describe(ctx, results) -> str:
    il = ctx.spec.inner_loop
    if ctx.model.kind == "rotor_failure":
        return (
            f"reduced K (Tustin at {ctx.spec.rate_hz:g} Hz), the '{il.law}' "
            f"feedback-linearising law, an altitude PID (kp {il.altitude_kp:g}, kd "
            f"{il.altitude_kd:g}, ki {il.altitude_ki:g}), allocation to the remaining rotors "
            + (
                f"with '{il.clipping}' force clipping to [0, F_max]"
                if il.clipping != "none"
                else "with no force clipping below (F ≤ F_max only) and signed speed commands"
            )
            + (
                f" and a force-rate limit of {il.force_rate_max:g} N/s"
                if il.force_rate_max
                else "; no force-rate limit"
            )
        )
    return (
        f"reduced K (Tustin at {ctx.spec.rate_hz:g} Hz) on the scaled hover outputs z, φ, θ, "
        f"ψ, its thrust and torques allocated to the rotors with zero-thrust and speed clipping"
        + (
            f"; references through the prefilter poles {list(il.ref_filter)} rad/s"
            if il.ref_filter
            else ""
        )
    )


def _check(design, name, spec) -> list:
    errs = []
    if spec.reduction.method == "fixed" and spec.reduction.order is None:
        errs.append(("reduction.order", "missing; expected an integer >= 1 when method = 'fixed'"))
    tg = spec.synthesis.target
    if tg.kind == "integrator" and (tg.gain is not None or tg.tau is not None):
        errs.append(
            (
                "synthesis.target",
                "gain and tau belong to kind = 'lag'; an integrator target takes crossover only",
            )
        )
    if tg.kind == "lag" and tg.crossover is not None:
        errs.append(
            (
                "synthesis.target.crossover",
                "unused for kind = 'lag' (its crossover is set by gain and tau); remove it",
            )
        )
    model_kind = design.model.kind if design.model is not None else None
    if tg.kind == "pid" and model_kind not in ("hover", None):
        errs.append(
            (
                "synthesis.target.kind",
                "'pid' is the hover models' double-integrator "
                "target; use 'integrator' or 'lag' here",
            )
        )
    if tg.kind != "pid" and tg.corners is not None:
        errs.append(("synthesis.target", "corners belong to kind = 'pid'"))
    if tg.kind == "integrator" and tg.rolloff is not None:
        errs.append(("synthesis.target", "rolloff belongs to kind = 'pid' or 'lag'"))
    if model_kind == "hover" and spec.synthesis.scaling != ScalingSpec():
        errs.append(("synthesis.scaling", "hover models use their own scaling; remove it"))
    return errs


register(
    Kind(
        name="hinf_loopsyn",
        config=HinfLoopsynSpec,
        summary="Glover–McFarlane H∞ loop shaping (loopsyn or ncfsyn), certified order reduction "
        "and LMI certificates.",
        plants=("rotor_failure", "hover"),
        needs="a linear design plant (model.kind = rotor_failure: a quadrotor that can hold the "
        "spinning hover; hover: any rotor vehicle without flaps), [synthesis]",
        stages=(
            VariantStage("synthesis", synthesise, (), "H∞ loop-shaping synthesis"),
            VariantStage("reduction", reduce_order, ("synthesis",), "order reduction"),
            VariantStage(
                "certificates",
                certify,
                ("synthesis", "reduction"),
                "certificates",
                checks_only=True,
            ),
        ),
        controller=controller,
        describe=describe,
        check=_check,
    )
)
