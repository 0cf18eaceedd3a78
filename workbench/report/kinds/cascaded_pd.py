"""Report section of a cascaded PD (or PID) variant: its gains and, when it has them,
the adaptive integral terms' γ analysis.

Stage ``<V>/gains``.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import SpecError
from .._blocks import (
    Cell,
    Heading,
    Markup,
    Para,
    StageState,
    Table,
    fidelities,
    flight_key,
    flights,
    fmt,
    scenario_info,
)
from . import register

#: Table III of "Adaptive Control of Quadrotor Susceptible to Disturbance and Rotor
#: Failure" (the circular trajectory of Table II): largest error in flight and at a
#: waypoint, m, per wind case.
PAPER_TABLE3 = {
    "case1": (1.91, 0.02),
    "case2": (2.21, 0.35),
    "case3": (3.12, 0.68),
    "case4": (3.27, 0.22),
}


def _headroom(gamma, gamma_max):
    """γ as a fraction of the stable region's edge, as text."""
    try:
        g, gm = float(gamma), float(gamma_max)
    except (TypeError, ValueError):
        return "—"
    if not math.isfinite(gm):
        return "0 % (no edge)" if math.isinf(gm) else "—"
    if gm == 0:
        return "—"
    return f"{100.0 * g / gm:.0f} %"


def _adaptive(ad: dict) -> list:
    out = [Heading("Adaptive integral terms")]
    gamma = ad.get("gamma")
    out.append(
        Para(
            Markup("Injection <code>{}</code>; adaptation gains γ = {}.").format(
                ad.get("injection", "?"), fmt(gamma)
            )
        )
    )
    rows = []
    for a in ad.get("analysis") or []:
        stable = a.get("stable")
        rows.append(
            (
                a.get("axis"),
                a.get("gamma"),
                a.get("gamma_max"),
                Cell(_headroom(a.get("gamma"), a.get("gamma_max")), "num"),
                a.get("decay_rate"),
                a.get("gain_margin"),
                Cell("yes" if stable else "NO", "pass" if stable else "fail"),
                a.get("explanation", ""),
            )
        )
    if rows:
        out += [
            Para(
                "γ analysis of each axis loop: γ_max is the edge of the region of γ for "
                "which the loop with the adaptive term stays stable; the decay rate is that "
                "of its slowest mode at the chosen γ."
            ),
            Table(
                (
                    "axis",
                    "γ",
                    "γ_max",
                    "γ / γ_max",
                    "decay rate (1/s)",
                    "gain margin",
                    "stable",
                    "explanation",
                ),
                tuple(rows),
                cls="gamma-analysis",
                numeric=(False, True, True, False, True, True, False, False),
            ),
        ]
    else:
        out.append(Para("No γ analysis was recorded."))
    return out


def _case_errors(run, variant: str, scenario: str, fidelity: str, times) -> tuple:
    """(largest error in flight, largest error at the waypoint times) over the runs, m,
    from the flight's envelope of ‖p − p_ref‖ (its maximum over runs)."""
    try:
        t = np.asarray(run.array(flight_key(variant, scenario, fidelity, "t")), float)
        env = np.asarray(run.array(flight_key(variant, scenario, fidelity, "env/position_error")))
    except SpecError:  # an incomplete run folder: the table shows dashes
        return float("nan"), float("nan")
    top = env[-1]
    flight = float(np.nanmax(top)) if top.size else float("nan")
    idx = [int(np.argmin(np.abs(t - w))) for w in times if t.size and t[0] <= w <= t[-1]]
    # an instant after every run was lost has an all-zero envelope: no waypoint reached
    idx = [i for i in idx if np.any(env[:, i] != 0.0)]
    at_wp = float(np.nanmax(top[idx])) if idx else float("nan")
    return flight, at_wp


def _lost(rec: dict) -> tuple:
    """(runs, left the box, diverged) of a flight record."""
    out = rec.get("outcomes") or {}
    return int(rec.get("n", 0)), int(out.get("left_box", 0)), int(out.get("diverged", 0))


