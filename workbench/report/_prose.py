"""Sentences about a run, built from its saved design and numbers (the report's prose).

The pipeline stores facts (the resolved design, per-flight quantities); the sentences a
reader sees are written here, from the run folder alone.
"""

from __future__ import annotations

from ._blocks import fmt

__all__ = ["scenario_setup", "flight_notes", "verification_notes"]


def _g(x) -> str:
    return fmt(float(x))


def _vec(v) -> str:
    return "[" + ", ".join(_g(x) for x in v) + "]"


def scenario_setup(design: dict, scenario: str, model: dict | None) -> str:
    """One sentence on what a scenario flies: initial states, reference, wind, faults, fidelity.

    Examples
    --------
    >>> d = {"simulation": {"seed": 1, "physics_hz": 1000.0, "delay": True,
    ...                     "noise": {"attitude": 0.0, "rates": 0.0}},
    ...      "scenarios": {"s": {"duration": 5.0, "initial_states": {"count": 4,
    ...                    "distribution": "uniform", "attitude": 0.1}}}}
    >>> scenario_setup(d, "s", None)[:80]
    '4 seeded initial states (seed 1; uniform: roll and pitch ±0.1 rad), 5 s; referen'
    """
    sim = design.get("simulation") or {}
    sc = (design.get("scenarios") or {}).get(scenario) or {}
    ic = sc.get("initial_states") or {}
    dist = ic.get("distribution", "uniform")
    pm = "±" if dist == "uniform" else "σ "
    drawn = [
        f"{name} {pm}{_g(ic.get(key, 0.0))} {unit}"
        for name, key, unit in (
            ("roll and pitch", "attitude", "rad"),
            ("p and q", "rates", "rad/s"),
            ("r − r̄", "yaw_rate", "rad/s"),
            ("position", "position", "m"),
            ("velocity", "velocity", "m/s"),
        )
        if float(ic.get(key, 0.0) or 0.0) > 0
    ]
    ref = sc.get("reference") or {"kind": "hold"}
    kind = ref.get("kind", "hold")
    refs = {
        "hold": "hold " + (f"{_vec(ref['position'])} m" if ref.get("position") else "the start"),
        "step": f"position step to {_vec(ref.get('target', []))} m at {_g(ref.get('at', 0))} s",
        "schedule": "a schedule of positions and yaws",
        "waypoints": "straight legs between waypoints",
        "min_jerk": "minimum-jerk legs between waypoints",
        "attitude": "a schedule of Euler-angle commands (φ, θ, ψ)",
    }.get(kind, kind)
    w = sc.get("wind") or {}
    wind = []
    if any(w.get("mean", ()) or ()):
        wind.append(f"mean wind {_vec(w['mean'])} m/s")
    if w.get("turbulence"):
        wind.append(f"{_g(w['turbulence'])} m/s Dryden turbulence")
    if any(w.get("force", ()) or ()):
        wind.append(f"a constant wind force {_vec(w['force'])} N")
    faults = []
    if model and model.get("failed_rotor") is not None:
        faults.append(f"rotor {model['failed_rotor']} lost at t = 0")
    faults += [f"{f.get('kind')} at {_g(f.get('at', 0))} s" for f in sc.get("faults") or ()]
    dist_n = len(sc.get("disturbances") or ())
    noise = sim.get("noise") or {}
    return (
        f"{ic.get('count', 100)} seeded initial states (seed {sim.get('seed', 0)}; {dist}: "
        + (", ".join(drawn) if drawn else "no perturbation")
        + f"), {_g(sc.get('duration', 0))} s; reference: {refs}; "
        + ("; ".join(wind) if wind else "no wind")
        + (f"; {dist_n} force/torque disturbance(s)" if dist_n else "")
        + ("; " + ", ".join(faults) if faults else "")
        + f". Physics {_g(sim.get('physics_hz', 2000))} Hz; realistic fidelity adds motor lag, "
        f"rotor-speed saturation, sampled sensors ({_noise(noise)}), the as-built rotor "
        f"geometry where the vehicle has one and "
        f"{'a' if sim.get('delay', True) else 'no'} one-sample computation delay."
    )


def _noise(noise: dict) -> str:
    """The sensor noise that is there, e.g. 'noise σ: attitude 0.003 rad, rates 0.01 rad/s'."""
    parts = [
        f"{name} {_g(noise[key])} {unit}"
        for key, name, unit in (
            ("attitude", "attitude", "rad"),
            ("rates", "rates", "rad/s"),
            ("position", "position", "m"),
            ("velocity", "velocity", "m/s"),
        )
        if float(noise.get(key, 0) or 0) > 0
    ]
    return "noise σ: " + ", ".join(parts) if parts else "no noise"


def flight_notes(flight: dict, model: dict | None) -> list[str]:
    """Sentences on one flight's own quantities (e.g. how often a rotor sat at zero)."""
    q = flight.get("quantities") or {}
    out = []
    frac = q.get("opposite_rotor_zero_fraction")
    if frac is not None and model and model.get("opposite_rotor") is not None:
        out.append(
            f"rotor {model['opposite_rotor']} (opposite the lost one) commanded to zero "
            f"{100 * float(frac):.0f} % of the time"
        )
    return out


def verification_notes(design: dict, model: dict | None) -> list[str]:
    """Sentences on what the simulations assume that the real vehicle may not allow."""
    out = []
    if model and model.get("opposite_rotor") is not None:
        o = model["opposite_rotor"]
        speed = next(
            (
                float(row.get("value", 0.0))
                for row in model.get("trim") or ()
                if str(row.get("name", "")).startswith(f"rotor {o} speed")
            ),
            0.0,
        )
        if speed > 0.0:  # an asymmetric vehicle: the opposite rotor carries thrust at the trim
            out.append(
                f"The rotor opposite the lost one ({o}) turns at {speed:.0f} rad/s in the trim; "
                f"it can only push, so that is all the range it has below the trim."
            )
        else:
            out.append(
                f"The rotor opposite the lost one ({o}) carries no thrust at the trim and can "
                f"only push, so it pulses."
            )
    if (design.get("vehicle") or {}).get("reversible_rotors"):
        out.append(
            "As in the paper: no speed limits and rotors that can pull (negative thrust) — "
            "physically impossible for fixed-pitch rotors. At ideal fidelity the simulated "
            "thrust and reaction torque are k_f Ω|Ω| and k_m Ω|Ω| (a negative speed pulls); "
            "realistic fidelity keeps the zero-thrust floor, so there the rotor opposite the "
            "lost one can still only push."
        )
    elif (design.get("model") or {}).get("ignore_limits"):
        out.append(
            "Rotor-speed limits and the thrust cap are removed in these simulations, as in the "
            "paper; they do not show what the real vehicle can do. A rotor still cannot pull: "
            "thrust stays at or above zero."
        )
    return out
