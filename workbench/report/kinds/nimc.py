"""Report section of a NIMC variant (the Bebop 2 SIL study): gains, sampled attitude loop,
(13) constraints, the 1-D vertical check, tuning, and every flight's claim check with
MIL (ideal) beside SIL (realistic).

Stages ``<V>/tuning``, ``<V>/gains``; the ``prediction`` checks of the variant's flights.
"""

from __future__ import annotations

import re

from .. import _figures as F
from .._blocks import (
    Cell,
    Figure,
    Heading,
    Markup,
    Para,
    StageState,
    Table,
    fmt,
    slug,
    verdict_cell,
)
from . import register


def _yes(ok, yes="yes", no="NO"):
    return Cell(yes if ok else no, "pass" if ok else "fail")


def _gains(res) -> list:
    rows = tuple(
        (g["axis"], g["mu"], g["beta"], g["alpha"], ", ".join(fmt(p) for p in g["poles"]))
        for g in res.get("gains") or []
    )
    return [
        Heading("Law and gains"),
        Para(res.get("description", "")),
        Table(
            ("axis", "μ (s)", "β", "α = 1 − β", "closed-loop poles −1/μ, β/μ (rad/s)"),
            rows,
            cls="gains",
            numeric=(False, True, True, True, False),
        ),
    ]


def _spectral(res, title) -> list:
    rows = tuple(
        (
            s["axis"],
            s["mu"],
            s["beta"],
            f"{s['rho']:.3f}",
            _yes(s["stable"]),
            f"{s['rho_delay']:.3f}",
            _yes(s["stable_delay"]),
        )
        for s in res.get("spectral") or []
    )
    return [
        Heading(title),
        Para(
            "Each attitude axis alone: I·angle¨ = torque behind the motor lag, the PD of (10) "
            "sampled with zero-order hold at the attitude rate; ρ is the spectral radius of the "
            "closed-loop transition matrix (stable when ρ < 1), without and with a one-sample "
            "computation delay."
        ),
        Table(
            ("axis", "μ (s)", "β", "ρ", "stable", "ρ with delay", "stable with delay"),
            rows,
            cls="spectral",
            numeric=(False, True, True, True, False, True, False),
        ),
    ]


def _constraints(res) -> list:
    cons = res.get("constraints") or []
    if not cons:
        return []
    rows = tuple(
        (
            c["name"],
            c["lhs"],
            c["relation"],
            c["rhs"],
            c["unit"],
            verdict_cell(c["verdict"]),
            c["explanation"],
        )
        for c in cons
    )
    return [
        Heading("Constraints (13) on the bounds of the nested saturation"),
        Table(
            ("inequality", "left", "", "right", "unit", "holds", "numbers"),
            rows,
            cls="constraints",
            numeric=(False, True, False, True, False, False, False),
        ),
    ]


def _vertical(res) -> list:
    rows = tuple(
        (v["zdot0"], v["min_u_z"], v["max_abs_z"], _yes(not v["runaway"], "no", "RUNAWAY"))
        for v in res.get("vertical") or []
    )
    return [
        Heading("1-D vertical check"),
        Para(
            "The z loop alone from an upward velocity ż₀ at z = 0: m z̈ = T − m g, the thrust lag, "
            "the thrust clip, the law sampled at the position rate with ZOH and the implemented "
            "inversion u_T = |u_z + m g| (3 s, RK4 at the physics rate). A runaway is max |z| > 100 m."
        ),
        Table(
            ("ż₀ (m/s)", "min u_z (N)", "max |z| (m)", "runaway"),
            rows,
            cls="vertical",
            numeric=(True, True, True, False),
        ),
    ]


