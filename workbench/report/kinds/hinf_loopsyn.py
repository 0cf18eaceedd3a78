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
    fmt,
    slug,
    verdict_cell,
)
from .._rationale import rationale_para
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
    out += rationale_para(run, "controllers", v, "synthesis", label="Rationale (synthesis)")
    out += rationale_para(
        run, "controllers", v, "synthesis", "target", label="Rationale (target loop)"
    )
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
            Para(
                "How closely the achieved loop G K follows the target G_d, band by band "
                "(ω_c the crossover): below the crossover the shortfall is the most σ_min(G K) "
                "falls short of |G_d|, above it the excess is the most σ_max(G K) rises above "
                "|G_d| (≤ 0 dB: met); the mean deviation is the band's mean |dB| distance of "
                "the singular values' geometric mean from |G_d|."
            ),
            Table(
                (
                    "band",
                    "from (rad/s)",
                    "to (rad/s)",
                    "shortfall (dB)",
                    "excess (dB)",
                    "mean deviation (dB)",
                ),
                tuple(
                    (
                        r.get("band"),
                        r.get("w_lo"),
                        r.get("w_hi"),
                        r.get("shortfall_db"),
                        r.get("excess_db"),
                        r.get("mean_dev_db"),
                    )
                    for r in syn["fit"]
                ),
                cls="fit",
                numeric=(False, True, True, True, True, True),
            ),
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
    out += rationale_para(run, "controllers", v, "reduction", label="Rationale (reduction)")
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
    out += rationale_para(run, "controllers", v, "inner_loop", label="Rationale (inner loop)")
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


# the closed-loop functions the certificates stage saves (``loops/<name>_<full|reduced>``)
_LOOP_NAMES = {
    "S_out": "S_o = (I + G K)⁻¹",
    "T_out": "T_o = G K (I + G K)⁻¹",
    "S_in": "S_i = (I + K G)⁻¹",
    "T_in": "T_i = K G (I + K G)⁻¹",
    "KS": "K S_o",
    "SG": "S_o G",
}


def _db(x) -> str:
    x = float(x)
    return fmt(20.0 * np.log10(x)) + "\u00a0dB" if x > 0 else "−∞\u00a0dB"


def _sigma_figure(run, v, fid, caption, curves, title, *, nyquist=None):
    """A σ plot of ``curves`` (label -> loops array name) from the certificates stage."""
    st = f"{v}/certificates"
    keys = {label: f"{st}/loops/{k}" for label, k in curves.items()}

    def draw():
        fig, (ax,) = F.new_axes(width=6.4, height=3.4)
        F.sigma_plot(
            run.array(f"{st}/loops/omega"),
            {label: run.array(k) for label, k in keys.items()},
            ax=ax,
            title=title,
        )
        if nyquist:
            ax.axvline(nyquist, color="0.3", lw=0.8, ls=":")
            ax.annotate(
                "Nyquist",
                (nyquist, 0.02),
                xycoords=("data", "axes fraction"),
                fontsize=7,
                ha="right",
                rotation=90,
            )
        return fig

    return Figure(f"{slug(v)}-{fid}", caption, draw, (f"{st}/loops/omega", *keys.values()), st)


def _disturbance_figure(run, v, which, caption, title):
    st = f"{v}/certificates"
    keys = {tag: f"{st}/loops/dist_{which}_{tag}" for tag in ("full", "reduced")}

    def draw():
        fig, (ax,) = F.new_axes(width=6.4, height=3.2)
        F.step_plot(
            run.array(f"{st}/loops/t"),
            {tag: run.array(k) for tag, k in keys.items()},
            ax=ax,
            title=title,
            ylabel="output (scaled)",
        )
        return fig

    return Figure(f"{slug(v)}-dist-{which}", caption, draw, (f"{st}/loops/t", *keys.values()), st)


