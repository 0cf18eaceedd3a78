"""Report section of a ``rotor_failure_position`` variant: the outer position loop (tilt
response and its fit, γ analysis, full-loop eigenvalues, the wind against the tilt the vehicle
can hold), every variant's position error side by side, then the H∞ inner loop's own section.

Stages ``<V>/outer_loop`` and those of ``hinf_loopsyn``.
"""

from __future__ import annotations

import math

from .. import _figures as F
from .._blocks import (
    Cell,
    Figure,
    Heading,
    Para,
    StageState,
    Table,
    fidelities,
    flight_key,
    flights,
    fmt,
    scenarios,
    slug,
    variant_info,
    variants,
    verdict_cell,
)
from . import register
from .hinf_loopsyn import section as _hinf_section


def _intervals(region) -> str:
    if not region:
        return "—"
    return ", ".join(f"({fmt(lo)}, {fmt(hi)})" for lo, hi in region)


def _tilt_figure(run, v):
    st = f"{v}/outer_loop"
    needs = tuple(f"{st}/{k}" for k in ("omega", "p_world", "p_fit"))

    def draw():
        fig, (a1, a2) = F.new_axes(2, width=7.2, height=3.0)
        w = run.array(f"{st}/omega")
        P, Pf = run.array(f"{st}/p_world"), run.array(f"{st}/p_fit")
        a1.plot(w, P[0], label="closed inner loop")
        a1.plot(w, Pf[0], "--", label="fit")
        a1.set_xlabel("world-frame ω (rad/s)")
        a1.set_ylabel("|P_w(jω)|")
        a1.legend(fontsize=7)
        a2.plot(w, P[1], label="closed inner loop")
        a2.plot(w, Pf[1], "--", label="fit")
        a2.set_xlabel("world-frame ω (rad/s)")
        a2.set_ylabel("phase (deg)")
        return fig

    return Figure(
        f"{slug(v)}-tilt-response",
        "World-frame tilt response of the closed inner loop, P_w(jω) = P(j(ω − r̄)) (commanded "
        "to achieved thrust direction, complex tilts n_x + j n_y; not symmetric in ω), closed by "
        "the tilt feedback when k_a > 0, (1 + k_a) P_w/(1 + k_a P_w), and the low-order fit the "
        "γ analysis uses.",
        draw,
        needs,
        st,
    )


def _outer(run, v, ol) -> list:
    out = [Heading("Outer position loop"), StageState(f"{v}/outer_loop")]
    if not ol:
        return out
    out.append(Para(ol.get("description", "")))
    rows = [
        ("k_p (1/s²)", ol.get("kp")),
        ("k_d (1/s)", ol.get("kd")),
        ("tilt feedback k_a", ol.get("tilt_feedback", 0.0)),
        ("γ (1/s³)", ol.get("gamma") if ol.get("adaptive") else "— (PD only)"),
        ("γ choice", ol.get("gamma_choice")),
        ("stable γ, reduced outer loop", _intervals(ol.get("region"))),
        ("stable γ, full linear loop", _intervals(ol.get("full_region"))),
        ("decay rate at γ, reduced loop (1/s)", ol.get("decay_rate")),
        ("γ_max / γ", ol.get("gain_margin") if ol.get("adaptive") else "—"),
        ("max Re λ, full linear loop (1/s)", ol.get("full_abscissa")),
        (
            "tilt-command rotation the full loop tolerates (rad)",
            _intervals([ol["rotation_margin"]]) if ol.get("rotation_margin") else "—",
        ),
        ("rotation of a one-sample delay, r̄/rate (rad)", ol.get("delay_rotation")),
        (
            "max Re λ, full loop without motor lag and delay (ideal fidelity) (1/s)",
            ol.get("ideal_abscissa", math.nan),
        ),
        (
            "tilt-command rotation it tolerates (rad)",
            _intervals([ol["ideal_rotation_margin"]]) if ol.get("ideal_rotation_margin") else "—",
        ),
        ("fit order, max |P_w − fit|", f"{ol.get('fit_order')}, {fmt(ol.get('fit_max_error'))}"),
        ("max |Q| (rotation-variant part)", ol.get("q_max")),
        ("PD static offset (m per N)", ol.get("static_offset_per_newton")),
    ]
    out += [
        Para(
            "γ is chosen on the reduced outer loop — the double integrator with drag, in series "
            "with the fit of the closed inner loop's world-frame tilt response — as the largest "
            "decay rate inside its exact stability interval; the full linear closed loop (design "
            "plant with actuators, reduced K and outer loop, time-invariant in the frame spinning "
            "with the body) is checked by its eigenvalues, on the design plant and on the bare "
            "plant (instantaneous motors, no delay) that ideal fidelity flies."
        ),
        Table(("quantity", "value"), tuple(rows), cls="outer-loop", numeric=(False, True)),
        _tilt_figure(run, v),
    ]
    wind = ol.get("wind") or []
    if wind:
        out += [
            Para(
                "The steady wind force of each scenario on the vehicle at rest (wind.force plus "
                "drag × mean wind) against the tilt the outer loop may command."
            ),
            Table(
                (
                    "scenario",
                    "force (N)",
                    "tilt needed (deg)",
                    "tilt_max (deg)",
                    "PD offset (m)",
                    "feasible",
                ),
                tuple(
                    (
                        w.get("scenario"),
                        w.get("force"),
                        math.degrees(w.get("tilt_needed", float("nan"))),
                        math.degrees(w.get("tilt_max", float("nan"))),
                        w.get("pd_offset"),
                        verdict_cell(w.get("feasible")),
                    )
                    for w in wind
                ),
                cls="wind",
                numeric=(False, True, True, True, True, False),
            ),
        ]
    return out


