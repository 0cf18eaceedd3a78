"""Report section of an H∞ loop-shaping variant: loop shapes, γ and margins, order
reduction, full against reduced controller, certificates.

Stages ``<V>/synthesis``, ``<V>/reduction``, ``<V>/certificates``.
"""

from __future__ import annotations

import numpy as np

from .. import _figures as F
from .._blocks import (
    Cell,
    Figure,
    Heading,
    Markup,
    Para,
    StageState,
    Table,
    complex_list,
    dict_table,
    fmt,
    slug,
    verdict_cell,
)
from . import register


def _loop_shapes(run, v, syn):
    st = f"{v}/synthesis"
    a = run.stage_arrays(st)
    curves = (
        ("sv_plant", "plant G"),
        ("sv_shaped", "shaped plant G W1"),
        ("sv_target", "target G_d"),
        ("sv_loop", "achieved loop G K"),
    )
    needs = tuple(f"{st}/{k}" for k in ("omega", "sv_plant", "sv_shaped", "sv_loop"))
    if "sv_target" in a:  # optional: an ncfsyn design has no target loop
        needs += (f"{st}/sv_target",)

    def draw():
        fig, (ax,) = F.new_axes(width=6.4, height=3.4)
        F.sigma_plot(
            run.array(f"{st}/omega"),
            {label: run.array(f"{st}/{k}") for k, label in curves if f"{st}/{k}" in needs},
            ax=ax,
            title="scaled design plant, singular values",
        )
        return fig

    out = [Heading("Loop shapes"), StageState(st)]
    if syn and syn.get("design_plant"):
        out.append(
            Para(f"Design plant (synthesis, reduction and certificates): {syn['design_plant']}")
        )
    out.append(
        Figure(
            f"{slug(v)}-sigma",
            "Singular values of the scaled design plant G, the "
            "shaped plant G W1, the target loop G_d (dashed) and the achieved loop G K.",
            draw,
            needs,
            st,
        )
    )
    if syn and syn.get("fit"):
        out += [
            Para("How closely the achieved loop follows the target:"),
            dict_table(syn["fit"], cls="fit"),
        ]
    return out


def _synthesis(run, v, syn):
    st = f"{v}/synthesis"
    out = [Heading("Synthesis: γ and margins"), StageState(st)]
    if not syn:
        return out
    out.append(
        Para(
            Markup(
                "Method <code>{}</code>; target {}; crossover {} rad/s; controller "
                "order {}. γ = {} against the optimum γ_min = {}; b(G, K) = {}."
            ).format(
                syn.get("method", ""),
                syn.get("target", ""),
                fmt(syn.get("crossover")),
                fmt(syn.get("order")),
                fmt(syn.get("gamma")),
                fmt(syn.get("gamma_min")),
                fmt(syn.get("ncfmargin")),
            )
        )
    )
    q = syn.get("quantities") or []
    if q:
        out.append(
            Table(
                ("quantity", "value", "unit"),
                tuple((x.get("name"), x.get("value"), x.get("unit", "")) for x in q),
                numeric=(False, True, False),
            )
        )
    key = f"{st}/cl_poles"
    if key in run.arrays:
        out.append(
            Para(
                "Closed-loop poles (design plant, continuous controller): "
                + ", ".join(complex_list(run.arrays[key]))
                + "."
            )
        )
    return out


def _reduction(run, v, red):
    st = f"{v}/reduction"
    out = [Heading("Order reduction"), StageState(st)]
    if red:
        out.append(
            Para(
                Markup("Full order {} → chosen order <b>{}</b> ({}). {}").format(
                    red.get("full_order"),
                    red.get("order"),
                    red.get("method", ""),
                    red.get("rule", ""),
                )
            )
        )

    def draw_hsv():
        fig, (ax,) = F.new_axes(width=5.0, height=3.0)
        F.hsv_plot(run.array(f"{st}/hsv"), (red or {}).get("order"), ax=ax)
        return fig

    out.append(
        Figure(
            f"{slug(v)}-hsv",
            "Hankel singular values of the full controller; the "
            "dashed line marks the chosen order.",
            draw_hsv,
            (f"{st}/hsv",),
            st,
        )
    )
    if red:
        cols = list(red.get("columns") or [])
        rows = red.get("table") or []
        if not cols and rows:
            cols = list(rows[0])
        if cols and rows:
            body = []
            for r in rows:
                cells = []
                for c in cols:
                    x = r.get(c)
                    cells.append(
                        verdict_cell(x)
                        if c in ("verdict", "certified") and isinstance(x, bool)
                        else x
                    )
                body.append(tuple(cells))
            marked = tuple(i for i, r in enumerate(rows) if r.get("order") == red.get("order"))
            out.append(
                Table(
                    tuple(cols),
                    tuple(body),
                    cls="order-table",
                    numeric=tuple(c not in ("verdict", "certified", "stable") for c in cols),
                    marked=marked,
                )
            )
    return out


