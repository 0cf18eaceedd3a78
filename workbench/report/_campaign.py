"""The report's campaign section: failure probabilities, histograms, sensitivity, worst flights.

Built from the run folder's ``campaign`` stage (results.json) and its per-flight arrays
(``campaign/<variant>/<fidelity>/metric/<i>``, ``campaign/param/<name>``); nothing when
the design has no ``[campaign]``.
"""

from __future__ import annotations

import numpy as np

from ..runs import SavedRun
from . import _figures as F
from ._blocks import Figure, Heading, Note, Para, Section, StageState, Table, fmt, slug

__all__ = ["campaign_sections"]


def _interval(r: dict, key: str) -> str:
    lo, hi = r[key]
    return f"[{fmt(lo, 3)}, {fmt(hi, 3)}]"


def _label(r: dict) -> str:
    return f"{r['metric']} after {r['after']:g} s" if r.get("after") else r["metric"]


def _table(s: dict) -> Table:
    rows = []
    for r in s["requirements"]:
        rows.append(
            (
                _label(r),
                f"{fmt(r['max'])} {r['unit']}".strip(),
                f"{r['failed']} / {r['n']}",
                fmt(r["fraction"], 3),
                _interval(r, "wilson"),
                _interval(r, "clopper_pearson"),
                f"{fmt(r['worst']['value'])} (every flight)"
                if r["worst"]["flight"] is None
                else f"{fmt(r['worst']['value'])} (flight {r['worst']['flight']})",
            )
        )
    o = s["overall"]
    rows.append(
        (
            "any requirement",
            "",
            f"{o['failed']} / {o['n']}",
            fmt(o["fraction"], 3),
            _interval(o, "wilson"),
            _interval(o, "clopper_pearson"),
            "",
        )
    )
    return Table(
        (
            "requirement",
            "limit",
            "failed",
            "fraction",
            "Wilson 95 %",
            "Clopper–Pearson 95 %",
            "worst flight",
        ),
        tuple(rows),
        cls="campaign",
        marked=(len(rows) - 1,),
    )


