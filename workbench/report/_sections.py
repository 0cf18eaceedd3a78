"""The report's sections, built from a saved run folder as lists of blocks.

Fixed sections: summary, design, vehicle, trim, comparison, montecarlo,
provenance; between trim and comparison one section per controller variant,
built by its kind's module (:mod:`workbench.report.kinds`).
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import replace

import numpy as np

from ..runs import SavedRun
from . import _figures as F
from ._blocks import (
    Cell,
    Figure,
    Heading,
    Markup,
    Note,
    Para,
    Pre,
    Section,
    StageState,
    Table,
    complex_list,
    dict_table,
    fidelities,
    flight_key,
    flights,
    fmt,
    scenario_info,
    scenarios,
    slug,
    variant_info,
    variants,
    verdict_cell,
)
from ._campaign import campaign_sections
from ._diagram import diagram_figure
from ._prose import flight_notes, verification_notes
from ._rationale import all_rationales, rationale_para
from .kinds import variant_blocks

__all__ = ["SECTIONS", "build_sections", "variant_section_id"]

#: (id, heading) of the fixed sections, in order; the variant sections
#: (``variant-<name>``) come between ``trim`` and ``comparison``.
SECTIONS = (
    ("summary", "Summary"),
    ("design", "Design"),
    ("vehicle", "Vehicle parameters"),
    ("trim", "Trim and plant"),
    ("comparison", "Comparison"),
    ("montecarlo", "Monte-Carlo envelopes"),
    ("provenance", "Provenance"),
)

#: Metrics for which less is better (the comparison marks the best variant), besides every
#: metric named ``max_…``, ``rms_…`` or ``final_…`` (worst errors and times).
LOWER_IS_BETTER = frozenset({"diverged_fraction"})
_LOWER_PREFIXES = ("max_", "rms_", "final_")


def lower_is_better(metric: str) -> bool:
    return metric in LOWER_IS_BETTER or metric.startswith(_LOWER_PREFIXES)


POSITION_METRICS = ("max_position_error", "final_position_error", "rms_position_error")
_KIND_RANK = {"feasibility": 0, "certificate": 1, "requirement": 2}


def _volatile(text: str) -> Markup:
    return Markup('<span class="volatile">{}</span>').format(text)


def _seconds(x) -> str:
    try:
        return f"{float(x):.2f}"
    except (TypeError, ValueError):
        return "—"


def variant_section_id(variant: str) -> str:
    return f"variant-{slug(variant)}"


# ------------------------------------------------------------------ summary


def _verdict(code) -> Markup:
    if code == 0:
        return Markup('<span class="pass">every check passed</span>')
    if code == 1:
        return Markup(
            '<span class="fail">a requirement, certificate or feasibility check failed</span>'
        )
    if code == 2:
        return Markup('<span class="fail">the run stopped on bad input</span>')
    if code == 3:
        return Markup('<span class="fail">a stage failed numerically</span>')
    return Markup('<span class="fail">the run failed</span>')


def _named(what: str, name: str, label: str) -> str:
    return f"{what} {name}" + (f": {label}" if label and label != name else "")


def display(run: SavedRun, variant: str) -> str:
    """The variant's label in figures; its name too when another variant has the same label."""
    label = variant_info(run, variant)["label"]
    same = [v for v in variants(run) if variant_info(run, v)["label"] == label]
    return label if len(same) <= 1 else f"{variant}: {label}"


def _group_label(run: SavedRun, variant: str, scenario: str) -> str:
    if not variant and not scenario:
        return "Vehicle and model"
    parts = []
    if variant:
        parts.append(_named("variant", variant, variant_info(run, variant)["label"]))
    else:
        parts.append("every variant")
    if scenario:
        parts.append(_named("scenario", scenario, scenario_info(run, scenario)["label"]))
    elif variant:
        parts.append("design and certificates")
    return " — ".join(parts)


def _sorted_checks(run: SavedRun) -> list:
    vs, ss, fs = variants(run), scenarios(run), fidelities(run)

    def rank(seq, x):
        if not x:
            return -1
        return seq.index(x) if x in seq else len(seq)

    checks = list(run.results.get("checks", []))
    return sorted(
        checks,
        key=lambda c: (
            rank(vs, c.get("variant", "")),
            c.get("variant", ""),
            rank(ss, c.get("scenario", "")),
            c.get("scenario", ""),
            _KIND_RANK.get(c.get("kind"), 3),
            c.get("name", ""),
            rank(fs, c.get("fidelity", "")),
            c.get("fidelity", ""),
        ),
    )


