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
from typing import Any, Mapping

import numpy as np

from ..errors import ModelError, NumericalError
from ._metrics import envelope, per_run_metric
from ._runner import Check, Stage
from ._spec import METRICS, Design

__all__ = ["StageResult", "build_vehicle", "build_model", "synthesise", "reduce_order", "certify",
           "verify", "STAGES", "frequency_grid", "sigma"]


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
    """(n,) log-spaced frequencies, rad/s, five decades below to three above ``center``."""
    c = math.log10(center)
    return np.logspace(c - 4, c + 3, n)


def sigma(sys, omega: np.ndarray) -> np.ndarray:
    """Singular values (min(ny, nu), W) of a continuous LTI system at ``omega`` (rad/s)."""
    import control as ct

    S = ct.ss(sys)
    A, B, C, D = (np.asarray(M, float) for M in (S.A, S.B, S.C, S.D))
    n = A.shape[0]
    out = np.empty((min(C.shape[0], B.shape[1]), omega.size))
    if n:
        # Hessenberg form keeps the per-frequency solve cheap and accurate
        import scipy.linalg as sla

        H, Q = sla.hessenberg(A, calc_q=True)
        Bh, Ch = Q.T @ B, C @ Q
    for k, w in enumerate(omega):
        G = D.astype(complex)
        if n:
            G = G + Ch @ np.linalg.solve(1j * w * np.eye(n) - H, Bh)
        out[:, k] = np.linalg.svd(G, compute_uv=False)
    return out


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

    Returns
    -------
    StageResult
        Objects ``model`` (the linearize result), ``plant`` (physical units) and
        ``scaled`` (the plant loop shaping works on).
    """
    from ..linearize import rotor_failure_model

    spec = design.model
    v = vehicle.vehicle
    if spec.kind != "rotor_failure":
        raise ModelError(f"model.kind = {spec.kind!r}: this pipeline verifies rotor-failure "
                         f"designs only; expected 'rotor_failure'")
    if not 1 <= spec.failed_rotor <= v.n_rotors:
        raise ModelError(f"model.failed_rotor = {spec.failed_rotor}: {v.name} has rotors 1.."
                         f"{v.n_rotors}")
    scaling = _scaling(design, 3, 3)
    model = rotor_failure_model(v, spec.failed_rotor, ignore_limits=True, scaling=scaling)
    feas = model.feasibility
    plant = model.sys
    scaled = model.scaled()
    poles = np.linalg.eigvals(np.asarray(plant.A))
    zeros = np.asarray(plant.zeros() if hasattr(plant, "zeros") else [], complex)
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
                        worst, 1.0, "× ω_max", "<=", "", feas.message),)
    summary = {
        "kind": spec.kind,
        "description": f"{v.name}, rotor {spec.failed_rotor} lost: reduced spinning-hover "
                       f"model (A_r, B_r, C), {plant.nstates} states",
        "failed_rotor": spec.failed_rotor,
        "opposite_rotor": model.opposite_rotor,
        "feasible": bool(feas.feasible),
        "message": feas.message,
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
                       {"model": model, "plant": plant, "scaled": scaled, "trim": t}, checks)


# ------------------------------------------------------------------ stage 3: synthesis

def _target(design: Design, n: int):
    tg = design.synthesis.target
    if tg.kind == "integrator":
        return _diag_tf([tg.crossover], [1.0, 0.0], n), f"G_d = {tg.crossover:g}/s per loop"
    return (_diag_tf([tg.gain], [tg.tau, 1.0], n),
            f"G_d = {tg.gain:g}/({tg.tau:g} s + 1) per loop")


def _target_crossover(design: Design) -> float:
    tg = design.synthesis.target
    if tg.kind == "integrator":
        return tg.crossover
    return math.sqrt(max(tg.gain ** 2 - 1.0, 1e-12)) / tg.tau


def synthesise(design: Design, model: StageResult) -> StageResult:
    """H∞ loop-shaping controller for the scaled design plant.

    Returns
    -------
    StageResult
        Objects ``K`` (scaled plant, negative feedback), ``design`` (the synthesis result),
        ``Gs`` (shaped plant).
    """
    import control as ct

    from .. import synthesis as syn

    G = model.scaled
    n = G.noutputs
    spec = design.synthesis
    if spec.method == "loopsyn":
        Gd, tdesc = _target(design, n)
        res = syn.loopsyn(G, Gd)
        wc = _target_crossover(design)
    else:
        w = spec.weights
        W1 = _diag_tf([w.gain, w.gain * w.zero], [1.0, 0.0], n) if w.zero > 0 else w.gain
        res = syn.ncfsyn(G, W1=W1, factor=spec.gamma_factor)
        Gd, tdesc = None, f"W1 = {w.gain:g}(s + {w.zero:g})/s" if w.zero else f"W1 = {w.gain:g}"
        wc = max(w.zero, 1.0) * 10
    K = res.K
    omega = frequency_grid(wc)
    L = G * K
    data = {"omega": omega, "sv_plant": sigma(G, omega), "sv_loop": sigma(L, omega)}
    if getattr(res, "Gs", None) is not None:
        data["sv_shaped"] = sigma(res.Gs, omega)
    if Gd is not None:
        data["sv_target"] = sigma(Gd, omega)
    cl = ct.feedback(L, np.eye(n))
    cl_poles = np.linalg.eigvals(np.asarray(ct.ss(cl).A))
    if np.any(cl_poles.real >= 0):
        raise NumericalError(f"synthesis: the closed loop is unstable (largest real part "
                             f"{cl_poles.real.max():.3g} 1/s)")
    b = float(syn.ncfmargin(G, K)) if hasattr(syn, "ncfmargin") else 1.0 / float(res.gamma)
    quantities = [
        {"name": "γ_min (optimal)", "value": float(res.gamma_min), "unit": "-"},
        {"name": "γ (achieved)", "value": float(res.gamma), "unit": "-"},
        {"name": "ncfmargin b(G, K) = 1/γ", "value": b, "unit": "-"},
    ]
    margins = {}
    if hasattr(syn, "margins"):
        m = syn.margins(L)
        margins = m.to_dict() if hasattr(m, "to_dict") else dict(m)
        for k, val in margins.items():
            if isinstance(val, (int, float)):
                quantities.append({"name": k, "value": float(val), "unit": ""})
    data["cl_poles"] = cl_poles
    summary = {
        "method": spec.method,
        "target": tdesc,
        "order": int(K.nstates),
        "gamma_min": float(res.gamma_min),
        "gamma": float(res.gamma),
        "ncfmargin": b,
        "margins": margins,
        "quantities": quantities,
    }
    return StageResult("synthesis", summary, data, {"K": K, "result": res,
                                                    "Gs": getattr(res, "Gs", None), "G": G})


# ------------------------------------------------------------------ stage 4: reduction

def reduce_order(design: Design, model: StageResult, synthesis: StageResult) -> StageResult:
    """Order reduction of the controller and its discretisation for ``controller_hz``.

    Returns
    -------
    StageResult
        Objects ``K_full``, ``K_reduced`` (continuous, scaled plant) and ``K_discrete``.
    """
    import control as ct

    from .. import synthesis as syn

    spec = design.reduction
    G, K = model.scaled, synthesis.K
    full = int(K.nstates)
    if spec.method == "none":
        red = None
        Kr, order, table = K, full, []
    else:
        red = syn.reduce_controller(G, K, order=spec.order if spec.method == "fixed" else None,
                                    keep=spec.margin_keep)
        Kr, order = red.K, int(red.order)
        table = list(red.table) if hasattr(red, "table") else []
    hsv = np.asarray(syn.hsvd(K), float)
    rate = design.verification.controller_hz
    Kd = ct.c2d(ct.ss(Kr), 1.0 / rate, method="tustin")
    omega = synthesis.data["omega"]
    n = G.noutputs
    t_step = np.linspace(0.0, 10.0 / _bandwidth(synthesis), 400)
    T_full = ct.feedback(G * K, np.eye(n))
    T_red = ct.feedback(G * Kr, np.eye(n))
    columns = list(table[0].keys()) if table else []
    summary = {
        "method": spec.method,
        "full_order": full,
        "order": order,
        "table": table,
        "columns": columns,
        "rule": getattr(red, "rule", ""),
        "rate_hz": rate,
        "discretisation": "Tustin (bilinear)",
    }
    data = {"hsv": hsv, "omega": omega, "sv_full": sigma(K, omega), "sv_reduced": sigma(Kr, omega),
            "t_step": t_step, "step_full": _step(T_full, t_step), "step_reduced": _step(T_red, t_step)}
    return StageResult("reduction", summary, data, {"K_full": K, "K_reduced": Kr,
                                                    "K_discrete": Kd, "result": red})


def _bandwidth(synthesis: StageResult) -> float:
    sv = synthesis.data["sv_loop"][0]
    om = synthesis.data["omega"]
    below = np.nonzero(sv < 1.0)[0]
    return float(om[below[0]]) if below.size else float(om[-1])


# ------------------------------------------------------------------ stage 5: certificates

def certify(design: Design, model: StageResult, reduction: StageResult) -> StageResult:
    """Certificates of the reduced loop: Lyapunov LMI, bounded-real LMI, ncfmargin."""
    from .. import synthesis as syn
    from ..certify import lmi

    spec = design.certificates
    G, Kr = model.scaled, reduction.K_reduced
    items = []
    b = float(syn.ncfmargin(G, Kr))
    items.append({"name": "ncfmargin of the reduced loop", "passed": b >= spec.ncfmargin_min,
                  "value": b, "limit": spec.ncfmargin_min, "relation": ">=",
                  "detail": "b(G, K_r), robust stability to normalised coprime-factor "
                            "perturbations of this size"})
    if spec.lyapunov:
        c = lmi.lyapunov_certificate(G, Kr)
        items.append({"name": "Lyapunov LMI (closed loop stable)", "passed": bool(c.passed),
                      "value": float(getattr(c, "value", float("nan"))), "limit": 0.0,
                      "relation": ">=", "detail": getattr(c, "detail", "")})
    if spec.bounded_real:
        c = lmi.bounded_real_certificate(G, Kr)
        items.append({"name": "bounded-real LMI (certified H∞ bound)",
                      "passed": bool(c.passed) and float(c.value) <= spec.hinf_max,
                      "value": float(c.value), "limit": spec.hinf_max, "relation": "<=",
                      "detail": getattr(c, "detail", "")})
    checks = tuple(Check(i["name"], "certificate", bool(i["passed"]), float(i["value"]),
                         float(i["limit"]), "", i["relation"], "", i["detail"]) for i in items)
    return StageResult("certificates", {"items": items}, {}, {}, checks)


# ------------------------------------------------------------------ stage 6: verification

def _initial_states(design: Design, trim_state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, nx) random initial states about the trim (roll, pitch, p, q, r)."""
    from ..sim._geometry import euler_to_quat  # noqa: F401  (may not exist)

    raise NotImplementedError


def verify(design: Design, vehicle: StageResult, model: StageResult,
           reduction: StageResult) -> StageResult:
    """Monte-Carlo verification in the nonlinear simulator at each fidelity."""
    raise NotImplementedError("verification stage: waiting for workbench.controllers.rotor_failure")


STAGES = (
    Stage("vehicle", build_vehicle, (), "vehicle"),
    Stage("model", build_model, ("vehicle",), "trim and linearisation"),
    Stage("synthesis", synthesise, ("model",), "H∞ loop-shaping synthesis"),
    Stage("reduction", reduce_order, ("model", "synthesis"), "order reduction"),
    Stage("certificates", certify, ("model", "reduction"), "certificates"),
    Stage("verification", verify, ("vehicle", "model", "reduction"), "nonlinear verification"),
)
