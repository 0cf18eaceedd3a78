"""Report section of a cascaded PD (or PID) variant: its gains and, when it has them,
the adaptive integral terms' γ analysis.

Stage ``<V>/gains``.
"""

from __future__ import annotations

import math

from .._blocks import Cell, Heading, Markup, Para, StageState, Table, fmt
from . import register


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
    return out