def _controller(run, v, red):
    st = f"{v}/reduction"
    out = [Heading("Full and reduced controller")]
    if red:
        out.append(
            Para(
                f"The reduced controller runs discretised at {fmt(red.get('rate_hz'))} Hz "
                f"({red.get('discretisation', '')} map)."
            )
        )

    def draw_sigma():
        fig, (ax,) = F.new_axes(width=6.4, height=3.2)
        r = red or {}
        F.sigma_plot(
            run.array(f"{st}/omega"),
            {
                f"full K ({r.get('full_order', '?')} states)": run.array(f"{st}/sv_full"),
                f"reduced K ({r.get('order', '?')} states)": run.array(f"{st}/sv_reduced"),
            },
            ax=ax,
            title="controller singular values",
        )
        return fig

    def draw_step():
        fig, (ax,) = F.new_axes(width=6.4, height=3.2)
        F.step_plot(
            run.array(f"{st}/t_step"),
            {"full": run.array(f"{st}/step_full"), "reduced": run.array(f"{st}/step_reduced")},
            ax=ax,
            title="closed-loop step responses (design plant), diagonal channels",
            ylabel="output (scaled)",
        )
        return fig

    out.append(
        Figure(
            f"{slug(v)}-controller-sigma",
            "Singular values of the full and the reduced controller.",
            draw_sigma,
            tuple(f"{st}/{k}" for k in ("omega", "sv_full", "sv_reduced")),
            st,
        )
    )
    out.append(
        Figure(
            f"{slug(v)}-controller-step",
            "Closed-loop step responses on the linear "
            "design plant, full (solid) and reduced (dashed).",
            draw_step,
            tuple(f"{st}/{k}" for k in ("t_step", "step_full", "step_reduced")),
            st,
        )
    )
    return out


def _certificates(run, v, cert):
    st = f"{v}/certificates"
    out = [Heading("Certificates"), StageState(st)]
    if not cert:
        return out
    items = cert.get("items") or []
    if items:
        out.append(
            Table(
                ("certificate", "value", "limit", "verdict", "explanation"),
                tuple(
                    (
                        c.get("name"),
                        c.get("value"),
                        Cell(f"{c.get('relation', '')} {fmt(c.get('limit'))}".strip(), "num"),
                        verdict_cell(c.get("verdict")),
                        c.get("explanation", ""),
                    )
                    for c in items
                ),
                cls="certificates",
                numeric=(False, True, False, False, False),
            )
        )
    else:
        out.append(Para("No certificate was asked for."))
    m = cert.get("margins") or {}
    if m:
        rows = []
        names = {
            "b_shaped": "b(G_s, K_s) of the shaped design",
            "disk_margin_input_loops": "disk margin α per input loop",
            "disk_margin_input_multiloop": "multiloop disk margin α at the plant input",
            "phase_margin_input_loops": "phase margin per input loop (deg)",
            "plant_states": "design-plant states",
        }
        for k, x in m.items():
            rows.append((names.get(k, k), fmt(x)))
        out += [
            Para("Margins of the reduced loop K_r G (whether or not they are certificates):"),
            Table(("margin", "value"), tuple(rows), numeric=(False, True)),
        ]
    key = f"{st}/cl_poles_discrete"
    if key in run.arrays and run.arrays[key].size:
        rho = float(np.max(np.abs(run.arrays[key])))
        out.append(
            Para(
                f"Spectral radius of the discrete closed loop: {fmt(rho)} "
                f"({run.arrays[key].size} eigenvalues)."
            )
        )
    return out


@register("hinf_loopsyn")
def section(run, variant: str) -> list:
    """Loop shapes, synthesis, reduction, controller comparison, certificates of ``variant``."""
    syn = run.stage(f"{variant}/synthesis")
    red = run.stage(f"{variant}/reduction")
    cert = run.stage(f"{variant}/certificates")
    out = []
    out += _loop_shapes(run, variant, syn)
    out += _synthesis(run, variant, syn)
    out += _reduction(run, variant, red)
    out += _controller(run, variant, red)
    out += _certificates(run, variant, cert)
    return out