_METRICS = ("max_position_error", "rms_position_error", "final_position_error")


def _comparison(run) -> list:
    fl = flights(run)
    vs, ss, fs = variants(run), scenarios(run), fidelities(run)
    rows = []
    for s in ss:
        for f in fs:
            for v in vs:
                rec = fl.get((v, s, f))
                if rec is None:
                    continue
                m = rec.get("metrics", {})
                oc = rec.get("outcomes", {})
                bad = sum(n for k, n in oc.items() if k != "ok")
                rows.append(
                    (
                        s,
                        f,
                        variant_info(run, v).get("label") or v,
                        *(Cell(fmt(m.get(k)), "num") if k in m else "—" for k in _METRICS),
                        f"{bad} of {rec.get('n')}",
                    )
                )
    out = [
        Heading("All variants side by side"),
        Para(
            "Worst run of each flight: the largest, RMS and final distance from the held "
            "position (altitude included), and the runs that did not reach the end."
        ),
    ]
    if rows:
        out.append(
            Table(
                ("scenario", "fidelity", "variant", "max (m)", "RMS (m)", "final (m)", "stopped"),
                tuple(rows),
                cls="comparison",
            )
        )
    for s in ss:
        for f in fs:
            keys = {v: flight_key(v, s, f, "env/position_error") for v in vs if (v, s, f) in fl}
            tkey = {v: flight_key(v, s, f, "t") for v in keys}
            needs = tuple(keys.values()) + tuple(tkey.values())

            def draw(keys=keys, tkey=tkey):
                fig, (ax,) = F.new_axes(width=6.4, height=3.2)
                for v, k in keys.items():
                    q = run.array(k)
                    t = run.array(tkey[v])
                    lab = variant_info(run, v).get("label") or v
                    (line,) = ax.plot(t, q[2], label=f"{lab}: median")
                    ax.plot(t, q[4], ":", color=line.get_color(), label=f"{lab}: max")
                ax.axhline(0.5, color="0.5", lw=0.8, ls="--", label="target 0.5 m")
                ax.set_yscale("log")
                ax.set_ylim(bottom=1e-2)
                ax.set_xlabel("t (s)")
                ax.set_ylabel("position error (m)")
                ax.legend(fontsize=6)
                return fig

            out.append(
                Figure(
                    f"rfp-compare-{slug(s)}-{slug(f)}",
                    f"Position error over the runs, scenario {s}, {f} fidelity: median (solid) "
                    f"and largest (dotted) of every variant (log scale).",
                    draw,
                    needs,
                    None,
                )
            )
    return out


def _first_of_kind(run, variant) -> bool:
    mine = [
        v for v in variants(run) if variant_info(run, v).get("kind") == "rotor_failure_position"
    ]
    return bool(mine) and mine[0] == variant


@register("rotor_failure_position")
def section(run, variant: str) -> list:
    """Outer loop, the variants side by side (first such variant), then the inner loop."""
    ol = run.stage(f"{variant}/outer_loop")
    out = _outer(run, variant, ol)
    if _first_of_kind(run, variant):
        out += _comparison(run)
    out.append(Heading("H∞ inner loop"))
    out += _hinf_section(run, variant)
    return out