def _tuning(run, v, res) -> list:
    if not res or not res.get("requested"):
        return [Para("Gains as given (no tuning stage).")]
    st = f"{v}/tuning"
    out = [Heading("Tuning"), StageState(st), Para(res.get("explanation", ""))]
    rows = []
    for i, ax in enumerate(("x", "y", "z", "φ", "θ", "ψ")):
        rows.append((ax, res["mu_start"][i], res["mu"][i], res["beta_start"][i], res["beta"][i]))
    out.append(
        Table(
            ("axis", "μ start (s)", "μ found (s)", "β start", "β found"),
            tuple(rows),
            cls="tuning",
            numeric=(False, True, True, True, True),
        )
    )
    out.append(
        Table(
            ("gains", f"cost at {res.get('fidelity')} fidelity", "cost at ideal fidelity"),
            (
                ("start", res.get("cost_start"), res.get("cost_ideal_start")),
                ("found", res.get("cost_found"), res.get("cost_ideal_found")),
            ),
            cls="tuning-cost",
            numeric=(False, True, True),
        )
    )
    out += _spectral(res, "Sampled attitude loop of the gains found")
    key = f"{st}/history"

    def draw():
        fig, (ax,) = F.new_axes(width=5.0, height=2.6)
        h = run.array(key)
        ax.semilogy(range(1, len(h) + 1), h, marker="o")
        ax.set_xlabel("generation")
        ax.set_ylabel("best cost")
        return fig

    out.append(Figure(f"{slug(v)}-tuning", "Best cost after each generation.", draw, (key,), st))
    return out


def _flights(run, variant) -> list:
    checks = [
        c
        for c in run.results.get("checks", [])
        if c.get("variant") == variant and c.get("kind") == "prediction"
    ]
    if not checks:
        return [Para("No flight checks were recorded.")]
    order = {"ideal": 0, "realistic": 1}
    checks.sort(
        key=lambda c: (c.get("scenario", ""), c.get("name", ""), order.get(c.get("fidelity"), 2))
    )
    rows = tuple(
        (
            c.get("scenario", ""),
            Cell("MIL (ideal)" if c.get("fidelity") == "ideal" else "SIL (realistic)"),
            c.get("name", ""),
            Cell(fmt(c.get("value")), "num"),
            verdict_cell(c.get("verdict")),
            c.get("explanation", ""),
        )
        for c in checks
    )
    nums = _flight_numbers(run, variant)
    minuz = {
        (c.get("scenario"), c.get("fidelity")): c.get("value")
        for c in checks
        if "runaway" in c.get("name", "")
    }
    side = []
    for sc in sorted({k[0] for k in nums}):
        i, r = (sc, "ideal"), (sc, "realistic")
        if i in nums and r in nums:
            side.append(
                (
                    sc,
                    minuz.get(i),
                    minuz.get(r),
                    fmt(nums[i][0]),
                    fmt(nums[r][0]),
                    nums[i][1],
                    nums[r][1],
                )
            )
    summary = []
    if side:
        summary.append(
            Table(
                (
                    "scenario",
                    "MIL min u_z (N)",
                    "SIL min u_z (N)",
                    "MIL altitude spike (m)",
                    "SIL altitude spike (m)",
                    "MIL runs lost",
                    "SIL runs lost",
                ),
                tuple(side),
                cls="mil-sil",
                numeric=(False, True, True, True, True, False, False),
                caption="−m g = −4.905 N, −2 m g = −9.81 N for the Bebop 2 (m = 0.5 kg).",
            )
        )
        summary += [_altitude_figure(run, variant, sc) for sc, *_ in side]
    return [
        Heading("MIL beside SIL"),
        *summary,
        Para(
            Markup(
                "Every flight of the variant at ideal fidelity (MIL: both loops every physics "
                "step, instant motors, no plant saturation, perfect sensors) beside realistic "
                "fidelity (SIL: 200/100 Hz with ZOH, motor lag, rotor-speed saturation, noisy "
                "sampled sensors, the as-built rotor geometry). <em>value</em> is the flight's "
                "min u_z (N) or, for Algorithm 1, the largest torque change (N m)."
            )
        ),
        Table(
            ("scenario", "fidelity", "claim", "value", "agrees", "numbers"),
            rows,
            cls="flights",
            numeric=(False, False, False, False, False, False),
        ),
    ]