def _checks_table(run: SavedRun) -> Table:
    cols = ("check", "kind", "fidelity", "value", "limit", "unit", "verdict")
    rows, group = [], None
    for c in _sorted_checks(run):
        g = (c.get("variant", ""), c.get("scenario", ""))
        if g != group:
            group = g
            rows.append((Cell(_group_label(run, *g), "group", colspan=len(cols), header=True),))
        name = Markup("{}").format(c.get("name", ""))
        if c.get("explanation"):
            name += Markup("<br><small>{}</small>").format(c["explanation"])
        rows.append(
            (
                name,
                c.get("kind", ""),
                c.get("fidelity", ""),
                c.get("value"),
                Cell(f"{c.get('relation', '')} {fmt(c.get('limit'))}".strip(), "num"),
                c.get("unit", ""),
                verdict_cell(c.get("verdict")),
            )
        )
    return Table(
        cols, tuple(rows), cls="checks", numeric=(False, False, False, True, False, False, False)
    )


def _summary(run: SavedRun) -> list:
    res = run.results
    code = res.get("exit_code")
    checks = res.get("checks", [])
    n_ok = sum(bool(c.get("verdict")) for c in checks)
    out = [
        Para(
            Markup("Verdict: {} — {} (exit code {}; {} of {} checks pass).").format(
                _verdict(code), res.get("summary", ""), code, n_ok, len(checks)
            )
        )
    ]
    model, vehicle = run.stage("model") or {}, run.stage("vehicle") or {}
    design = res.get("design", {})
    if model.get("limits_ignored") or vehicle.get("limits_ignored"):
        text = (
            "Actuator limits ignored. This design removes the rotor-speed limits and the "
            'thrust cap, as the seed paper did ("input saturation limits were not '
            'incorporated"): the verification below does not show what the real vehicle '
            "can do."
        )
        if (design.get("vehicle") or {}).get("reversible_rotors"):
            text += (
                " The rotors can also pull (negative thrust) at ideal fidelity, as the "
                "paper's unsaturated simulation implied: physically impossible for "
                "fixed-pitch rotors; realistic fidelity keeps the zero-thrust floor."
            )
        else:
            text += " A rotor still cannot pull, so thrust stays at or above zero."
        out.append(Note(text))
    if model and not model.get("feasible", True):
        out.append(Note(f"Infeasible trim. {model.get('explanation', '')}".strip()))
    if checks:
        out.append(_checks_table(run))
    else:
        out.append(Para("No checks were evaluated."))
    stages = res.get("stages", {})
    order = list(res.get("stage_order", [])) + sorted(
        s for s in stages if s not in res.get("stage_order", [])
    )
    rows = []
    for sid in order:
        rec = stages.get(sid) or {}
        st = rec.get("status", "not run")
        err = rec.get("error") or {}
        note = ": ".join(x for x in (err.get("type", ""), err.get("message", "")) if x)
        rows.append(
            (
                sid,
                rec.get("title", sid),
                Cell(st, "pass" if st == "ok" else "fail"),
                Cell(_volatile(_seconds(rec.get("seconds"))), "num"),
                note,
            )
        )
    out.append(
        Table(("stage", "title", "status", "wall time (s)", "note"), tuple(rows), cls="stages")
    )
    return out


# ------------------------------------------------------------------ design


def _design(run: SavedRun) -> list:
    design = run.results.get("design", {}) or {}
    out = [
        Para(
            Markup("Design <code>{}</code>: {}").format(
                design.get("name", ""), design.get("description", "")
            )
        )
    ]
    out += rationale_para(run)
    vs = variants(run)
    if vs:
        rows = []
        for v in vs:
            info = variant_info(run, v)
            link = Markup('<a href="#{}">{}</a>').format(variant_section_id(v), v)
            rows.append((link, info["kind"], info["label"], info["rate_hz"], info["description"]))
        out += [
            Heading("Controller variants"),
            Table(
                ("variant", "kind", "label", "rate (Hz)", "description"),
                tuple(rows),
                cls="variants",
                numeric=(False, False, False, True, False),
            ),
        ]
    else:
        out.append(Note("The design names no controller variant."))
    ss = scenarios(run)
    if ss:
        rows = tuple(
            (s, i["label"], i["setup"] or i["description"], i["duration"], i["count"])
            for s in ss
            for i in (scenario_info(run, s),)
        )
        out += [
            Heading("Scenarios"),
            Para(
                "Every variant flies every scenario at every fidelity with the same seeds "
                "(run 0 has the same initial state and noise for every variant)."
            ),
            Table(
                ("scenario", "label", "setup", "duration (s)", "runs"),
                rows,
                cls="scenarios",
                numeric=(False, False, False, True, True),
            ),
        ]
        for sc in ss:
            out += rationale_para(run, "scenarios", sc, label=f"Rationale ({sc})")
            out += rationale_para(run, "scenarios", sc, "wind", label=f"Rationale ({sc}, wind)")
    fs = fidelities(run)
    settings = (run.stage("verification") or {}).get("fidelity_settings") or {}
    if fs:
        out += [
            Heading("Fidelities"),
            Table(
                ("fidelity", "settings"),
                tuple((f, fmt(settings.get(f, {}))) for f in fs),
                cls="fidelities",
            ),
        ]
    out += rationale_para(run, "simulation", label="Rationale (simulation)")
    reqs = design.get("requirements") or []
    if reqs and all(isinstance(r, dict) for r in reqs):
        shown = [
            {
                k: ("all" if isinstance(x, list) and not x else x)
                for k, x in r.items()
                if k != "rationale"
            }
            for r in reqs
        ]
        out += [
            Heading("Requirements"),
            Para(
                'Each requirement holds from its time "after" (s) on, for the '
                'fidelities, scenarios and variants listed ("all": every one).'
            ),
            dict_table(shown, cls="requirements"),
        ]
        for i, r in enumerate(reqs):
            out += rationale_para(
                run, "requirements", i, label=f"Rationale (requirement {i + 1}, {r.get('metric')})"
            )
    every = all_rationales(run)
    if every:
        out += [
            Heading("Design rationale"),
            Para(
                "The reasoning the design file gives for its settings, by section (each is "
                "also printed beside the numbers it explains):"
            ),
            Table(
                ("section", "rationale"),
                tuple((Markup("<code>{}</code>").format(k or "(the design)"), t) for k, t in every),
                cls="rationale",
            ),
        ]
    return out