def _cases(run, variant: str, facts: tuple, adaptive: dict | None) -> list:
    """Per wind case: the thrust needed, lost control, and the errors beside Table III."""
    fl = flights(run)
    rows, notes = [], []
    paper_rows = False
    unstable = adaptive and any(not a.get("stable", True) for a in adaptive.get("analysis", []))
    n_runs = n_bad = 0
    for fact in facts:
        s = fact.get("scenario")
        th = fact.get("thrust") or {}
        times = fact.get("waypoint_times") or []
        paper = PAPER_TABLE3.get(s) if fact.get("reference") == "circle" else None
        paper_rows = paper_rows or paper is not None
        for f in fidelities(run):
            rec = fl.get((variant, s, f))
            if rec is None:
                continue
            n, box, div = _lost(rec)
            n_runs, n_bad = n_runs + n, n_bad + box + div
            e_fl, e_wp = _case_errors(run, variant, s, f, times)
            feasible = th.get("feasible", True)
            rows.append(
                (
                    scenario_info(run, s).get("label") or s,
                    f,
                    Cell(
                        f"{100 * th.get('fraction', float('nan')):.0f} %"
                        + ("" if feasible else " (impossible)"),
                        "num" if feasible else "fail",
                    ),
                    Cell(
                        f"{box + div} of {n}" + (f" ({div} diverged)" if div else ""),
                        "fail" if box + div else "pass",
                    ),
                    Cell(fmt(e_fl, 3) + (" before the loss" if box + div else ""), "num"),
                    Cell(
                        fmt(e_wp, 3)
                        if times and math.isfinite(e_wp)
                        else ("lost before" if times else "—"),
                        "num",
                    ),
                    Cell("—" if paper is None else f"{paper[0]:g} / {paper[1]:g}", "num"),
                )
            )
        if not th.get("feasible", True):
            notes.append(f"{scenario_info(run, s).get('label') or s}: {th.get('explanation', '')}.")
    if not rows:
        return []
    out = [
        Heading("Wind cases"),
        Para(
            "Per scenario: the thrust the flight needs (the largest ‖m (a_ref + g e_z) − F‖ "
            "over the flight, as a share of what the rotors give), the runs that lost control "
            "(left the validity box or diverged), and the largest position error ‖p − p_ref‖ "
            "over all runs in flight and at the instants the reference arrives at a "
            "waypoint. A lost run's error counts only up to the loss."
        ),
        Table(
            (
                "scenario",
                "fidelity",
                "thrust needed",
                "lost control",
                "largest error in flight (m)",
                "at the waypoints (m)",
                "paper, Table III: in flight / at a waypoint (m)",
            )[: 7 if paper_rows else 6],
            tuple(r[: 7 if paper_rows else 6] for r in rows),
            cls="wind-cases",
            numeric=(False, False, True, False, True, True, True)[: 7 if paper_rows else 6],
        ),
    ]
    for n in notes:
        out.append(Para(n))
    if adaptive:
        g = ", ".join(fmt(x) for x in adaptive.get("gamma", []))
        if unstable:
            out.append(
                Para(
                    f"γ = {g} ({adaptive.get('injection')} injection) lies outside the "
                    f"stability region of the linearised loop with these PD gains: "
                    f"{n_bad} of {n_runs} runs lost control."
                )
            )
        else:
            out.append(
                Para(
                    f"γ = {g} ({adaptive.get('injection')} injection) lies inside the "
                    f"stability region: {n_bad} of {n_runs} runs lost control."
                )
            )
    if paper_rows:
        out.append(
            Para(
                "The paper gives no radius, waypoints, timing or PD gains for its circle; "
                "the workbench flies its own defaults (see the scenario), so the errors are "
                "compared in kind, not digit by digit: the paper's 1.91 m without any wind "
                "is a property of its trajectory and gains, not of the wind. The study page "
                "(Tables I–III reproduced) explains each difference."
            )
        )
    return out


@register("cascaded_pd", "pid")
def section(run, variant: str) -> list:
    """Gains table and adaptive γ analysis of ``variant``."""
    st = f"{variant}/gains"
    res = run.stage(st)
    out = [Heading("Gains"), StageState(st)]
    if not res:
        return out
    out.append(
        Para(
            Markup("Kind <code>{}</code> at {} Hz: {}").format(
                res.get("kind", ""), fmt(res.get("rate_hz")), res.get("description", "")
            )
        )
    )
    gains = res.get("gains") or []
    if gains:
        out.append(
            Table(
                ("gain", "value", "unit"),
                tuple((g.get("name"), g.get("value"), g.get("unit", "")) for g in gains),
                cls="gains",
                numeric=(False, True, False),
            )
        )
    else:
        out.append(Para("The stage recorded no gains."))
    ad = res.get("adaptive")
    if ad:
        out += _adaptive(ad)
    else:
        out.append(Para("No adaptive terms."))
    facts = res.get("scenarios") or ()
    if any(
        f.get("waypoint_times") or not (f.get("thrust") or {}).get("feasible", True) for f in facts
    ):
        out += _cases(run, variant, facts, ad)
    return out