def _flight_numbers(run, variant):
    """(scenario, fidelity) -> (altitude spike m, runs lost) from the variant's claim checks."""
    out = {}
    for c in run.results.get("checks", []):
        if c.get("variant") != variant or "runaway" not in c.get("name", ""):
            continue
        e = c.get("explanation", "")
        sp = re.search(r"altitude spike ([-+0-9.eE]+|nan|inf) m", e)
        lost = re.search(r"(\d+) of (\d+) runs did not reach the end", e)
        out[(c.get("scenario"), c.get("fidelity"))] = (
            float(sp.group(1)) if sp else float("nan"),
            f"{lost.group(1)} of {lost.group(2)}" if lost else "—",
        )
    return out


def _altitude_figure(run, variant, scenario):
    from .._blocks import flight_key

    keys = {
        fid: (
            flight_key(variant, scenario, fid, "t"),
            flight_key(variant, scenario, fid, "first/position"),
            flight_key(variant, scenario, fid, "ref_position"),
        )
        for fid in ("ideal", "realistic")
    }

    def draw():
        fig, (ax,) = F.new_axes(width=6.0, height=2.6)
        for fid, (kt, kp, _) in keys.items():
            t, p = run.array(kt), run.array(kp)
            ax.plot(t, p[:, 2], label="MIL (ideal)" if fid == "ideal" else "SIL (realistic)")
        t, r = run.array(keys["ideal"][0]), run.array(keys["ideal"][2])
        ax.plot(t, r[:, 2], "k--", lw=0.8, label="z_r")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("z (m)")
        ax.set_ylim(-0.5, max(3.0, float(r[:, 2].max()) + 1.0))
        ax.legend(fontsize=7)
        return fig

    return Figure(
        f"{slug(variant)}-{slug(scenario)}-altitude",
        f"Altitude of the first run of {scenario} at both fidelities (the axis is cut at "
        f"the top: a runaway leaves it).",
        draw,
        tuple(k for ks in keys.values() for k in ks),
        "verification",
    )


def _clipping_comparison(run, variant, res) -> list:
    """Algorithm 1 beside the naive-clipping variant with the same law and gains."""
    if res.get("clipping") != "compensate":
        return []
    from .._blocks import variants

    mine = [(g["mu"], g["beta"]) for g in res.get("gains") or []]
    twins = []
    for v in variants(run):
        other = run.stage(f"{v}/gains")
        if (
            v != variant
            and other
            and other.get("clipping") == "naive"
            and other.get("law") == res.get("law")
            and [(g["mu"], g["beta"]) for g in other.get("gains") or []] == mine
        ):
            twins.append(v)
    if not twins:
        return [Para("No variant with the same law and gains clips naively to compare with.")]
    a, b = _flight_numbers(run, twins[0]), _flight_numbers(run, variant)
    rows = tuple(
        (k[0], k[1], fmt(a[k][0]), a[k][1], fmt(b[k][0]), b[k][1]) for k in sorted(a) if k in b
    )
    return [
        Heading(f"Algorithm 1 beside naive clipping ({twins[0]})"),
        Table(
            (
                "scenario",
                "fidelity",
                "naive: altitude spike (m)",
                "naive: runs lost",
                "Algorithm 1: altitude spike (m)",
                "Algorithm 1: runs lost",
            ),
            rows,
            cls="clipping",
            numeric=(False, False, True, False, True, False),
        ),
    ]


@register("nimc")
def section(run, variant: str) -> list:
    """Gains, spectral radii, (13), 1-D check, tuning and the flights of ``variant``."""
    st = f"{variant}/gains"
    res = run.stage(st)
    out = [StageState(f"{variant}/tuning"), StageState(st)]
    out += _tuning(run, variant, run.stage(f"{variant}/tuning"))
    if res:
        out += _gains(res)
        out += _spectral(res, "Sampled attitude loop")
        out += _constraints(res)
        out += _vertical(res)
    out += _flights(run, variant)
    if res:
        out += _clipping_comparison(run, variant, res)
    return out
