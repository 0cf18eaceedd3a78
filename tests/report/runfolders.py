"""Synthetic run folders (results.json schema 2 and arrays.npz) for the report tests.

Small arrays, written in milliseconds; no stage is run.  :func:`build_run` writes
a folder and returns it; :func:`metric_value` is the number a flight's metric has,
so tests can compare the report's numbers with it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.results import write_json

T = 61  # log samples per flight
N = 3  # runs per scenario
DURATION = 3.0
METRICS = {
    "max_abs_roll_pitch": ("rad", "largest |φ| or |θ| after the settling time"),
    "max_yaw_rate_error": ("rad/s", "largest |r − r̄| after the settling time"),
    "max_position_error": ("m", "largest distance from the reference position"),
    "diverged_fraction": ("-", "fraction of runs that did not reach the end"),
    "max_saturation_time": ("s", "longest time a rotor command was at its limit"),
}
HINF, PD = ("hinf", "hinf_loopsyn", "H∞ loop shaping"), ("pd", "cascaded_pd", "cascaded PD")
SCENARIOS = (
    ("gust", "Hover in a gust", "hover at 1 m; a 3 m/s gust from 0.5 s"),
    ("step", "Position step", "a 1 m step in x at 0.2 s; no wind"),
)
FIDELITIES = ("ideal", "realistic")


def metric_value(metric: str, iv: int, js: int, kf: int) -> float:
    """The worst value of ``metric`` for variant ``iv``, scenario ``js``, fidelity ``kf``."""
    base = {
        "max_abs_roll_pitch": 0.0123,
        "max_yaw_rate_error": 0.456,
        "max_position_error": 0.0789,
        "diverged_fraction": 0.0,
        "max_saturation_time": 0.0,
    }[metric]
    if metric == "diverged_fraction":
        return 0.0 if iv == 0 else 1.0 / N * (js + kf)
    if metric == "max_saturation_time":
        return 0.02 * kf * (iv + 1)
    return base * (1 + 0.5 * iv) * (1 + 0.25 * js) * (1 + 0.125 * kf)


def _ok(title, result, seconds=0.01):
    return {"title": title, "status": "ok", "seconds": seconds, "result": result}


def _hinf_stages(v: str, arrays: dict) -> dict:
    omega = np.logspace(-1, 3, 40)
    arrays[f"{v}/synthesis/omega"] = omega
    for k, (g, p) in {"sv_plant": (30.0, 2), "sv_shaped": (50.0, 1), "sv_loop": (20.0, 1)}.items():
        arrays[f"{v}/synthesis/{k}"] = np.vstack([g / omega**p, 0.5 * g / omega**p])
    arrays[f"{v}/synthesis/sv_target"] = (10.0 / omega)[None, :]
    arrays[f"{v}/synthesis/cl_poles"] = np.array([-1 + 2j, -1 - 2j, -5.0 + 0j])
    syn = {
        "method": "loopsyn",
        "target": "G_d = 10/s per loop",
        "design_plant": "the scaled rotor-failure plant in series with the motor lag.",
        "crossover": 10.0,
        "order": 8,
        "gamma_min": 2.3456,
        "gamma": 2.5802,
        "ncfmargin": 0.3876,
        "b_shaped": 0.41,
        "quantities": [
            {"name": "γ_min (optimal for the shaped plant)", "value": 2.3456, "unit": "-"},
            {"name": "γ (achieved)", "value": 2.5802, "unit": "-"},
            {"name": "loop 1 at the plant input: phase margin", "value": 52.5, "unit": "deg"},
        ],
        "fit": [
            {"frequency": 1.0, "target": 10.0, "achieved": 9.1},
            {"frequency": 100.0, "target": 0.1, "achieved": 0.12},
        ],
    }
    hsv = np.array([5.0, 2.0, 0.8, 0.1, 0.01, 0.004, 0.001, 0.0002])
    t_step = np.linspace(0, 2, 50)
    step = 1 - np.exp(-3 * t_step)[:, None, None] * np.ones((1, 2, 2))
    arrays.update(
        {
            f"{v}/reduction/hsv": hsv,
            f"{v}/reduction/omega": omega,
            f"{v}/reduction/sv_full": np.vstack([3 / (1 + omega), 1 / (1 + omega)]),
            f"{v}/reduction/sv_reduced": np.vstack([3.1 / (1 + omega), 1 / (1 + omega)]),
            f"{v}/reduction/t_step": t_step,
            f"{v}/reduction/step_full": step,
            f"{v}/reduction/step_reduced": 0.98 * step,
        }
    )
    red = {
        "method": "certified",
        "full_order": 8,
        "order": 4,
        "table": [
            {
                "order": o,
                "bound": 2 * float(hsv[o:].sum()),
                "nugap": 0.01 * (8 - o),
                "b_reduced": 0.38,
                "stable": True,
                "verdict": o >= 4,
            }
            for o in range(2, 8)
        ],
        "columns": ["order", "bound", "nugap", "b_reduced", "stable", "verdict"],
        "b_full": 0.3876,
        "rule": "Smallest certified order.",
        "rate_hz": 500.0,
        "discretisation": "Tustin",
    }
    arrays[f"{v}/certificates/cl_poles_discrete"] = np.array([0.9 + 0.1j, 0.9 - 0.1j, 0.5 + 0j])
    cert = {
        "items": [
            {
                "name": "ncfmargin b(G, K_r) of the reduced loop",
                "value": 0.38,
                "limit": 0.25,
                "verdict": True,
                "relation": ">=",
                "explanation": "robust stability to coprime-factor perturbations",
            },
            {
                "name": "Lyapunov LMI: discrete closed loop stable",
                "value": 0.906,
                "limit": 1.0,
                "verdict": True,
                "relation": "<",
                "explanation": "P ≻ 0 with AᵀPA − P ≺ 0 at 500 Hz",
            },
        ],
        "margins": {
            "b_shaped": 0.41,
            "disk_margin_input_loops": [0.8, 0.9],
            "disk_margin_input_multiloop": 0.7,
            "phase_margin_input_loops": [50.0, 55.0],
            "plant_states": 7,
        },
    }
    return {
        f"{v}/synthesis": _ok("H∞ synthesis", syn, 0.5),
        f"{v}/reduction": _ok("order reduction", red, 0.2),
        f"{v}/certificates": _ok("certificates", cert, 0.3),
    }


def _pd_stages(v: str, adaptive: bool = True) -> dict:
    res = {
        "kind": "cascaded_pd",
        "rate_hz": 500.0,
        "description": "Mellinger–Kumar cascaded PD with Razinkova's integral terms.",
        "gains": [
            {"name": "kp_pos", "value": 6.5, "unit": "1/s²"},
            {"name": "kd_pos", "value": 4.25, "unit": "1/s"},
            {"name": "kp_att", "value": [120.0, 120.0, 30.0], "unit": "1/s²"},
        ],
        "adaptive": None,
    }
    if adaptive:
        res["adaptive"] = {
            "injection": "torque",
            "gamma": [0.75, 0.8],
            "analysis": [
                {
                    "axis": "x",
                    "gamma": 0.75,
                    "gamma_max": 3.125,
                    "decay_rate": 1.234,
                    "gain_margin": 4.17,
                    "stable": True,
                    "explanation": "γ well inside the region",
                },
                {
                    "axis": "y",
                    "gamma": 0.8,
                    "gamma_max": 3.2,
                    "decay_rate": 1.25,
                    "gain_margin": 4.0,
                    "stable": True,
                    "explanation": "γ well inside the region",
                },
            ],
        }
    return {f"{v}/gains": _ok("gains", res, 0.01)}


def _flight_arrays(arrays, v, s, f, iv, js, kf, n_rotors=4):
    pre = f"verification/{v}/{s}/{f}/"
    t = np.linspace(0.0, DURATION, T)
    amp = 0.01 * (1 + iv) * (1 + js)
    decay = np.exp(-t)
    euler = np.stack([amp * decay * np.sin(5 * t), amp * decay * np.cos(5 * t), 0 * t], axis=1)
    rates = np.stack([0 * t, 0 * t, 20.0 + amp * decay], axis=1)
    ref = np.stack([0 * t + (t > 0.2) * (1.0 if s == "step" else 0.0), 0 * t, 0 * t + 1.0], axis=1)
    pos = ref + np.stack([amp * decay, 0 * t, -amp * decay], axis=1)
    rotors = 1500 + 100 * np.outer(decay, np.arange(1, n_rotors + 1))
    q = np.linspace(0.5, 1.5, 5)[:, None]
    arrays.update(
        {
            pre + "t": t,
            pre + "first/euler": euler,
            pre + "first/rates": rates,
            pre + "first/position": pos,
            pre + "worst/euler": 1.5 * euler,
            pre + "worst/rates": rates,
            pre + "worst/position": ref + 1.5 * (pos - ref),
            pre + "worst/rotors": rotors,
            pre + "worst/saturated": t < 0.1 * (kf + 1),
            pre + "ref_position": ref,
            pre + "omega_max": np.full(n_rotors, 2500.0),
            pre + "r_trim": np.array(20.0),
            pre + "env/tilt": q * np.max(np.abs(euler[:, :2]), axis=1),
            pre + "env/yaw_rate_error": q * amp * decay - 0.5 * amp * decay,
            pre + "env/position_error": q * amp * decay,
            pre + "env/altitude_error": (q - 1.0) * amp * decay,
        }
    )
    for m in METRICS:
        arrays[pre + f"metric/{m}"] = np.linspace(0.5, 1.0, N) * metric_value(m, iv, js, kf)


def build_run(
    path,
    *,
    controllers=(HINF, PD),
    scenarios=SCENARIOS,
    fidelities=FIDELITIES,
    model_kind="rotor_failure",
    fail=None,
    skip_after_fail=True,
    drop=(),
    vehicle_extra=None,
    feasible=True,
    limits_ignored=False,
    adaptive=True,
    extra_stages=None,
) -> Path:
    """Write a v2 run folder at ``path``.

    Parameters
    ----------
    controllers : tuple of (name, kind, label)
    scenarios : tuple of (name, label, setup)
    fail : str, optional
        A stage id recorded as failed (NumericalError); with ``skip_after_fail``
        the later stages of the same variant are skipped.
    drop : tuple of str
        Array keys left out of arrays.npz.
    extra_stages : dict, optional
        More stage records (id -> record), appended to the stage order.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    arrays: dict = {}
    stages: dict = {}
    order: list = []
    rotor_failure = model_kind == "rotor_failure"

    stages["vehicle"] = _ok(
        "vehicle",
        {
            "preset": "crazyflie21",
            "name": "Crazyflie 2.1",
            "description": "A 27 g quadrotor.",
            "overrides": {"mass": 0.0312},
            "n_rotors": 4,
            "mass": 0.0312,
            "parameters": [
                {
                    "name": "mass",
                    "value": 0.0312,
                    "unit": "kg",
                    "source": "override",
                    "guess": False,
                },
                {
                    "name": "k_f",
                    "value": 1.28e-8,
                    "unit": "N s²",
                    "source": "estimate",
                    "guess": True,
                },
            ],
            "limits_ignored": limits_ignored,
        },
    )
    arrays["model/A"] = np.eye(3)
    arrays["model/B"] = np.ones((3, 2))
    arrays["model/C"] = np.eye(3)
    arrays["model/D"] = np.zeros((3, 2))
    arrays["model/poles"] = np.array([-1.0 + 0j, -2.0 + 3.0j, -2.0 - 3.0j])
    arrays["model/zeros"] = np.array([-4.5 + 0j])
    arrays["model/trim_speeds"] = (
        np.array([2100.0, 1500.0, 2100.0, 0.0]) if rotor_failure else np.full(4, 1800.0)
    )
    stages["model"] = _ok(
        "linear model",
        {
            "kind": model_kind,
            "description": ("rotor 4 lost (spinning hover)" if rotor_failure else "hover"),
            "failed_rotor": 4 if rotor_failure else None,
            "opposite_rotor": 2 if rotor_failure else None,
            "feasible": feasible,
            "explanation": (
                "trim needs 2100 rad/s, limit 2500 rad/s"
                if feasible
                else "need 2529 rad/s, limit 2500 rad/s"
            ),
            "limits_ignored": limits_ignored,
            "trim": [{"name": "collective thrust", "value": 0.306, "unit": "N"}],
            "r_bar": 20.0 if rotor_failure else 0.0,
            "states": ["p", "q", "r"],
            "inputs": ["u1", "u2"],
            "outputs": ["φ", "θ", "r − r̄"],
            "scalings": {"inputs": [1.0, 2.0], "outputs": [0.1, 0.1, 1.0]},
            "actuator": {"tau_m": 0.03, "delay": 0.002, "pade_order": 1},
        },
    )
    order += ["vehicle", "model"]
    for name, kind, _label in controllers:
        if kind == "hinf_loopsyn":
            st = _hinf_stages(name, arrays)
        elif kind in ("cascaded_pd", "pid"):
            st = _pd_stages(name, adaptive)
        else:
            st = {
                f"{name}/design": _ok(
                    "design",
                    {"order": 3, "note": "a new kind", "poles": [-1.0, -2.0], "table": [{"a": 1}]},
                )
            }
        stages.update(st)
        order += list(st)
    for sid, rec in (extra_stages or {}).items():
        stages[sid] = rec
        order.append(sid)

    checks = [
        {
            "name": "trim feasible",
            "kind": "feasibility",
            "verdict": feasible,
            "value": 2100.0 if feasible else 2529.0,
            "limit": 2500.0,
            "unit": "rad/s",
            "relation": "<=",
            "fidelity": "",
            "variant": "",
            "scenario": "",
            "explanation": "largest trim rotor speed against its limit",
        }
    ]
    for name, kind, _label in controllers:
        if kind == "hinf_loopsyn":
            for it in stages[f"{name}/certificates"]["result"]["items"]:
                checks.append(
                    {
                        "name": it["name"],
                        "kind": "certificate",
                        "verdict": it["verdict"],
                        "value": it["value"],
                        "limit": it["limit"],
                        "unit": "",
                        "relation": it["relation"],
                        "fidelity": "",
                        "variant": name,
                        "scenario": "",
                        "explanation": it["explanation"],
                    }
                )
    flights = []
    for iv, (v, _kind, _label) in enumerate(controllers):
        for js, (s, _, _) in enumerate(scenarios):
            for kf, f in enumerate(fidelities):
                _flight_arrays(arrays, v, s, f, iv, js, kf)
                mets = {m: metric_value(m, iv, js, kf) for m in METRICS}
                flights.append(
                    {
                        "variant": v,
                        "scenario": s,
                        "fidelity": f,
                        "n": N,
                        "outcomes": {"completed": N},
                        "metrics": mets,
                        "worst_run": (iv + js + kf) % N,
                        "seconds": 0.1,
                        "messages": [],
                        "notes": [],
                    }
                )
                lim = 0.05
                val = mets["max_abs_roll_pitch"]
                checks.append(
                    {
                        "name": "max_abs_roll_pitch after 0.5 s",
                        "kind": "requirement",
                        "verdict": val <= lim,
                        "value": val,
                        "limit": lim,
                        "unit": "rad",
                        "relation": "<=",
                        "fidelity": f,
                        "variant": v,
                        "scenario": s,
                        "explanation": f"worst of {N} runs",
                    }
                )
    ver = {
        "variants": {
            v: {"kind": k, "label": lab, "rate_hz": 500.0, "description": f"the {lab} controller"}
            for v, k, lab in controllers
        },
        "scenarios": {
            s: {"label": lab, "description": lab, "setup": setup, "duration": DURATION, "count": N}
            for s, lab, setup in scenarios
        },
        "fidelities": list(fidelities),
        "fidelity_settings": {
            f: {"noise": f == "realistic", "motor_lag": f == "realistic"} for f in fidelities
        },
        "metrics": {m: {"unit": u, "meaning": mean} for m, (u, mean) in METRICS.items()},
        "metric_names": list(METRICS),
        "flights": flights,
        "notes": ["Every variant flies the same seeds."],
    }
    stages["verification"] = _ok("verification", ver, 1.5)
    order.append("verification")

    if fail is not None:
        rec = stages[fail]
        rec.update(
            status="failed",
            result=None,
            error={
                "type": "NumericalError",
                "message": f"{fail}: the Riccati solver did not converge (residual 3.2e-2)",
                "exit_code": 3,
            },
        )
        for k in [k for k in arrays if k.startswith(fail + "/")]:
            del arrays[k]
        if skip_after_fail and "/" in fail:
            v = fail.split("/")[0]
            later = order[order.index(fail) + 1 :]
            for sid in later:
                if sid.startswith(v + "/"):
                    stages[sid].update(
                        status="skipped",
                        result=None,
                        error={
                            "type": "Skipped",
                            "message": f"needs {fail}, which failed",
                            "exit_code": 3,
                        },
                    )
                    for k in [k for k in arrays if k.startswith(sid + "/")]:
                        del arrays[k]
    checks = [
        c
        for c in checks
        if not (
            (
                c["kind"] == "certificate"
                and stages[f"{c['variant']}/certificates"]["status"] != "ok"
            )
            or (c["kind"] == "requirement" and stages["verification"]["status"] != "ok")
        )
    ]
    for k in drop:
        arrays.pop(k)

    code = 3 if fail else (0 if all(c["verdict"] for c in checks) else 1)
    design = {
        "name": "synthetic",
        "description": "A synthetic two-variant design",
        "vehicle": {"preset": "crazyflie21", **(vehicle_extra or {})},
        "model": {"kind": model_kind},
        "controllers": {v: {"kind": k, "label": lab} for v, k, lab in controllers},
        "scenarios": {
            s: {"label": lab, "duration": DURATION, "count": N} for s, lab, _ in scenarios
        },
        "simulation": {"fidelities": list(fidelities)},
        "requirements": [
            {
                "metric": "max_abs_roll_pitch",
                "max": 0.05,
                "after": 0.5,
                "fidelity": list(fidelities),
                "scenarios": [],
                "variants": [],
            }
        ],
        "report": {"formats": ["html"], "title": "Synthetic report"},
    }
    results = {
        "schema": 2,
        "design": design,
        "stages": stages,
        "stage_order": order,
        "checks": checks,
        "exit_code": code,
        "summary": f"{sum(c['verdict'] for c in checks)} of {len(checks)} checks pass",
        "provenance": {
            "design_name": "synthetic",
            "design_hash": "ab" * 32,
            "seed": 1,
            "python": "3.11.0",
            "platform": "linux",
            "packages": {"numpy": np.__version__, "workbench": "0.1.0"},
            "created": "2025-01-01T00:00:00Z",
            "stage_seconds": {k: r["seconds"] for k, r in stages.items()},
            "pipeline_seconds": 2.5,
            "pipeline_cpu_seconds": 2.4,
            "cpu_count": 2,
        },
    }
    write_json(path / "results.json", results)
    np.savez(path / "arrays.npz", **arrays)
    (path / "design.toml").write_text('name = "synthetic"\n', encoding="utf-8")
    return path


def fmt4(x: float) -> str:
    """The report's 4-significant-digit format of a finite, non-zero number in [1e-3, 1e5).

    Trailing zeros stay when rounding made them (0.017296875 is "0.01730", not "0.0173").
    """
    if x == 0:
        return "0"
    short = f"{x:.4g}"
    return short if abs(float(short) - x) <= 1e-9 * abs(x) else f"{x:#.4g}".rstrip(".")