# ------------------------------------------------------------------ vehicle, trim, plant


def _vehicle(run: SavedRun) -> list:
    out = [StageState("vehicle"), *rationale_para(run, "vehicle")]
    veh = run.stage("vehicle")
    if not veh:
        return out
    ov = veh.get("overrides") or {}
    text = Markup("Preset <code>{}</code> ({}{}).").format(
        veh.get("preset", ""),
        veh.get("name", ""),
        f", {veh['n_rotors']} rotors, {fmt(veh.get('mass'))} kg" if "n_rotors" in veh else "",
    )
    if ov:
        text += (
            Markup(" Overrides: ")
            + Markup(", ").join(
                Markup("<code>{} = {}</code>").format(k, fmt(x)) for k, x in ov.items()
            )
            + "."
        )
    text += Markup(
        ' Values marked <span class="guess">guess</span> are estimates, not measurements.'
    )
    out.append(Para(text))
    if veh.get("description"):
        out.append(Para(veh["description"]))
    rows = []
    for p in veh.get("parameters", []):
        src = Markup("{}").format(p.get("source", ""))
        if p.get("guess"):
            src += Markup(' <span class="guess">(guess)</span>')
        rows.append((p.get("name"), p.get("value"), p.get("unit", ""), src))
    out.append(
        Table(
            ("parameter", "value", "unit", "source"),
            tuple(rows),
            cls="parameters",
            numeric=(False, True, False, False),
        )
    )
    return out