def _histograms(run: SavedRun, s: dict, pre: str) -> Figure:
    reqs = s["requirements"]
    needs = tuple(f"{pre}/metric/{i}" for i in range(len(reqs)))

    def draw():
        n = len(reqs)
        fig, axes = F.new_axes(min(n, 3), nrows=-(-n // 3), width=9.6, height=2.6 * -(-n // 3))
        for i, (ax, r) in enumerate(zip(axes, reqs)):
            v = np.asarray(run.array(f"{pre}/metric/{i}"), float)
            finite = v[np.isfinite(v)]
            if finite.size:
                ax.hist(finite, bins=40, color="#1f77b4", alpha=0.8)
            ax.axvline(r["max"], color="#d62728", ls=":", lw=1.5, label="limit")
            ax.set_title(_label(r), fontsize=8)
            ax.set_xlabel(r["unit"], fontsize=8)
            if v.size > finite.size:
                ax.text(
                    0.98,
                    0.9,
                    f"{v.size - finite.size} not finite",
                    transform=ax.transAxes,
                    ha="right",
                    fontsize=7,
                )
        for ax in axes[n:]:
            ax.set_visible(False)
        return fig

    return Figure(
        f"campaign-{slug(s['variant'])}-{slug(s['fidelity'])}-hist",
        f"Variant {s['variant']} at {s['fidelity']} fidelity: each requirement's metric over "
        f"the campaign's {s['overall']['n']} flights; dotted: its limit (a flight to the right "
        f"fails it; a flight that did not finish counts as not finite).",
        draw,
        needs,
        "campaign",
    )


def _sensitivity(run: SavedRun, s: dict, pre: str, params: list) -> Figure:
    reqs = s["requirements"]
    needs = tuple(f"{pre}/metric/{i}" for i in range(len(reqs))) + tuple(
        f"campaign/param/{p}" for p in params
    )

    def draw():
        nr, nc = len(reqs), len(params)
        fig, axes = F.new_axes(
            nc, nrows=nr, width=max(2.4 * nc, 4.8), height=1.9 * nr + 0.6, sharey="row"
        )
        for i, r in enumerate(reqs):
            v = np.asarray(run.array(f"{pre}/metric/{i}"), float)
            bad = ~(v <= r["max"])
            shown = np.where(np.isfinite(v), v, np.nan)
            for j, p in enumerate(params):
                ax = axes[i * nc + j]
                x = np.asarray(run.array(f"campaign/param/{p}"), float)
                ax.plot(x[~bad], shown[~bad], ".", ms=1.5, color="#1f77b4", rasterized=True)
                ax.plot(x[bad], shown[bad], ".", ms=2.0, color="#d62728", rasterized=True)
                ax.axhline(r["max"], color="#d62728", ls=":", lw=1)
                if i == nr - 1:
                    ax.set_xlabel(p, fontsize=8)
                if j == 0:
                    ax.set_ylabel(r["metric"], fontsize=7)
        return fig

    return Figure(
        f"campaign-{slug(s['variant'])}-{slug(s['fidelity'])}-sensitivity",
        f"Variant {s['variant']} at {s['fidelity']} fidelity: each requirement's metric "
        f"(rows) against each sampled parameter (columns), one dot per flight; red: the "
        f"flights that fail it; dotted: the limit.",
        draw,
        needs,
        "campaign",
    )


def _worst(run: SavedRun, s: dict, pre: str) -> Figure | None:
    keys = [i for i in range(len(s["requirements"])) if f"{pre}/worst/{i}/t" in run.arrays]
    if not keys:
        return None

    # a spinning vehicle does not hold its position (the rotor-failure loops hold attitude,
    # yaw rate and altitude): its altitude error instead
    spins = (run.stage("model") or {}).get("kind") == "rotor_failure"

    def draw():
        fig, axes = F.new_axes(2, width=9.6, height=2.8)
        for i in keys:
            r = s["requirements"][i]
            t = np.asarray(run.array(f"{pre}/worst/{i}/t"), float)
            e = np.asarray(run.array(f"{pre}/worst/{i}/euler"), float)
            p = np.asarray(run.array(f"{pre}/worst/{i}/position"), float)
            pr = np.asarray(run.array(f"{pre}/worst/{i}/ref_position"), float)
            lab = f"flight {r['worst']['flight']} ({r['metric']})"
            axes[0].plot(t, np.rad2deg(np.max(np.abs(e[:, :2]), axis=1)), lw=0.9, label=lab)
            err = np.abs(p[:, 2] - pr[:, 2]) if spins else np.linalg.norm(p - pr, axis=1)
            axes[1].plot(t, err, lw=0.9, label=lab)
        axes[0].set_ylabel("max(|φ|, |θ|) (deg)", fontsize=8)
        axes[1].set_ylabel("|z − z_ref| (m)" if spins else "|p − p_ref| (m)", fontsize=8)
        for ax in axes:
            ax.set_xlabel("t (s)", fontsize=8)
        axes[0].legend(fontsize=6)
        return fig

    return Figure(
        f"campaign-{slug(s['variant'])}-{slug(s['fidelity'])}-worst",
        f"Variant {s['variant']} at {s['fidelity']} fidelity: the worst flight of each "
        f"requirement, flown again alone with its own seed and draw.",
        draw,
        tuple(f"{pre}/worst/{i}/t" for i in keys),
        "campaign",
    )


def campaign_sections(run: SavedRun) -> list[Section]:
    """The campaign section of ``run`` (a one-element list), or none without a campaign.

    Parameters
    ----------
    run : SavedRun
        A run folder read back by :func:`workbench.runs.load_run`.

    Returns
    -------
    list of Section
        ``[Section("campaign", ...)]`` when the design has a ``[campaign]``, else ``[]``.
    """
    design = run.results.get("design") or {}
    if "campaign" not in design and "campaign" not in (run.results.get("stages") or {}):
        return []
    blocks: list = [StageState("campaign")]
    c = run.stage("campaign")
    if not c:
        return [Section("campaign", "Campaign", blocks)]
    params = list(c.get("parameters") or {})
    prow = tuple(
        (
            k,
            d.get("unit", ""),
            d.get("meaning", ""),
            ", ".join(
                f"{key} = {d[key]}"
                for key in ("distribution", "low", "high", "mean", "std", "values", "weights")
                if key in d and d[key] not in ((), [])
            ),
        )
        for k, d in (c.get("parameters") or {}).items()
    )
    blocks.append(
        Para(
            f"{c['flights']} flights of scenario {c['scenario']} per variant and fidelity, in "
            f"{c['chunks']} chunks of at most {c['chunk']} (executor: {c['executor']}"
            + (
                f"; {c['resumed']} chunks read back from an interrupted run"
                if c.get("resumed")
                else ""
            )
            + (
                f"; {c['resubmitted']} chunks submitted again after their worker died"
                if c.get("resubmitted")
                else ""
            )
            + "). Each flight draws its own parameters and initial state; the controllers are "
            "the nominal design's. A flight fails a requirement when its metric exceeds the "
            "limit; the intervals are the Wilson and the exact (Clopper–Pearson) 95 % "
            "confidence intervals of the failure probability."
        )
    )
    if prow:
        blocks.append(Table(("parameter", "unit", "meaning", "distribution"), prow, cls="params"))
    else:
        blocks.append(
            Note(
                "No parameter is sampled: the flights differ by their initial states, noise and turbulence only."
            )
        )
    for s in c.get("summaries") or []:
        pre = f"campaign/{s['variant']}/{s['fidelity']}"
        blocks.append(Heading(f"Variant {s['variant']} at {s['fidelity']} fidelity"))
        blocks.append(_table(s))
        worst = [
            f"{_label(r)}: flight {r['worst']['flight']} with "
            + ", ".join(f"{k} = {fmt(v, 4)}" for k, v in r["worst"]["parameters"].items())
            for r in s["requirements"]
            if r["worst"]["parameters"]
        ]
        if worst:
            blocks.append(Para("Worst-case parameters found: " + "; ".join(worst) + "."))
        if s["requirements"]:
            blocks.append(_histograms(run, s, pre))
            if params:
                blocks.append(_sensitivity(run, s, pre, params))
            w = _worst(run, s, pre)
            if w is not None:
                blocks.append(w)
    return [Section("campaign", "Campaign", blocks)]
