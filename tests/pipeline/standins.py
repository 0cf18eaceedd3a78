"""Small stand-in stages for testing the runner, run folders, reports and CLI on their own.

They produce results of the same shape as the real stages (the keys the report
reads) from a tiny closed-form system, in milliseconds.  Behaviour switches
(a failing requirement, a numerical failure, an interrupt) are arguments.
"""

from __future__ import annotations

import numpy as np

from workbench.errors import NumericalError
from workbench.pipeline import Check, Stage, StageResult, parse_design

FIDS = ("ideal", "realistic")

DESIGN = {
    "schema_version": 1,
    "name": "standin",
    "description": "stand-in design for the infrastructure tests",
    "vehicle": {"preset": "crazyflie21"},
    "model": {"kind": "rotor_failure", "failed_rotor": 4},
    "synthesis": {"method": "loopsyn", "target": {"crossover": 10.0}},
    "verification": {
        "duration": 1.0,
        "initial_states": {"count": 4},
        "requirements": [{"metric": "max_abs_roll_pitch", "max": 0.05, "after": 0.5}],
    },
}


def design(**changes):
    raw = {**DESIGN, **changes}
    return parse_design(raw, file="standin.toml", check_vehicle=False)


def _vehicle(d):
    params = [{"name": "mass", "value": 0.03, "unit": "kg", "source": "datasheet", "guess": False},
              {"name": "k_r", "value": [1.1e-5] * 3, "unit": "N m s", "source": "estimate",
               "guess": True}]
    return StageResult("vehicle", {"preset": d.vehicle.preset, "overrides": {}, "parameters": params,
                                   "limits_ignored": d.model.ignore_limits})


def _model(d, vehicle, feasible=True):
    poles = np.array([-1.0 + 2.0j, -1.0 - 2.0j, -0.5])
    checks = (Check("trim within the rotor-speed limits", "feasibility", feasible,
                    0.9 if feasible else 1.0116, 1.0, "× ω_max", "<=", "",
                    "" if feasible else "rotors 1 and 3 need 2529 rad/s, limit 2500 rad/s"),)
    return StageResult("model", {"kind": "rotor_failure", "feasible": feasible,
                                 "message": "" if feasible else "rotors 1 and 3 need 2529 rad/s, "
                                                                "limit 2500 rad/s",
                                 "limits_ignored": d.model.ignore_limits,
                                 "trim": [{"name": "spin rate r̄", "value": 90.96, "unit": "rad/s"}],
                                 "states": ["phi", "theta", "p"], "inputs": ["u1"],
                                 "outputs": ["phi"]},
                       {"poles": poles, "zeros": np.zeros(0, complex)}, {}, checks)


def _synthesis(d, model):
    w = np.logspace(-2, 3, 50)
    g = 1.0 / np.abs(1j * w + 1.0)
    return StageResult("synthesis", {"method": "loopsyn", "target": "G_d = 10/s", "order": 4,
                                     "gamma_min": 1.5, "gamma": 1.65,
                                     "quantities": [{"name": "γ_min", "value": 1.5, "unit": "-"}]},
                       {"omega": w, "sv_plant": g[None], "sv_shaped": 10 * g[None],
                        "sv_target": (10 / w)[None], "sv_loop": (9 / w)[None]})


def _reduction(d, model, synthesis):
    t = np.linspace(0, 1, 20)
    y = (1 - np.exp(-5 * t))[:, None, None]
    table = [{"order": k, "stable": True, "ncfmargin": 0.4 - 0.01 * k, "accepted": k >= 2}
             for k in range(1, 5)]
    return StageResult("reduction", {"method": "certified", "full_order": 4, "order": 2,
                                     "table": table, "columns": ["order", "stable", "ncfmargin",
                                                                 "accepted"],
                                     "rate_hz": 500.0, "discretisation": "Tustin"},
                       {"hsv": np.array([1.0, 0.5, 1e-3, 1e-4]), "omega": synthesis.data["omega"],
                        "sv_full": synthesis.data["sv_plant"], "sv_reduced": synthesis.data["sv_plant"],
                        "t_step": t, "step_full": y, "step_reduced": y * 1.01})