def _trim(run: SavedRun) -> list:
    out = [StageState("model"), *rationale_para(run, "model")]
    model = run.stage("model")
    if not model:
        return out
    feasible = model.get("feasible", True)
    out.append(
        Para(
            Markup("Model: <b>{}</b>. Feasible within the actuator limits: {}. {}").format(
                model.get("description") or model.get("kind", ""),
                Markup('<span class="pass">yes</span>')
                if feasible
                else Markup('<span class="fail">no</span>'),
                model.get("explanation", ""),
            )
        )
    )
    rotor_failure = model.get("kind") == "rotor_failure"
    failed, opposite = model.get("failed_rotor"), model.get("opposite_rotor")
    if rotor_failure:
        out.append(
            Para(
                f"Rotor failure: rotor {fmt(failed)} has lost its thrust; the opposite "
                f"rotor {fmt(opposite)} runs slower, and the vehicle hovers spinning "
                f"about its thrust axis at r̄ = {fmt(model.get('r_bar'))} rad/s."
            )
        )
    trim = model.get("trim") or []
    if trim:
        out.append(
            Table(
                ("trim quantity", "value", "unit"),
                tuple((q.get("name"), q.get("value"), q.get("unit", "")) for q in trim),
                cls="trim",
                numeric=(False, True, False),
            )
        )
    key = "model/trim_speeds"
    if rotor_failure and key in run.arrays:
        parts = []
        for i, w in enumerate(np.asarray(run.arrays[key], float).ravel()):
            role = ""
            if failed == i + 1:
                role = " (failed)"
            elif opposite == i + 1:
                role = " (opposite the failed one)"
            parts.append(f"rotor {i + 1} {fmt(float(w))}{role}")
        out.append(Para("Trim rotor speeds: " + ", ".join(parts) + " rad/s.", cls="trim-speeds"))
    out.append(Heading("Plant"))
    out.append(
        Para(
            f"States {', '.join(model.get('states', []))}; inputs "
            f"{', '.join(model.get('inputs', []))}; outputs "
            f"{', '.join(model.get('outputs', []))}."
        )
    )
    act = model.get("actuator")
    if act:
        out.append(
            Para(
                f"Actuator model: motor lag τ_m = {fmt(act.get('tau_m'))} s, delay "
                f"{fmt(act.get('delay'))} s (Padé order {fmt(act.get('pade_order'))}); "
                f"the controllers are designed on the plant in series with it."
            )
        )
    rows = [
        (
            "poles",
            ", ".join(complex_list(run.arrays["model/poles"]))
            if "model/poles" in run.arrays
            else "—",
        ),
        (
            "transmission zeros",
            (", ".join(complex_list(run.arrays["model/zeros"])) or "none (finite)")
            if "model/zeros" in run.arrays
            else "—",
        ),
    ]
    sc = model.get("scalings") or {}
    if sc:
        rows += [
            ("input scales D_u", fmt(sc.get("inputs"))),
            ("output scales D_y", fmt(sc.get("outputs"))),
        ]
    out.append(Table(("", ""), tuple(rows), cls="plant"))

    def draw():
        fig, (ax,) = F.new_axes(width=5.0, height=3.2)
        F.pzmap_plot(
            run.array("model/poles"), run.array("model/zeros"), ax=ax, title="plant poles and zeros"
        )
        return fig

    out.append(
        Figure(
            "pzmap",
            "Poles (×) and transmission zeros (○) of the linearised plant (physical units).",
            draw,
            ("model/poles", "model/zeros"),
            "model",
        )
    )
    return out


# ------------------------------------------------------------------ comparison


def _colors(run: SavedRun) -> dict:
    return {display(run, v): F._COLORS[i % len(F._COLORS)] for i, v in enumerate(variants(run))}


def _metric_units(run: SavedRun) -> dict:
    meta = (run.stage("verification") or {}).get("metrics") or {}
    return {k: (m or {}).get("unit", "") for k, m in meta.items()}


def _listed(x) -> list:
    if x is None or x == "":
        return []
    return [x] if isinstance(x, str) else list(x)


def _limits(
    run: SavedRun, metric: str, scenario: str, fidelity: str, variants_: list | None = None
) -> list[tuple]:
    """Requirement limits on ``metric`` here, as ``(limit, from time)``.

    From the design's requirements (``metric``, ``max``, ``after``, and the
    ``fidelity``, ``scenarios``, ``variants`` they apply to, empty meaning all);
    from the requirement checks (their name starts with the metric) when the
    design lists none for the metric.
    """
    out = set()
    for r in (run.results.get("design") or {}).get("requirements") or []:
        if not isinstance(r, dict) or r.get("metric") != metric:
            continue
        lim = r.get("max", r.get("limit"))
        fid, sc, va = (_listed(r.get(k)) for k in ("fidelity", "scenarios", "variants"))
        if (
            (fid and fidelity not in fid)
            or (sc and scenario not in sc)
            or (va and variants_ is not None and not set(va) & set(variants_))
        ):
            continue
        if isinstance(lim, (int, float)) and np.isfinite(lim):
            out.add((float(lim), float(r.get("after") or 0.0)))
    if out:
        return sorted(out)
    for c in run.results.get("checks", []):
        if (
            c.get("kind") != "requirement"
            or c.get("scenario", "") not in ("", scenario)
            or c.get("fidelity", "") not in ("", fidelity)
        ):
            continue
        name = c.get("metric") or str(c.get("name", "")).split(" ")[0]
        lim = c.get("limit")
        if name == metric and isinstance(lim, (int, float)) and np.isfinite(lim):
            out.add((float(lim), 0.0))
    return sorted(out)


def _scaled(limits, k: float = 1.0, both: bool = False, offset: float = 0.0) -> list[tuple]:
    out = [(offset + k * v, t0) for v, t0 in limits]
    if both:
        out += [(offset - k * v, t0) for v, t0 in limits]
    return out


def _uses(run: SavedRun, scenario: str, metrics) -> bool:
    for (_, s, _), f in flights(run).items():
        if s == scenario and any(m in (f.get("metrics") or {}) for m in metrics):
            return True
    return False


def _spins(run: SavedRun) -> bool:
    """Whether the yaw rate is a quantity to show (a rotor-failure model hovers spinning)."""
    return (run.stage("model") or {}).get("kind") == "rotor_failure"