def _closed_loops(run, v, cert):
    """σ(S), σ(T), σ(KS), σ(SG) of the full and reduced loops; disturbance steps."""
    st = f"{v}/certificates"
    out = [Heading("Closed-loop functions and disturbance responses"), StageState(st)]
    sm = (cert or {}).get("loops_summary") or {}
    if not sm:
        return out
    differ = bool(sm.get("input_output_differ"))
    out.append(
        Para(
            "The loop functions of the design plant G (scaled, continuous) closed with the full "
            "controller K and with the reduced controller K_r, negative feedback. "
            + (
                "S and T differ at the plant output and at the plant input (a multivariable "
                "loop: G K ≠ K G), so both are shown. "
                if differ
                else "S and T at the plant input equal those at the plant output here, so only "
                "the output ones are shown. "
            )
            + "K S_o maps sensor noise and output disturbances to the plant input (the control "
            "effort); S_o G maps an input disturbance to the output."
        )
    )
    both = ("full", "reduced")
    out.append(
        _sigma_figure(
            run,
            v,
            "loops-out",
            "Singular values of the sensitivity S_o and the complementary sensitivity T_o at the "
            "plant output (S_o + T_o = I), full and reduced controller.",
            {
                f"{n} {tag}": f"{k}_{tag}"
                for k, n in (("S_out", "S"), ("T_out", "T"))
                for tag in both
            },
            "at the plant output: S_o and T_o",
        )
    )
    if differ:
        out.append(
            _sigma_figure(
                run,
                v,
                "loops-in",
                "Singular values of S_i and T_i at the plant input (the loop broken at the "
                "actuators), full and reduced controller.",
                {
                    f"{n} {tag}": f"{k}_{tag}"
                    for k, n in (("S_in", "S"), ("T_in", "T"))
                    for tag in both
                },
                "at the plant input: S_i and T_i",
            )
        )
    out.append(
        _sigma_figure(
            run,
            v,
            "loops-ks",
            "Singular values of K S_o (noise and output disturbance to control effort) and "
            "S_o G (input disturbance to output); the dotted line is the controller's Nyquist "
            "frequency.",
            {f"{n} {tag}": f"{k}_{tag}" for k, n in (("KS", "KS"), ("SG", "SG")) for tag in both},
            "K S_o and S_o G",
            nyquist=sm.get("nyquist"),
        )
    )
    ms = next(
        (
            c.get("value")
            for c in (cert.get("items") or [])
            if str(c.get("name", "")).startswith("bounded-real")
        ),
        None,
    )
    rows = []
    for k in ("S_out", "T_out", "S_in", "T_in", "KS", "SG"):
        if not differ and k in ("S_in", "T_in"):
            continue
        pf, pr = sm.get(f"peak_{k}_full"), sm.get(f"peak_{k}_reduced")
        if pf is None or pr is None:
            continue
        rows.append(
            (
                f"peak σ̄({_LOOP_NAMES[k]})",
                f"{fmt(pf)} ({_db(pf)})",
                f"{fmt(pr)} ({_db(pr)})",
                fmt(sm.get(f"peak_{k}_reduced_frequency")),
            )
        )
    if ms is not None:
        rows.append(("certified bound on M_s (bounded-real LMI, reduced loop)", "", fmt(ms), ""))
    if "KS_nyquist_full" in sm:
        rows.append(
            (
                f"σ̄(K S_o) at the Nyquist frequency {fmt(sm['nyquist'])} rad/s",
                f"{fmt(sm['KS_nyquist_full'])} ({_db(sm['KS_nyquist_full'])})",
                f"{fmt(sm['KS_nyquist_reduced'])} ({_db(sm['KS_nyquist_reduced'])})",
                "",
            )
        )
        rows.append(
            (
                "σ̄(D_K): the controller's direct feedthrough (the level of K S_o as ω → ∞)",
                fmt(sm.get("K_D_full")),
                fmt(sm.get("K_D_reduced")),
                "",
            )
        )
    for key, name in (
        ("dist_output_final", "largest output left by a unit output-disturbance step, at the end"),
        ("dist_input_peak", "largest output excursion after a unit input-disturbance step"),
        ("dist_input_final", "largest output left by a unit input-disturbance step, at the end"),
    ):
        if f"{key}_full" in sm:
            rows.append((name, fmt(sm[f"{key}_full"]), fmt(sm[f"{key}_reduced"]), ""))
    out.append(
        Table(
            ("quantity", "full K", "reduced K_r", "at (rad/s, reduced)"),
            tuple(rows),
            cls="loops",
            numeric=(False, True, True, True),
        )
    )
    t_end = None
    key = f"{st}/loops/t"
    if key in run.arrays and run.arrays[key].size:
        t_end = float(run.arrays[key][-1])
    span = ""
    if t_end:
        if sm.get("settled", True):
            span = (
                f" over {fmt(t_end)} s (at least five time constants of the slowest "
                "closed-loop mode)"
            )
        else:
            span = (
                f" over {fmt(t_end)} s (400/ω_c); the slowest closed-loop mode, time constant "
                f"{fmt(sm.get('slowest_time_constant'))} s, has not settled by then, so the "
                "end values are not yet the DC gains"
            )
    out += [
        _disturbance_figure(
            run,
            v,
            "output",
            "Output-disturbance step: a unit step (scaled units) added to each output channel, "
            f"the same channel's response y = S_o d{span}; full (solid) and reduced (dashed) "
            "controller.",
            "output disturbance: y = S_o d, diagonal channels",
        ),
        _disturbance_figure(
            run,
            v,
            "input",
            "Input-disturbance step: a unit step (scaled units) added to each plant input, the "
            f"matching output channel's response y = S_o G d{span}; full (solid) and reduced "
            "(dashed) controller. What is left at the end is S_o G at ω = 0 (zero only "
            "with integral action in the loop).",
            "input disturbance: y = S_o G d, diagonal channels",
        ),
    ]
    return out


def _certificates(run, v, cert):
    st = f"{v}/certificates"
    out = [Heading("Certificates"), StageState(st)]
    out += rationale_para(run, "controllers", v, "certificates", label="Rationale (certificates)")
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
    out += _closed_loops(run, variant, cert)
    out += _certificates(run, variant, cert)
    return out