def _certificates(d, model, reduction, passed=True):
    items = [{"name": "Lyapunov LMI", "passed": passed, "value": 0.1, "limit": 0.0,
              "relation": ">=", "detail": "stand-in"}]
    return StageResult("certificates", {"items": items}, {}, {},
                       tuple(Check(i["name"], "certificate", i["passed"], i["value"], i["limit"],
                                   "", i["relation"]) for i in items))


def _verification(d, vehicle, model, reduction, worst=0.01):
    t = np.linspace(0, d.verification.duration, 11)
    data, fids, checks = {}, {}, []
    for f in FIDS:
        decay = np.exp(-3 * t)
        data[f"{f}/t"] = t
        data[f"{f}/worst_roll"] = 0.1 * decay
        data[f"{f}/worst_pitch"] = -0.05 * decay
        data[f"{f}/worst_r"] = 90.96 + decay
        data[f"{f}/r_trim"] = np.array(90.96)
        data[f"{f}/worst_rotors"] = np.tile([2400.0, 0.0, 2400.0, 100.0], (t.size, 1))
        data[f"{f}/worst_saturated"] = t > 0.8
        data[f"{f}/omega_max"] = np.full(4, 2500.0)
        data[f"{f}/env_tilt"] = np.vstack([q * 0.1 * decay for q in (0, 0.2, 0.5, 0.8, 1)])
        data[f"{f}/env_r_error"] = np.vstack([q * decay for q in (-1, -0.5, 0, 0.5, 1)])
        fids[f] = {"n": d.verification.initial_states.count, "outcomes": {"ok": 4},
                   "metrics": {"max_abs_roll_pitch": worst}, "seconds": 0.01}
        for r in d.verification.requirements:
            checks.append(Check(f"{r.metric} after {r.after:g} s", "requirement", worst <= r.max,
                                worst, r.max, "rad", "<=", f))
    return StageResult("verification", {"fidelities": fids, "metric_names": ["max_abs_roll_pitch"],
                                        "setup": "stand-in campaign"}, data, {}, tuple(checks))


def stages(*, feasible=True, certificate=True, worst=0.01, fail=None, interrupt=None):
    """The stand-in pipeline.

    fail : stage name that raises NumericalError; interrupt : stage name that raises
    KeyboardInterrupt.
    """
    funcs = {
        "vehicle": (_vehicle, ()),
        "model": (lambda d, vehicle: _model(d, vehicle, feasible), ("vehicle",)),
        "synthesis": (_synthesis, ("model",)),
        "reduction": (_reduction, ("model", "synthesis")),
        "certificates": (lambda d, model, reduction: _certificates(d, model, reduction, certificate),
                         ("model", "reduction")),
        "verification": (lambda d, vehicle, model, reduction:
                         _verification(d, vehicle, model, reduction, worst),
                         ("vehicle", "model", "reduction")),
    }
    out = []
    for name, (fn, needs) in funcs.items():
        if name == fail:
            def fn(d, _name=name, **kw):
                raise NumericalError(f"{_name}: stand-in failure (residual 1e3)")
        elif name == interrupt:
            def fn(d, **kw):
                raise KeyboardInterrupt
        out.append(Stage(name, fn, needs, name))
    return out


ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def small(name: str = "flagship", duration: float = 2.5, count: int = 4, **changes):
    """A real design from designs/ with a short, small campaign (for fast tests).

    Requirement times ``after`` are scaled by ``duration`` / the design's duration.
    """
    from workbench.pipeline import load_design, parse_design

    d = load_design(ROOT / "designs" / f"{name}.toml")
    raw = d.to_dict()
    scale = duration / d.verification.duration
    raw["verification"]["duration"] = duration
    raw["verification"]["initial_states"]["count"] = count
    for req in raw["verification"].get("requirements", []):
        req["after"] = req["after"] * scale
    raw["report"]["formats"] = ["html"]
    for key, value in changes.items():
        node = raw
        *parts, last = key.split(".")
        for part in parts:
            node = node[part]
        node[last] = value
    return parse_design(raw)