#: Metric columns per comparison table: more would not fit the width of an A4 page (the
#: table is split into several, each with the scenario, fidelity and variant columns).
METRICS_PER_TABLE = 5


def _metric_header(m: str, unit: str) -> Markup:
    head = Markup("_<wbr>").join(m.split("_"))
    return head if unit in ("", "-", "1") else Markup("{}<br>({})").format(head, unit)


def _failed_requirements(run: SavedRun, v: str, s: str, f: str) -> list[str]:
    """Metrics of the requirements that failed for one flight (variant, scenario, fidelity)."""
    out = []
    for c in run.results.get("checks", []):
        if (
            c.get("kind") == "requirement"
            and not c.get("verdict")
            and c.get("variant", v) == v
            and c.get("scenario", s) == s
            and c.get("fidelity", f) == f
        ):
            name = c.get("metric") or str(c.get("name", "")).split(" ")[0]
            if name not in out:
                out.append(name)
    return out


def _comparison_tables(run: SavedRun, names: list) -> list[Table]:
    """The comparison, split into tables of :data:`METRICS_PER_TABLE` metrics each."""
    if len(names) <= METRICS_PER_TABLE:
        return [_comparison_table(run, names)]
    k = -(-len(names) // METRICS_PER_TABLE)
    size = -(-len(names) // k)
    parts = [names[i : i + size] for i in range(0, len(names), size)]
    return [
        replace(
            _comparison_table(run, part, last=i == len(parts) - 1),
            caption=f"Metrics {i * size + 1}–{i * size + len(part)} of {len(names)}",
        )
        for i, part in enumerate(parts)
    ]


def _comparison_table(run: SavedRun, names: list, last: bool = True) -> Table:
    units = _metric_units(run)
    fl = flights(run)
    vs, ss, fs = variants(run), scenarios(run), fidelities(run)
    cols = ["scenario", "fidelity", "variant", "runs", "outcomes"]
    cols += [_metric_header(m, units.get(m) or "") for m in names]
    if last:
        cols.append("wall time (s)")
    rows = []
    for s in ss:
        for f in fs:
            group = [(v, fl.get((v, s, f))) for v in vs]
            best = {}
            for m in names:
                vals = [
                    float(r["metrics"][m])
                    for _, r in group
                    if r
                    and isinstance((r.get("metrics") or {}).get(m), (int, float))
                    and not math.isnan(r["metrics"][m])
                ]
                if lower_is_better(m) and len(vals) > 1 and not all(x == vals[0] for x in vals):
                    best[m] = min(vals)
            for v, r in group:
                label = variant_info(run, v)["label"]
                vcell = v if label == v else Markup("{}<br><small>{}</small>").format(label, v)
                if r is None:
                    rows.append((s, f, vcell, Cell("not flown", "fail", colspan=len(cols) - 3)))
                    continue
                outc = Markup(", ").join(f"{k}: {n}" for k, n in (r.get("outcomes") or {}).items())
                failed = _failed_requirements(run, v, s, f)
                if failed:  # flown to the end is not the same as meeting the requirements
                    outc += Markup('<br><span class="fail">failed: {}</span>').format(
                        Markup(",<br>").join(Markup("_<wbr>").join(m.split("_")) for m in failed)
                    )
                cells = [s, f, vcell, r.get("n"), outc]
                for m in names:
                    x = (r.get("metrics") or {}).get(m)
                    cells.append(Cell(x, "num best") if m in best and x == best[m] else x)
                if last:
                    cells.append(Cell(_volatile(_seconds(r.get("seconds"))), "num"))
                rows.append(tuple(cells))
    return Table(
        tuple(cols),
        tuple(rows),
        cls="comparison",
        numeric=(False, False, False, True, False) + (True,) * len(names) + (False,) * last,
    )


def _ref_curves(run, v, s, f, rec, fn):
    """Run 0 and (when it is another run) the worst run of one flight, ``fn(run, key, which)``."""
    k = lambda name: flight_key(v, s, f, name)  # noqa: E731
    t = run.array(k("t"))
    w = int(rec.get("worst_run", 0) or 0)
    if w == 0:
        return {"run 0 (also the worst)": (t, fn(run, k, "first"))}
    return {"run 0": (t, fn(run, k, "first")), f"worst (run {w})": (t, fn(run, k, "worst"))}


def _tilt(run, k, which):
    e = np.asarray(run.array(k(f"{which}/euler")), float)
    return np.rad2deg(np.max(np.abs(e[:, :2]), axis=1))


def _pos_error(run, k, which):
    p = np.asarray(run.array(k(f"{which}/position")), float)
    return np.linalg.norm(p - np.asarray(run.array(k("ref_position")), float), axis=1)


def _alt_error(run, k, which):
    p = np.asarray(run.array(k(f"{which}/position")), float)
    return p[:, 2] - np.asarray(run.array(k("ref_position")), float)[:, 2]


def _yaw_rate(run, k, which):
    return np.asarray(run.array(k(f"{which}/rates")), float)[:, 2]


def _overlay(run, s, f, quantity):
    """Figure block: ``quantity`` of every variant that flew ``s`` at ``f``."""
    fl = flights(run)
    flown = [(v, fl[(v, s, f)]) for v in variants(run) if (v, s, f) in fl]
    spec = {
        "tilt": (
            _tilt,
            ("euler",),
            "max(|φ|, |θ|) (deg)",
            "tilt",
            "Largest tilt max(|φ|, |θ|)",
            "max_abs_roll_pitch",
        ),
        "position": (
            _pos_error,
            ("position",),
            "|p − p_ref| (m)",
            "position error",
            "Distance from the reference position",
            "max_position_error",
        ),
        "altitude": (
            _alt_error,
            ("position",),
            "z − z_ref (m)",
            "altitude error",
            "Altitude relative to the reference",
            "max_altitude_error",
        ),
        "yaw_rate": (
            _yaw_rate,
            ("rates",),
            "yaw rate r (rad/s)",
            "yaw rate",
            "Yaw rate about the spinning equilibrium r̄ (dotted, with r̄ ± the requirement's limit)",
            None,
        ),
    }[quantity]
    fn, arrays, ylabel, short, caption, metric = spec
    needs = []
    for v, rec in flown:
        needs += [flight_key(v, s, f, "t")] + [flight_key(v, s, f, f"first/{a}") for a in arrays]
        if int(rec.get("worst_run", 0) or 0) != 0:
            needs += [flight_key(v, s, f, f"worst/{a}") for a in arrays]
        if quantity in ("position", "altitude"):
            needs.append(flight_key(v, s, f, "ref_position"))
    if quantity == "yaw_rate" and flown:
        needs.append(flight_key(flown[0][0], s, f, "r_trim"))
    colors = _colors(run)

    def draw():
        groups = {display(run, v): _ref_curves(run, v, s, f, rec, fn) for v, rec in flown}
        names = [v for v, _ in flown]
        limits = []
        if metric:
            lims = _limits(run, metric, s, f, names)
            limits = _scaled(
                lims, np.rad2deg(1.0) if quantity == "tilt" else 1.0, both=quantity == "altitude"
            )
        if quantity == "yaw_rate":
            r_bar = float(run.array(flight_key(flown[0][0], s, f, "r_trim")))
            limits = [r_bar] + _scaled(
                _limits(run, "max_yaw_rate_error", s, f, names), both=True, offset=r_bar
            )
        fig, (ax,) = F.new_axes(width=6.4, height=2.9)
        F.overlay_plot(
            groups,
            ax=ax,
            ylabel=ylabel,
            limits=tuple(limits),
            colors=colors,
            title=f"{s} at {f}: {short}, every variant",
        )
        return fig

    return Figure(
        f"cmp-{slug(s)}-{slug(f)}-{quantity}",
        f"{caption}, scenario {s} at {f} fidelity: run 0 of each variant (solid; the "
        f"same initial state and noise for every variant) and its worst run (dashed)"
        + ("; dotted: the requirement's limit." if metric else "."),
        draw,
        tuple(needs),
        "verification",
    )


def _rotor_figure(run, s, f):
    fl = flights(run)
    flown = [v for v in variants(run) if (v, s, f) in fl]
    needs = []
    for v in flown:
        needs += [
            flight_key(v, s, f, n) for n in ("t", "worst/rotors", "omega_max", "worst/saturated")
        ]

    def draw():
        n = max(len(flown), 1)
        ncols = min(n, 2)
        nrows = -(-n // ncols)
        fig, axes = F.new_axes(
            ncols,
            nrows=nrows,
            width=6.4 if n == 1 else 3.4 * ncols,
            height=2.8 * nrows,
            sharey=True,
        )
        for ax, v in zip(axes, flown):
            w = int(fl[(v, s, f)].get("worst_run", 0) or 0)
            key = [
                flight_key(v, s, f, n)
                for n in ("t", "worst/rotors", "omega_max", "worst/saturated")
            ]
            F.rotor_speed_plot(
                run.array(key[0]),
                run.array(key[1]),
                run.array(key[2]),
                ax=ax,
                saturated=run.array(key[3]),
                title=f"{display(run, v)}: worst run ({w})",
            )
            if n > 1:  # side by side: a long label would run into its neighbour's title
                ax.set_title(textwrap.fill(ax.get_title(), 46), fontsize=7.5)
        for ax in axes[len(flown) :]:
            ax.set_visible(False)
        for i, ax in enumerate(axes[: len(flown)]):
            if i + ncols < len(flown):  # a plot below says "time (s)"; room for its title
                ax.set_xlabel("")
        return fig

    return Figure(
        f"cmp-{slug(s)}-{slug(f)}-rotors",
        f"Rotor speeds of each variant's worst run, scenario {s} at {f} fidelity, "
        f"against their limits (dotted); red shading: a rotor command at or beyond "
        f"its limit.",
        draw,
        tuple(needs),
        "verification",
    )


def _comparison(run: SavedRun) -> list:
    out = [StageState("verification")]
    ver = run.stage("verification")
    if not ver:
        return out
    names = list(ver.get("metric_names") or [])
    meta = ver.get("metrics") or {}
    out.append(
        Para(
            "One row per scenario, fidelity and variant; each metric is the worst value "
            "over the scenario's runs (a run that did not reach the end counts as ∞), "
            "the best variant's in bold."
        )
    )
    out += _comparison_tables(run, names)
    if names:
        out.append(
            Table(
                ("metric", "unit", "meaning"),
                tuple(
                    (m, (meta.get(m) or {}).get("unit", ""), (meta.get(m) or {}).get("meaning", ""))
                    for m in names
                ),
                cls="metrics",
            )
        )
    model = run.stage("model")
    for (v, s, f), rec in flights(run).items():
        notes = list(rec.get("messages") or []) + list(rec.get("notes") or [])
        for msg in notes + flight_notes(rec, model):
            out.append(Note(f"{v} / {s} / {f}: {msg}"))
    for note in list(ver.get("notes") or []) + verification_notes(
        run.results.get("design") or {}, model
    ):
        out.append(Note(note))
    for s in scenarios(run):
        info = scenario_info(run, s)
        out.append(Heading(_named("Scenario", s, info["label"])))
        if info["setup"] or info["description"]:
            out.append(Para(info["setup"] or info["description"]))
        position = _uses(run, s, POSITION_METRICS)
        for f in fidelities(run):
            if not any((v, s, f) in flights(run) for v in variants(run)):
                out.append(Note(f"No variant flew scenario {s} at {f} fidelity.", "error"))
                continue
            out.append(_overlay(run, s, f, "tilt"))
            out.append(_overlay(run, s, f, "position" if position else "altitude"))
            if _spins(run):
                out.append(_overlay(run, s, f, "yaw_rate"))
            out.append(_rotor_figure(run, s, f))
    return out


# ------------------------------------------------------------------ Monte-Carlo


def _envelope_figure(run, v, s) -> Figure:
    fs = [f for f in fidelities(run) if (v, s, f) in flights(run)]
    position = _uses(run, s, POSITION_METRICS)
    rows = [
        ("tilt", "max(|φ|, |θ|) (deg)", "max_abs_roll_pitch", "#1f77b4"),
        ("position_error", "|p − p_ref| (m)", "max_position_error", "#ff7f0e")
        if position
        else ("altitude_error", "z − z_ref (m)", "max_altitude_error", "#ff7f0e"),
    ]
    if _spins(run):
        rows.append(("yaw_rate_error", "r − r̄ (rad/s)", "max_yaw_rate_error", "#2ca02c"))
    needs = tuple(
        flight_key(v, s, f, n) for f in fs for n in ["t"] + [f"env/{q}" for q, *_ in rows]
    )
    label = display(run, v)

    def draw():
        nc = max(len(fs), 1)
        fig, axes = F.new_axes(
            nc, nrows=len(rows), width=3.4 * nc, height=2.1 * len(rows), sharey="row", sharex=True
        )
        for i, (q, ylabel, metric, color) in enumerate(rows):
            for j, f in enumerate(fs):
                ax = axes[i * nc + j]
                quant = np.asarray(run.array(flight_key(v, s, f, f"env/{q}")), float)
                lims = _limits(run, metric, s, f, [v])
                if q == "tilt":
                    quant, lims = np.rad2deg(quant), _scaled(lims, np.rad2deg(1.0))
                else:  # a signed error has the limit both ways
                    lims = _scaled(lims, both=bool(np.nanmin(quant) < 0))
                F.envelope_plot(
                    run.array(flight_key(v, s, f, "t")),
                    quant,
                    ax=ax,
                    color=color,
                    limits=tuple(lims),
                    ylabel=ylabel if j == 0 else "",
                    title=f"{s} at {f}" if i == 0 else "",
                )
                if i < len(rows) - 1:
                    ax.set_xlabel("")
                if j > 0 and ax.get_legend() is not None:
                    ax.get_legend().remove()
        return fig

    return Figure(
        f"env-{slug(v)}-{slug(s)}",
        f"Variant {label}, scenario {s}: over all runs, the min–max band, the 5–95 % "
        f"band and the median of each quantity, one column per fidelity; dotted: the "
        f"requirement's limit.",
        draw,
        needs,
        "verification",
    )


def _montecarlo(run: SavedRun) -> list:
    out = [StageState("verification")]
    if not run.stage("verification"):
        return out
    for v in variants(run):
        out.append(Heading(_named("Variant", v, variant_info(run, v)["label"])))
        flown = [
            s for s in scenarios(run) if any((v, s, f) in flights(run) for f in fidelities(run))
        ]
        if not flown:
            out.append(Note(f"Variant {v} flew no scenario.", "error"))
        for s in flown:
            out.append(_envelope_figure(run, v, s))
    return out


# ------------------------------------------------------------------ provenance


def _provenance(run: SavedRun) -> list:
    prov = run.results.get("provenance", {}) or {}
    design = run.results.get("design", {}) or {}
    pk = ", ".join(f"{k} {x}" for k, x in (prov.get("packages") or {}).items())
    st = ", ".join(f"{k} {_seconds(x)}" for k, x in (prov.get("stage_seconds") or {}).items())
    wall = _volatile(
        f"{_seconds(prov.get('pipeline_seconds'))} s wall, "
        f"{_seconds(prov.get('pipeline_cpu_seconds'))} s CPU on "
        f"{prov.get('cpu_count', '?')} cores ({st}); stages only, the report is "
        f"rendered after"
    )
    git = prov.get("git")
    machine = prov.get("machine") or {}
    rows = (
        ("design", prov.get("design_name") or design.get("name", "")),
        ("design sha256", Markup("<code>{}</code>").format(prov.get("design_hash", ""))),
        ("seed", prov.get("seed", "")),
        (
            "workbench code (git)",
            Markup("<code>{}</code>").format(git.get("text", ""))
            if isinstance(git, dict)
            else "not recorded (a run made before the commit was recorded)",
        ),
        ("python", f"{prov.get('python', '')} on {prov.get('platform', '')}"),
        (
            "machine",
            f"{machine.get('cpu', '?')}, {machine.get('cores', '?')} logical cores, "
            f"{machine.get('arch', '')}"
            if machine
            else f"{prov.get('cpu_count', '?')} cores (CPU model not recorded)",
        ),
        ("packages", pk),
        ("pipeline wall time", wall),
        ("created", _volatile(str(prov.get("created", "")))),
    )
    out = [Table(("", ""), tuple((Cell(k, header=True), x) for k, x in rows), cls="provenance")]
    out += _stage_times(run, prov)
    if run.design_toml:
        out += [Para("Resolved design:"), Pre(run.design_toml)]
    return out


def _stage_times(run: SavedRun, prov: dict) -> list:
    """Wall and CPU seconds of each stage, as the runner measured them."""
    wall = prov.get("stage_seconds") or {}
    cpu = prov.get("stage_cpu_seconds") or {}
    if not wall:
        return []
    stages = run.results.get("stages", {}) or {}
    order = [n for n in run.results.get("stage_order", []) if n in wall]
    order += [n for n in wall if n not in order]  # in the order they ran
    rows = tuple(
        (
            name,
            (stages.get(name) or {}).get("status", ""),
            _volatile(_seconds(wall[name])),
            _volatile(_seconds(cpu[name])) if name in cpu else "not recorded",
        )
        for name in order
    )
    return [
        Para(
            "Time per stage (CPU: this process and its finished worker processes; a CPU time "
            "above the wall time means several cores were busy):"
        ),
        Table(
            ("stage", "status", "wall (s)", "CPU (s)"),
            rows,
            cls="stage-times",
            numeric=(False, False, True, True),
        ),
    ]


# ------------------------------------------------------------------ all


def _variant_heading(run: SavedRun, v: str) -> str:
    info = variant_info(run, v)
    return f"Controller {v} ({info['kind']})" + (f": {info['label']}" if info["label"] != v else "")


def build_sections(run: SavedRun) -> list[Section]:
    """Every section of the report of ``run``, in order."""
    builders = {
        "summary": _summary,
        "design": _design,
        "vehicle": _vehicle,
        "trim": _trim,
        "comparison": _comparison,
        "montecarlo": _montecarlo,
        "provenance": _provenance,
    }
    out = []
    for sid, heading in SECTIONS:
        if sid == "comparison":
            for v in variants(run):
                blocks = (
                    rationale_para(run, "controllers", v)
                    + diagram_figure(run, v)
                    + variant_blocks(run, v)
                )
                out.append(Section(variant_section_id(v), _variant_heading(run, v), blocks))
        if sid == "provenance":  # a design's [campaign], before the provenance
            out += campaign_sections(run)
        out.append(Section(sid, heading, builders[sid](run)))
    return out
