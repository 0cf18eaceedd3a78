"""The stages of a design: plain functions from values to frozen results.

====================  ===================================================  =================
stage                 computes                                              uses
====================  ===================================================  =================
build_vehicle         the Vehicle (preset + overrides), parameter table     workbench.vehicles
build_model           trim + feasibility, the design plant, its scaling     workbench.linearize
synthesise            H∞ loop-shaping controller, γ, margins, σ curves      workbench.synthesis
reduce_order          certified order reduction, discretisation             workbench.synthesis
certify               Lyapunov and bounded-real LMI certificates, margins   workbench.certify.lmi
verify                Monte-Carlo nonlinear simulation at each fidelity,    workbench.controllers,
                      requirements                                          workbench.sim
====================  ===================================================  =================

A notebook calls them in the same order and gets the same objects as the
runner: ``v = build_vehicle(d); m = build_model(d, v); s = synthesise(d, m)``…
Every result has ``to_dict()`` (JSON), ``arrays()`` (npz) and ``checks()``;
its live objects (the Vehicle, the plant, the controllers) are attributes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..errors import InfeasibleTrim, ModelError, NumericalError
from ._metrics import envelope, per_run_metric
from ._runner import Check, Stage
from ._spec import METRICS, Design

__all__ = ["StageResult", "build_vehicle", "build_model", "synthesise", "reduce_order", "certify",
           "verify", "initial_states", "closed_loops", "STAGES", "frequency_grid", "sigma",
           "actuator_dynamics"]


@dataclass(frozen=True, eq=False)
class StageResult:
    """The frozen result of one stage.

    Attributes
    ----------
    stage : str
        Its name.
    summary : mapping
        JSON-able numbers and tables (what ``to_dict`` returns).
    data : mapping of str -> ndarray
        Arrays for the npz file (what ``arrays`` returns).
    objects : mapping
        Live objects later stages use (not saved); also reachable as attributes,
        e.g. ``result.vehicle``.
    verdicts : tuple of Check
    """

    stage: str
    summary: Mapping = field(default_factory=dict)
    data: Mapping = field(default_factory=dict)
    objects: Mapping = field(default_factory=dict)
    verdicts: tuple = ()

    def __post_init__(self):
        for name in ("summary", "data", "objects"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))
        for a in self.data.values():
            if isinstance(a, np.ndarray):
                a.setflags(write=False)

    def __getattr__(self, name: str):
        objects = object.__getattribute__(self, "objects")
        if name in objects:
            return objects[name]
        raise AttributeError(f"{object.__getattribute__(self, 'stage')} result has no {name!r}")

    def to_dict(self) -> dict:
        return dict(self.summary)

    def arrays(self) -> dict:
        return dict(self.data)

    def checks(self) -> tuple:
        return self.verdicts


# ------------------------------------------------------------------ LTI helpers

def frequency_grid(center: float, n: int = 300) -> np.ndarray:
    """(n,) log-spaced frequencies, rad/s, three decades below to 2.5 above ``center``."""
    c = math.log10(center)
    return np.logspace(c - 3, c + 2.5, n)


def sigma(sys, omega: np.ndarray) -> np.ndarray:
    """Singular values (min(ny, nu), W) of a continuous LTI system at ``omega`` (rad/s)."""
    import control as ct

    G = np.asarray(ct.ss(sys)(1j * np.asarray(omega, float), squeeze=False))  # (ny, nu, W)
    return np.linalg.svd(np.moveaxis(G, -1, 0), compute_uv=False).T


def _diag_tf(num, den, n: int):
    import control as ct

    s = ct.ss(ct.tf(num, den))
    return ct.append(*([s] * n)) if n > 1 else s


def _step(sys, t: np.ndarray) -> np.ndarray:
    """(T, ny, nu) step responses of a continuous system."""
    import control as ct

    r = ct.step_response(sys, T=t)
    y = np.asarray(r.outputs)  # (ny, nu, T) for MIMO
    if y.ndim == 1:
        y = y[None, None, :]
    elif y.ndim == 2:
        y = y[:, None, :]
    return np.moveaxis(y, -1, 0)


def actuator_dynamics(n: int, tau_m: float, delay: float):
    """(n × n) diagonal actuator model: motor lag times a first-order Padé delay per input.

    Parameters
    ----------
    n : int
        Number of plant inputs.
    tau_m : float
        Motor time constant, s; 0 leaves the lag out.
    delay : float
        Input delay, s, approximated by (1 − s·delay/2)/(1 + s·delay/2); 0 leaves it out.

    Returns
    -------
    StateSpace
        ``diag(1/(tau_m s + 1) · Padé₁(delay))``: unit DC gain, up to 2 n states.
    """
    import control as ct

    lag = ct.tf([1.0], [1.0])
    if tau_m > 0:
        lag = lag * ct.tf([1.0], [float(tau_m), 1.0])
    if delay > 0:
        num, den = ct.pade(float(delay), 1)
        lag = lag * ct.tf(num, den)
    one = ct.ss(lag)
    return ct.append(*([one] * n)) if n > 1 else one


# ------------------------------------------------------------------ stage 1: vehicle

def _vehicle_overrides(design: Design) -> dict:
    return design.vehicle.overrides.as_dict()


def build_vehicle(design: Design) -> StageResult:
    """The vehicle of ``design`` with its parameter table (value, unit, source, guess).

    Returns
    -------
    StageResult
        Objects ``vehicle`` (as specified) and ``sim_vehicle`` (the one simulated:
        without speed limits and thrust cap when ``model.ignore_limits``).
    """
    from ..vehicles import load

    ov = _vehicle_overrides(design)
    vehicle = load(design.vehicle.preset, **ov)
    sim_vehicle = vehicle
    if design.model.ignore_limits:
        sim_vehicle = load(design.vehicle.preset, **{**ov, "omega_max": math.inf,
                                                     "thrust_cap": None})
    params = []
    for key, rec in sorted(vehicle.sources.items()):
        params.append({"name": key, "value": rec.get("value"), "unit": rec.get("unit", ""),
                       "source": rec.get("source", ""), "guess": bool(rec.get("guess", False))})
    summary = {
        "preset": design.vehicle.preset,
        "name": vehicle.name,
        "description": getattr(vehicle, "description", ""),
        "overrides": ov,
        "n_rotors": vehicle.n_rotors,
        "mass": float(vehicle.mass),
        "parameters": params,
        "limits_ignored": bool(design.model.ignore_limits),
    }
    return StageResult("vehicle", summary, {}, {"vehicle": vehicle, "sim_vehicle": sim_vehicle})


# ------------------------------------------------------------------ stage 2: model

def _scaling(design: Design, n_in: int, n_out: int):
    sc = design.synthesis.scaling
    out = {}
    for key, val, n, name in (("u", sc.inputs, n_in, "inputs"), ("y", sc.outputs, n_out, "outputs")):
        if val == "auto":
            continue
        if len(val) != n:
            raise ModelError(f"synthesis.scaling.{name}: got {len(val)} scales; the model has "
                             f"{n} {name}")
        out[key] = list(val)
    return out or None


def build_model(design: Design, vehicle: StageResult) -> StageResult:
    """Trim, feasibility and the design plant.

    For ``model.kind = "rotor_failure"`` this is Lanzon's reduced model (A_r, B_r, C)
    at the spinning hover.  An infeasible trim does not stop the design: the model is
    built at the trim anyway and a failed ``feasibility`` check is recorded (unless
    ``model.ignore_limits``, when the report says plainly that limits are ignored).

    With ``model.actuator`` the design plant is the scaled plant in series with
    :func:`actuator_dynamics` on each input: the rotors' motor lag ``tau_m`` and a
    first-order Padé approximation of 1.5 controller samples of delay (ZOH plus the
    one-sample computation delay at ``verification.controller_hz``).  The controller
    still acts on the same three scaled inputs and outputs; the lag and delay states
    exist only in the design plant.

    Returns
    -------
    StageResult
        Objects ``model`` (the linearize result), ``plant`` (physical units),
        ``scaled`` (the scaled rotor-failure plant) and ``design_plant`` (the plant
        synthesis, reduction and certificates use: ``scaled``, or ``scaled`` times the
        actuator model).
    """
    from ..linearize import rotor_failure_model

    spec = design.model
    v = vehicle.vehicle
    if not 1 <= spec.failed_rotor <= v.n_rotors:
        raise ModelError(f"model.failed_rotor = {spec.failed_rotor}: {v.name} has rotors 1.."
                         f"{v.n_rotors}")
    scaling = _scaling(design, 3, 3)
    try:
        model = rotor_failure_model(v, spec.failed_rotor, ignore_limits=spec.ignore_limits,
                                    scaling=scaling)
        message = model.feasibility.message
    except InfeasibleTrim as exc:  # reported as a failed check; the design goes on
        message = str(exc)
        model = rotor_failure_model(v, spec.failed_rotor, ignore_limits=True, scaling=scaling)
    feas = model.feasibility
    plant = model.sys
    scaled = model.scaled()
    design_plant, pz_plant, actuator = scaled, plant, None
    if spec.actuator:
        tau_m = max(float(r.tau_m) for r in v.rotors)
        delay = 1.5 / design.verification.controller_hz
        A_act = actuator_dynamics(scaled.ninputs, tau_m, delay)
        design_plant = scaled * A_act
        pz_plant = plant * A_act  # diagonal, equal channels: commutes with the input scaling
        actuator = {"tau_m": tau_m, "delay": delay, "pade_order": 1,
                    "states": int(A_act.nstates)}
    poles = np.linalg.eigvals(np.asarray(pz_plant.A))
    zeros = np.asarray(pz_plant.zeros() if hasattr(pz_plant, "zeros") else [], complex)
    t = model.trim
    trim_rows = [{"name": "spin rate r̄", "value": float(model.r_bar), "unit": "rad/s"},
                 {"name": "total thrust u_f", "value": float(model.u_bar[0]), "unit": "N"},
                 {"name": "yaw moment τ̄_r", "value": float(model.u_bar[2]), "unit": "N m"}]
    fd = feas.to_dict()
    for i, (w, wmax) in enumerate(zip(t.speeds, fd.get("speed_max", [math.inf] * len(t.speeds)))):
        wmax = float(wmax) if not isinstance(wmax, str) else math.inf
        trim_rows.append({"name": f"rotor {i + 1} speed (limit {wmax:.0f} rad/s)"
                          if math.isfinite(wmax) else f"rotor {i + 1} speed",
                          "value": float(w), "unit": "rad/s"})
    trim_rows.append({"name": "largest feasible mass", "value": float(feas.max_feasible_mass),
                      "unit": "kg"})
    checks = ()
    if not spec.ignore_limits:
        worst = max((float(n) / float(m) for n, m in zip(feas.speed_needed, feas.speed_max)
                     if math.isfinite(float(m)) and m > 0), default=0.0)
        checks = (Check("trim within the rotor-speed limits", "feasibility", bool(feas.feasible),
                        worst, 1.0, "× ω_max", "<=", "", message),)
    description = (f"{v.name}, rotor {spec.failed_rotor} lost: reduced spinning-hover "
                   f"model (A_r, B_r, C), {plant.nstates} states")
    if actuator is None:
        design_text = (f"the scaled rotor-failure model alone ({plant.nstates} states): no motor "
                       f"lag and no sampling delay")
    else:
        design_text = (f"the scaled rotor-failure model in series with, on each of its "
                       f"{scaled.ninputs} inputs, the motor lag 1/({actuator['tau_m']:g} s + 1) "
                       f"and a first-order Padé approximation of {1e3 * actuator['delay']:g} ms "
                       f"of delay (1.5 samples at {design.verification.controller_hz:g} Hz: ZOH "
                       f"plus the one-sample computation delay); {design_plant.nstates} states. "
                       f"The controller runs on the rotor-failure model's scaled inputs and "
                       f"outputs; the lag and delay states are only in the design plant")
        description += (f", with motor lag and {1e3 * actuator['delay']:g} ms delay: "
                        f"{design_plant.nstates} states")
    summary = {
        "kind": spec.kind,
        "description": description,
        "design_plant": design_text,
        "actuator": actuator,
        "failed_rotor": spec.failed_rotor,
        "opposite_rotor": model.opposite_rotor,
        "feasible": bool(feas.feasible),
        "message": message,
        "limits_ignored": bool(spec.ignore_limits),
        "feasibility": fd,
        "trim": trim_rows,
        "r_bar": float(model.r_bar),
        "states": list(plant.state_labels),
        "inputs": list(plant.input_labels),
        "outputs": list(plant.output_labels),
        "scalings": {"inputs": [float(x) for x in model.scaling.u],
                     "outputs": [float(x) for x in model.scaling.y]},
    }
    data = {"A": np.asarray(plant.A), "B": np.asarray(plant.B), "C": np.asarray(plant.C),
            "D": np.asarray(plant.D), "poles": poles, "zeros": zeros,
            "trim_speeds": np.asarray(t.speeds, float)}
    return StageResult("model", summary, data,
                       {"model": model, "plant": plant, "scaled": scaled,
                        "design_plant": design_plant, "trim": t}, checks)


# ------------------------------------------------------------------ stage 3: synthesis

def synthesise(design: Design, model: StageResult) -> StageResult:
    """H∞ loop-shaping controller for the scaled design plant.

    ``loopsyn`` shapes the plant to the target loop and robustifies it with the
    Glover–McFarlane design; ``ncfsyn`` uses the given weight W1.

    Returns
    -------
    StageResult
        Objects ``K`` (for the design plant, negative feedback), ``result`` (the
        synthesis result), ``Gs`` (shaped plant), ``Ks`` (its controller) and ``G``
        (the design plant: the scaled plant, with the actuator model when
        ``model.actuator``).
    """
    import control as ct

    from .. import synthesis as syn

    G = model.design_plant
    n = G.noutputs
    spec = design.synthesis
    if spec.method == "loopsyn":
        tg = spec.target
        if tg.kind == "integrator":
            Gd, tdesc = ct.tf([tg.crossover], [1.0, 0.0]), f"G_d = {tg.crossover:g}/s per loop"
        else:
            Gd, tdesc = ct.tf([tg.gain], [tg.tau, 1.0]), f"G_d = {tg.gain:g}/({tg.tau:g} s + 1) per loop"
        res = syn.loopsyn(G, Gd, factor=spec.gamma_factor)
        Gs, Ks, wc = res.design.Gs, res.design.Ks, float(res.crossover)
        m_out, m_in = res.margins_output, res.margins_input
    else:
        w = spec.weights
        W1 = _diag_tf([w.gain, w.gain * w.zero], [1.0, 0.0], n) if w.zero > 0 else w.gain
        res = syn.ncfsyn(G, W1=W1, factor=spec.gamma_factor)
        Gd, Gs, Ks = None, res.Gs, res.Ks
        tdesc = f"W1 = {w.gain:g}(s + {w.zero:g})/s per loop" if w.zero else f"W1 = {w.gain:g}"
        m_out, m_in = syn.margins(G * res.K), syn.margins(res.K * G)
        wc = float(np.median([lm.pm_frequency for lm in m_out.loops
                              if math.isfinite(lm.pm_frequency)] or [10.0]))
    K = res.K
    if not m_out.stable:
        raise NumericalError("synthesis: the designed closed loop is unstable")
    omega = frequency_grid(wc)
    data = {"omega": omega, "sv_plant": sigma(G, omega), "sv_shaped": sigma(Gs, omega),
            "sv_loop": sigma(G * K, omega), "cl_poles": np.asarray(m_out.closed_loop_poles)}
    if Gd is not None:
        data["sv_target"] = np.abs(np.asarray(ct.frequency_response(Gd, omega).magnitude)
                                   ).reshape(1, -1)
    b = float(syn.ncfmargin(G, K))
    b_shaped = float(syn.ncfmargin(Gs, Ks))
    q = [{"name": "γ_min (optimal for the shaped plant)", "value": float(res.gamma_min), "unit": "-"},
         {"name": "γ (achieved)", "value": float(res.gamma), "unit": "-"},
         {"name": "b(G_s, K_s) of the shaped design", "value": b_shaped, "unit": "-"},
         {"name": "b(G, K) = ncfmargin", "value": b, "unit": "-"},
         {"name": "multiloop disk margin at the plant output", "value":
          float(m_out.disk_margin_multiloop), "unit": "-"},
         {"name": "multiloop disk margin at the plant input", "value":
          float(m_in.disk_margin_multiloop), "unit": "-"}]
    for where, m in (("output", m_out), ("input", m_in)):
        for lm in m.loops:
            ch = f"loop {lm.channel + 1} at the plant {where}"
            q += [{"name": f"{ch}: gain margin", "value": float(lm.gain_margin), "unit": "×"},
                  {"name": f"{ch}: phase margin", "value": float(lm.phase_margin), "unit": "deg"},
                  {"name": f"{ch}: disk margin α", "value": float(lm.disk_margin), "unit": "-"}]
    summary = {
        "method": spec.method,
        "target": tdesc,
        "crossover": wc,
        "order": int(K.nstates),
        "gamma_min": float(res.gamma_min),
        "gamma": float(res.gamma),
        "ncfmargin": b,
        "b_shaped": b_shaped,
        "quantities": q,
        "fit": [r.to_dict() for r in getattr(res, "fit_achieved", ())],
    }
    return StageResult("synthesis", summary, data, {"K": K, "result": res, "Gs": Gs, "Ks": Ks,
                                                    "G": G})


# ------------------------------------------------------------------ stage 4: reduction

def reduce_order(design: Design, model: StageResult, synthesis: StageResult) -> StageResult:
    """Certified order reduction of the controller and its discretisation for ``controller_hz``.

    ``certified`` takes the smallest order whose coprime-factor reduction is
    guaranteed to stabilise the plant and keeps ``margin_keep`` of b(G, K)
    (:func:`workbench.synthesis.reduce_controller`); ``fixed`` takes the given order
    from the same table (certified or not, which the table shows).

    Returns
    -------
    StageResult
        Objects ``K_full``, ``K_reduced`` (continuous, for the design plant, whose
        inputs and outputs are the scaled plant's), ``K_discrete`` (Tustin at
        ``controller_hz``) and ``table``.  The summary carries ``b_shaped`` (the
        synthesis's b(G_s, K_s)) on to the certificates.
    """
    import control as ct

    from .. import synthesis as syn

    spec = design.reduction
    G, K = model.design_plant, synthesis.K
    full = int(K.nstates)
    table = syn.reduce_controller(G, K, min_fraction=spec.margin_keep, use_nugap=spec.nugap)
    rows = [r.to_dict() for r in table.rows]
    if spec.method == "none":
        Kr, order, rule = K, full, "No reduction asked for."
    elif spec.method == "fixed":
        if spec.order > full:
            raise ModelError(f"reduction.order = {spec.order}: the controller has {full} states")
        order = spec.order
        Kr = syn.ncfmr(K, order).K if order < full else K
        row = next(r for r in table.rows if r.order == order)
        rule = (f"Fixed order {order}: " + ("certified." if row.certified else
                                            "NOT certified by the table's rule."))
    else:
        Kr, order = table.K_reduced, int(table.chosen_order)
        crit = "the coprime-factor bound 2Σσ_i" + (" or the ν-gap" if spec.nugap else "")
        rule = (f"Smallest certified order: {crit} below b(G, K) = {table.b_full:.4g}, the "
                f"reduced loop stable and b(G, K_r) ≥ {table.min_fraction:.3g}·b(G, K).")
    rate = design.verification.controller_hz
    Kd = ct.sample_system(ct.ss(Kr), 1.0 / rate, method="tustin")
    omega = synthesis.data["omega"]
    n = G.noutputs
    t_step = np.linspace(0.0, 8.0 / max(synthesis.summary["crossover"], 1e-3), 400)
    T_full = ct.feedback(G * K, np.eye(n))
    T_red = ct.feedback(G * Kr, np.eye(n))
    summary = {
        "method": spec.method,
        "full_order": full,
        "order": order,
        "table": rows,
        "columns": ["order", "bound", "nugap", "b_reduced", "stable", "certified"],
        "b_full": float(table.b_full),
        "rule": rule,
        "rate_hz": rate,
        "discretisation": "Tustin",
        "b_shaped": synthesis.summary.get("b_shaped"),
    }
    data = {"hsv": np.asarray(table.hsv, float), "omega": omega, "sv_full": sigma(K, omega),
            "sv_reduced": sigma(Kr, omega), "t_step": t_step, "step_full": _step(T_full, t_step),
            "step_reduced": _step(T_red, t_step)}
    return StageResult("reduction", summary, data, {"K_full": K, "K_reduced": Kr,
                                                    "K_discrete": Kd, "table": table})


# ------------------------------------------------------------------ stage 5: certificates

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
    disc = ct.feedback(ct.sample_system(ct.ss(G), dt, method="zoh"),
                       ct.sample_system(ct.ss(K), dt, method="tustin"))
    return S, disc


def certify(design: Design, model: StageResult, reduction: StageResult) -> StageResult:
    """Certificates of the reduced loop on the design plant G.

    G is ``model.design_plant``: the scaled rotor-failure plant, in series with the
    motor lag and the Padé delay when ``model.actuator``.

    * ncfmargin b(G, K_r) of the reduced loop against ``certificates.ncfmargin_min``;
    * a Lyapunov LMI certificate that the discrete loop (G by ZOH, K_r by Tustin at the
      controller rate) is stable;
    * a bounded-real LMI certificate of an upper bound on the peak sensitivity
      M_s = ‖(I + G K_r)⁻¹‖∞, against ``certificates.hinf_max``;
    * the loop-at-a-time and multiloop disk margins at the plant input (loop K_r G),
      against ``certificates.disk_margin_min`` and ``disk_margin_multiloop_min``;
    * b(G_s, K_s) of the shaped design (from the synthesis, carried by ``reduction``)
      against ``certificates.b_shaped_min``.

    The last two are checks only when their threshold is set; their values are
    always in the summary's ``margins``.
    """
    from .. import synthesis as syn
    from ..certify import lmi

    spec = design.certificates
    G, Kr = model.design_plant, reduction.K_reduced
    S, disc = closed_loops(G, Kr, design.verification.controller_hz)
    items = []
    b_shaped = reduction.summary.get("b_shaped")
    if b_shaped is not None and spec.b_shaped_min is not None:
        lim = spec.b_shaped_min
        items.append({"name": "b(G_s, K_s) of the shaped design", "value": float(b_shaped),
                      "passed": float(b_shaped) >= lim, "limit": lim, "relation": ">=",
                      "detail": f"γ = 1/b = {1.0 / float(b_shaped):.4g}; b ≥ 0.3 (γ ≤ 3.3) is the "
                                f"usual rule for a robust loop-shaping design"})
    elif spec.b_shaped_min is not None:
        raise ModelError("certificates.b_shaped_min is set but the reduction result carries no "
                         "b_shaped (the synthesis's b(G_s, K_s))")
    b = float(syn.ncfmargin(G, Kr))
    items.append({"name": "ncfmargin b(G, K_r) of the reduced loop", "passed": b >= spec.ncfmargin_min,
                  "value": b, "limit": spec.ncfmargin_min, "relation": ">=",
                  "detail": "robust stability to normalised coprime-factor perturbations of "
                            "this size"})
    rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(disc.A)))))
    if spec.lyapunov:
        c = lmi.lyapunov_certificate(disc)
        items.append({"name": "Lyapunov LMI: discrete closed loop stable", "passed": bool(c.verdict),
                      "value": rho, "limit": 1.0, "relation": "<",
                      "detail": (f"P ≻ 0 with AᵀPA − P ≺ 0 at {design.verification.controller_hz:g} Hz"
                                 f" (value: spectral radius; eigenvalues agree: "
                                 f"{'yes' if c.agrees else 'NO'}). {c.message}")})
    if spec.bounded_real:
        c = lmi.bounded_real_certificate(S)
        bound = float(c.gamma)
        items.append({"name": "bounded-real LMI: peak sensitivity ‖(I + G K_r)⁻¹‖∞", "passed":
                      bool(c.verdict) and bound <= spec.hinf_max,
                      "value": bound, "limit": spec.hinf_max, "relation": "<=",
                      "detail": (f"certified upper bound on M_s (output disturbance to "
                                 f"[φ, θ, r − r̄]); the Hamiltonian method gives "
                                 f"{float(c.hinf_norm):.5g} (relative difference "
                                 f"{float(c.rel_error):.1e})")})
    m_in = syn.margins(Kr * G)
    loop_dm = float(min(lm.disk_margin for lm in m_in.loops))
    for name, value, lim, detail in (
            ("loop-at-a-time disk margin at the plant input", loop_dm, spec.disk_margin_min,
             "smallest symmetric disk margin α = 2/‖S − T‖∞ of one input loop of K_r G broken "
             "with the others closed; per loop α = " + ", ".join(
                 f"{lm.disk_margin:.3g} (PM {lm.phase_margin:.0f}°)" for lm in m_in.loops)),
            ("multiloop disk margin at the plant input", float(m_in.disk_margin_multiloop),
             spec.disk_margin_multiloop_min,
             "α = 2/‖S − T‖∞ of the MIMO loop K_r G: simultaneous independent gain and phase "
             "changes on every input")):
        if lim is None:
            continue
        a = max(min(value, 1.999), 0.0)
        deg, db = math.degrees(2 * math.atan(a / 2)), 20 * math.log10((2 + a) / (2 - a))
        items.append({"name": name, "value": value, "limit": lim,
                      "passed": bool(m_in.stable) and value >= lim, "relation": ">=",
                      "detail": f"{detail}; the disk guarantees ±{deg:.0f}° and ±{db:.1f} dB"})
    checks = tuple(Check(i["name"], "certificate", bool(i["passed"]), float(i["value"]),
                         float(i["limit"]), "", i["relation"], "", i["detail"]) for i in items)
    margins = {"b_shaped": None if b_shaped is None else float(b_shaped),
               "disk_margin_input_loops": [float(lm.disk_margin) for lm in m_in.loops],
               "disk_margin_input_multiloop": float(m_in.disk_margin_multiloop),
               "phase_margin_input_loops": [float(lm.phase_margin) for lm in m_in.loops],
               "plant_states": int(G.nstates)}
    return StageResult("certificates", {"items": items, "margins": margins}, {"cl_poles_discrete":
                                                          np.linalg.eigvals(np.asarray(disc.A))},
                       {"sensitivity": S, "closed_loop_discrete": disc}, checks)


# ------------------------------------------------------------------ stage 6: verification

def _draw(rng: np.random.Generator, dist: str, a: float, size) -> np.ndarray:
    if dist == "uniform":
        return rng.uniform(-a, a, size)
    return rng.normal(0.0, a, size)


def initial_states(design: Design, trim_state: np.ndarray, r_bar: float) -> np.ndarray:
    """(N, nx) seeded random initial states about the spinning-hover trim.

    Roll and pitch, p and q, and r − r̄ are drawn (uniform on [−a, a] or normal with
    standard deviation a) from ``verification.initial_states``; position, velocity,
    yaw and rotor speeds stay at the trim.  The same seed gives the same states at
    every fidelity.
    """
    from ..dynamics import euler_to_quat

    spec = design.verification.initial_states
    rng = np.random.default_rng(np.random.SeedSequence(design.verification.seed))
    n = spec.count
    att = _draw(rng, spec.distribution, spec.attitude, (n, 2))
    pq = _draw(rng, spec.distribution, spec.rates, (n, 2))
    dr = _draw(rng, spec.distribution, spec.yaw_rate, n)
    x0 = np.tile(np.asarray(trim_state, float), (n, 1))
    x0[:, 6:10] = euler_to_quat(np.column_stack([att, np.zeros(n)]))
    x0[:, 10:12] = pq
    x0[:, 12] = r_bar + dr
    return x0


def _disturbances(design: Design):
    from ..dynamics.disturbances import ConstantWind, DrydenTurbulence

    w = design.verification.wind
    out = []
    if any(w.mean):
        out.append(ConstantWind(list(w.mean), target="wind_velocity"))
    if w.turbulence > 0:
        speed = max(float(np.linalg.norm(w.mean)), 1.0)
        out.append(DrydenTurbulence([w.turbulence] * 3, [50.0, 50.0, 10.0], airspeed=speed,
                                    heading=math.atan2(w.mean[1], w.mean[0])))
    return out


def _faults(design: Design):
    from ..dynamics.faults import RotorEffectiveness, RotorLoss

    out = [RotorLoss(t=0.0, rotor=design.model.failed_rotor)]
    for f in design.verification.faults:
        out.append(RotorEffectiveness(t=f.at, rotor=f.rotor, factor=f.effectiveness))
    return out


def _metric_label(req) -> str:
    return f"{req.metric} after {req.after:g} s" if req.after > 0 else req.metric


def verify(design: Design, vehicle: StageResult, model: StageResult,
           reduction: StageResult) -> StageResult:
    """Monte-Carlo verification in the nonlinear simulator at each fidelity.

    The reduced controller runs inside
    :class:`workbench.controllers.rotor_failure.RotorFailureController` (discrete K,
    feedback-linearising law, altitude loop, allocation to the three remaining
    rotors with force clipping).  Each fidelity is one batched :func:`workbench.sim.simulate`
    call over the same seeded initial states; ``ideal`` runs the controller at the
    physics rate, ``realistic`` at ``controller_hz`` with motor lag, saturation,
    sampled noisy sensors, the vehicle's as-built rotor geometry and (``delay``) a
    one-sample computation delay.

    Returns
    -------
    StageResult
        With one requirement :class:`Check` per requirement and fidelity, the worst
        run's histories, the Monte-Carlo envelopes and per-run metrics; objects
        ``results`` (fidelity -> SimResult) and ``controller``.
    """
    from ..controllers.rotor_failure import RotorFailureController
    from ..dynamics import quat_to_euler
    from ..linearize import rotor_failure_model
    from ..sim import Fidelity, Sensors, simulate

    spec = design.verification
    rf = model.model
    sim_vehicle = vehicle.sim_vehicle
    if design.model.ignore_limits:  # the controller clips to the limits of what it flies
        rf = rotor_failure_model(sim_vehicle, design.model.failed_rotor, ignore_limits=True,
                                 scaling={"u": list(rf.scaling.u), "y": list(rf.scaling.y)})
    cs = design.controller
    controller = RotorFailureController(
        rf, reduction.K_reduced, rate_hz=spec.controller_hz, law=cs.law, clipping=cs.clipping,
        force_rate_max=cs.force_rate_max or None,
        altitude={"kp": cs.altitude_kp, "kd": cs.altitude_kd, "ki": cs.altitude_ki})
    x0 = initial_states(design, rf.trim.state, rf.r_bar)
    dt = 1.0 / spec.physics_hz
    decimate = max(1, int(round(spec.physics_hz / 200.0)))
    sensors = Sensors(attitude_std=design.verification.noise.attitude,
                      rate_std=design.verification.noise.rates)
    nr = sim_vehicle.n_rotors
    working = np.ones(nr, bool)
    working[design.model.failed_rotor - 1] = False
    fids, data, results, checks = {}, {}, {}, []
    needed = {r.metric for r in spec.requirements}
    metric_names = [m for m in METRICS if m in needed] or ["max_abs_roll_pitch"]
    for fid in spec.fidelity:
        if fid == "ideal":  # rotors that can pull only at ideal fidelity, when asked
            fidelity = (Fidelity.ideal(reversible_rotors=True) if design.vehicle.reversible_rotors
                        else Fidelity.ideal())
        else:
            fidelity = Fidelity.realistic(controller_delay=spec.delay)
        t0 = time.perf_counter()
        res = simulate(sim_vehicle, controller, x0, spec.duration, dt=dt, fidelity=fidelity,
                       disturbances=_disturbances(design), faults=_faults(design),
                       sensors=sensors, seed=spec.seed, decimate=decimate)
        seconds = time.perf_counter() - t0
        results[fid] = res
        ok = res.ok
        common = dict(t=res.t, x=res.x, u_cmd=res.u_cmd, valid=res.valid, ok=ok,
                      u_max=res.u_max, r_trim=rf.r_bar, working=working)
        per_run = {}
        for req in spec.requirements:
            key = f"{req.metric}@{req.after:g}"
            if key not in per_run:
                per_run[key] = per_run_metric(req.metric, after=req.after, **common)
        summary_metrics = {}
        for m in metric_names:
            after = next((r.after for r in spec.requirements if r.metric == m), 0.0)
            vals = per_run.get(f"{m}@{after:g}")
            if vals is None:
                vals = per_run_metric(m, after=after, **common)
            summary_metrics[m] = float(vals.mean()) if m == "diverged_fraction" else float(vals.max())
            data[f"{fid}/metric/{m}"] = vals
        n_bad = int((~ok).sum())
        for req in spec.requirements:
            if fid not in req.fidelity:
                continue
            vals = per_run[f"{req.metric}@{req.after:g}"]
            value = float(vals.mean()) if req.metric == "diverged_fraction" else float(vals.max())
            worst_i = int(np.argmax(vals))
            detail = (f"{n_bad} of {res.n} runs did not reach the end" if n_bad
                      else f"worst of {res.n} runs: run {worst_i}")
            checks.append(Check(_metric_label(req), "requirement", bool(value <= req.max), value,
                                req.max, METRICS[req.metric][0], "<=", fid, detail))
        eul = quat_to_euler(res.x[..., 6:10])
        tilt = np.abs(eul[..., :2]).max(axis=-1)
        rp = next((r for r in spec.requirements if r.metric == "max_abs_roll_pitch"), None)
        after = rp.after if rp is not None else 0.0
        score = per_run_metric("max_abs_roll_pitch", after=after, **common)
        worst = int(np.argmax(np.where(np.isfinite(score), score, np.inf)))
        sat = (res.u_cmd[worst, :, :nr] >= res.u_max[:nr] * (1 - 1e-9)) & working
        data.update({
            f"{fid}/t": res.t,
            f"{fid}/worst_roll": eul[worst, :, 0],
            f"{fid}/worst_pitch": eul[worst, :, 1],
            f"{fid}/worst_r": res.x[worst, :, 12],
            f"{fid}/r_trim": np.array(rf.r_bar),
            f"{fid}/worst_rotors": res.x[worst, :, 13:13 + nr],
            f"{fid}/worst_saturated": sat.any(axis=-1),
            f"{fid}/omega_max": res.u_max[:nr],
            f"{fid}/env_tilt": envelope(tilt, res.valid),
            f"{fid}/env_r_error": envelope(res.x[..., 12] - rf.r_bar, res.valid),
            f"{fid}/outcome": np.array([o.code for o in res.outcome], np.int8),
        })
        counts = {}
        for o in res.outcome:
            counts[str(o)] = counts.get(str(o), 0) + 1
        o = rf.opposite_rotor - 1
        at_zero = (res.u_cmd[..., o] <= 0.0) & res.valid
        fids[fid] = {"n": res.n, "outcomes": counts, "metrics": summary_metrics,
                     "opposite_rotor_zero_fraction": float(at_zero.sum() / max(res.valid.sum(), 1)),
                     "seconds": round(seconds, 3), "worst_run": worst,
                     "messages": [m for m, o in zip(res.messages(), ok) if not o][:5],
                     "fidelity": fidelity.to_dict()}
    ic = spec.initial_states
    pm = "±" if ic.distribution == "uniform" else "σ "
    setup = (f"{ic.count} seeded initial states per fidelity (seed {spec.seed}; {ic.distribution}: "
             f"roll and pitch {pm}{ic.attitude:g} rad, p and q {pm}{ic.rates:g} rad/s, r − r̄ "
             f"{pm}{ic.yaw_rate:g} rad/s), {spec.duration:g} s; physics {spec.physics_hz:g} Hz, "
             f"controller {spec.controller_hz:g} Hz at realistic fidelity, which adds motor "
             f"lag, rotor-speed saturation, sampled sensors with noise (attitude σ "
             f"{spec.noise.attitude:g} rad, rates σ {spec.noise.rates:g} rad/s), the vehicle's "
             f"as-built rotor geometry where it has one, and "
             f"{'a' if spec.delay else 'no'} one-sample computation delay; "
             f"rotor {design.model.failed_rotor} lost at t = 0"
             + (f", extra faults {[(f.rotor, f.effectiveness, f.at) for f in spec.faults]} "
                f"(rotor, effectiveness, time)" if spec.faults else "")
             + (f"; wind {list(spec.wind.mean)} m/s mean with {spec.wind.turbulence:g} m/s "
                f"Dryden turbulence at both fidelities" if any(spec.wind.mean)
                or spec.wind.turbulence else "; no wind")
             + f". Inner loop: reduced K "
             f"(Tustin at {spec.controller_hz:g} Hz), the '{cs.law}' feedback-linearising law, "
             f"an altitude PID (kp {cs.altitude_kp:g}, kd {cs.altitude_kd:g}, ki "
             f"{cs.altitude_ki:g}), allocation to the three remaining rotors with "
             + (f"'{cs.clipping}' force clipping to [0, F_max]" if cs.clipping != "none"
                else "no force clipping below (F ≤ F_max only) and signed speed commands")
             + (f" and a force-rate limit of {cs.force_rate_max:g} N/s." if cs.force_rate_max
                else "; no force-rate limit."))
    notes = ["The rotor opposite the lost one ({}) carries no thrust at the trim and can only "
             "push, so it pulses: it is commanded to zero {} of the time.".format(
                 rf.opposite_rotor, ", ".join(f"{100 * d['opposite_rotor_zero_fraction']:.0f} % "
                                             f"({f})" for f, d in fids.items()))]
    if design.vehicle.reversible_rotors:
        notes.append("As in the paper: no speed limits and rotors that can pull (negative "
                     "thrust) — physically impossible for fixed-pitch rotors. At ideal fidelity "
                     "the simulated thrust and reaction torque are k_f Ω|Ω| and k_m Ω|Ω| "
                     "(a negative speed pulls); realistic fidelity keeps the zero-thrust floor, "
                     "so there the rotor opposite the lost one can still only push.")
    elif design.model.ignore_limits:
        notes.append("Rotor-speed limits and the thrust cap are removed in these simulations, "
                     "as in the seed paper; they do not show what the real vehicle can do. A "
                     "rotor still cannot pull: thrust stays at or above zero.")
    summary = {"fidelities": fids, "metric_names": metric_names, "setup": setup, "notes": notes,
               "controller": {"rate_hz": controller.rate_hz, "law": controller.law,
                              "clipping": cs.clipping,
                              "force_rate_max": cs.force_rate_max or None,
                              "order": int(reduction.K_reduced.nstates)}}
    return StageResult("verification", summary, data,
                       {"results": results, "controller": controller, "x0": x0}, tuple(checks))


STAGES = (
    Stage("vehicle", build_vehicle, (), "vehicle"),
    Stage("model", build_model, ("vehicle",), "trim and linearisation"),
    Stage("synthesis", synthesise, ("model",), "H∞ loop-shaping synthesis"),
    Stage("reduction", reduce_order, ("model", "synthesis"), "order reduction"),
    Stage("certificates", certify, ("model", "reduction"), "certificates"),
    Stage("verification", verify, ("vehicle", "model", "reduction"), "nonlinear verification"),
)
