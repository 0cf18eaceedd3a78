"""HTML reports from a saved run folder (Jinja2, inline SVG, no external resources)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import MissingDependency, SpecError
from ..pipeline._runfolder import SavedRun, load_run
from . import _figures as F

__all__ = ["SECTIONS", "render_html", "build_figures", "write_reports", "check_formats",
           "write_pdf"]

#: (id, heading) of every report section, in order.
SECTIONS = (
    ("summary", "Summary"),
    ("vehicle", "Vehicle parameters"),
    ("trim", "Trim and feasibility"),
    ("plant", "Plant poles and zeros"),
    ("loopshape", "Loop shapes"),
    ("synthesis", "Synthesis: γ and margins"),
    ("reduction", "Order reduction"),
    ("controller", "Full and reduced controller"),
    ("certificates", "Certificates"),
    ("simulation", "Simulation histories"),
    ("montecarlo", "Monte-Carlo envelopes"),
    ("provenance", "Provenance"),
)

#: figure id -> section id, every figure a complete run shows.
FIGURES = {
    "pzmap": "plant",
    "sigma": "loopshape",
    "hsv": "reduction",
    "controller_sigma": "controller",
    "controller_step": "controller",
    "history_attitude": "simulation",
    "history_yaw_rate": "simulation",
    "history_rotors": "simulation",
    "envelope_attitude": "montecarlo",
    "envelope_yaw_rate": "montecarlo",
}


def _fmt(v, digits: int = 4) -> str:
    """Numbers for people: 4 significant digits, strings as they are."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str) and v in ("inf", "-inf", "nan"):
        return {"inf": "∞", "-inf": "−∞", "nan": "—"}[v]
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if v == 0:
            return "0"
        if 1e-3 <= abs(v) < 1e5:
            return f"{v:.{digits}g}"
        return f"{v:.{digits - 1}e}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x, digits) for x in v) + "]"
    return str(v)


def _complex_list(a) -> list[str]:
    out = []
    for z in np.asarray(a, complex).ravel():
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
            out.append(_fmt(float(z.real)))
        else:
            sign = "+" if z.imag >= 0 else "−"
            out.append(f"{_fmt(float(z.real))} {sign} {_fmt(abs(float(z.imag)))}j")
    return out


def _fidelities(run: SavedRun) -> list[str]:
    v = run.stage("verification") or {}
    return list(v.get("fidelities", {}))


def build_figures(run: SavedRun) -> dict[str, str]:
    """SVG text of every figure the run's data allows, keyed by figure id."""
    figs: dict[str, str] = {}

    def done(key, fig):
        figs[key] = F.to_svg(fig)

    m = run.stage_arrays("model")
    if "poles" in m:
        fig, (ax,) = F.new_axes(width=5.0, height=3.2)
        F.pzmap_plot(m["poles"], m.get("zeros", np.zeros(0)), ax=ax,
                     title="design-plant poles and zeros")
        done("pzmap", fig)
    s = run.stage_arrays("synthesis")
    if "omega" in s:
        curves = {}
        for key, label in (("sv_plant", "plant G"), ("sv_shaped", "shaped plant G W1"),
                           ("sv_target", "target G_d"), ("sv_loop", "achieved loop G K")):
            if key in s:
                curves[label] = s[key]
        fig, (ax,) = F.new_axes(width=6.4, height=3.4)
        F.sigma_plot(s["omega"], curves, ax=ax, title="scaled design plant, singular values")
        done("sigma", fig)
    r = run.stage_arrays("reduction")
    red = run.stage("reduction") or {}
    if "hsv" in r:
        fig, (ax,) = F.new_axes(width=5.0, height=3.0)
        F.hsv_plot(r["hsv"], red.get("order"), ax=ax)
        done("hsv", fig)
    if "omega" in r and "sv_full" in r:
        fig, (ax,) = F.new_axes(width=6.4, height=3.2)
        F.sigma_plot(r["omega"], {f"full K ({red.get('full_order', '?')} states)": r["sv_full"],
                                  f"reduced K ({red.get('order', '?')} states)": r["sv_reduced"]},
                     ax=ax, title="controller singular values")
        done("controller_sigma", fig)
    if "t_step" in r and "step_full" in r:
        fig, (ax,) = F.new_axes(width=6.4, height=3.2)
        F.step_plot(r["t_step"], {"full": r["step_full"], "reduced": r["step_reduced"]}, ax=ax,
                    title="closed-loop step responses (design plant), diagonal channels",
                    ylabel="output (scaled)")
        done("controller_step", fig)

    fids = _fidelities(run)
    v = run.stage_arrays("verification")
    if fids and all(f"{f}/t" in v for f in fids):
        n = len(fids)
        fig, axes = F.new_axes(n, width=3.4 * n, height=2.8, sharey=True)
        for ax, f in zip(axes, fids):
            F.history_plot(v[f"{f}/t"], {"roll φ": np.rad2deg(v[f"{f}/worst_roll"]),
                                         "pitch θ": np.rad2deg(v[f"{f}/worst_pitch"])}, ax=ax,
                           title=f"{f}: worst run", ylabel="angle (deg)")
        done("history_attitude", fig)
        fig, axes = F.new_axes(n, width=3.4 * n, height=2.8, sharey=True)
        for ax, f in zip(axes, fids):
            F.history_plot(v[f"{f}/t"], {"yaw rate r": v[f"{f}/worst_r"]}, ax=ax,
                           limits=(float(v[f"{f}/r_trim"]),) if f"{f}/r_trim" in v else None,
                           title=f"{f}: worst run (dotted: r̄)", ylabel="yaw rate (rad/s)")
        done("history_yaw_rate", fig)
        fig, axes = F.new_axes(n, width=3.4 * n, height=2.8, sharey=True)
        for ax, f in zip(axes, fids):
            F.rotor_speed_plot(v[f"{f}/t"], v[f"{f}/worst_rotors"], v.get(f"{f}/omega_max"),
                               ax=ax, saturated=v.get(f"{f}/worst_saturated"),
                               title=f"{f}: rotor speeds, worst run")
        done("history_rotors", fig)
        fig, axes = F.new_axes(n, width=3.4 * n, height=2.8, sharey=True)
        for ax, f in zip(axes, fids):
            F.envelope_plot(v[f"{f}/t"], np.rad2deg(v[f"{f}/env_tilt"]), ax=ax,
                            title=f"{f}: max(|φ|, |θ|) over runs", ylabel="angle (deg)")
        done("envelope_attitude", fig)
        fig, axes = F.new_axes(n, width=3.4 * n, height=2.8, sharey=True)
        for ax, f in zip(axes, fids):
            F.envelope_plot(v[f"{f}/t"], v[f"{f}/env_r_error"], ax=ax,
                            title=f"{f}: r − r̄ over runs", ylabel="rad/s", color="#2ca02c")
        done("envelope_yaw_rate", fig)
    return figs


def _env():
    try:
        import jinja2
    except ImportError as exc:  # jinja2 is a core dependency; say so plainly if it is gone
        raise MissingDependency("jinja2", "HTML reports") from exc
    env = jinja2.Environment(loader=jinja2.PackageLoader("workbench.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["fmt"] = _fmt
    return env


def _context(run: SavedRun, figs: dict[str, str]) -> dict:
    res = run.results
    design = res.get("design", {})
    stages = res.get("stages", {})
    order = res.get("stage_order", list(stages))

    def stage_status(name):
        rec = stages.get(name)
        if rec is None:
            return "not run", "this stage is not part of the run"
        if rec.get("status") == "ok":
            return "ok", ""
        return rec.get("status", "?"), (rec.get("error") or {}).get("message", "")

    status = {n: stage_status(n) for n in ("vehicle", "model", "synthesis", "reduction",
                                           "certificates", "verification")}
    title = (design.get("report", {}).get("title") or design.get("description")
             or design.get("name", "workbench run"))
    return {
        "title": title,
        "design": design,
        "design_toml": run.design_toml,
        "results": res,
        "exit_code": res.get("exit_code"),
        "summary": res.get("summary", ""),
        "checks": res.get("checks", []),
        "stage_rows": [(n, stages[n].get("title", n), stages[n].get("status"),
                        stages[n].get("seconds", 0.0),
                        (stages[n].get("error") or {}).get("message", "")) for n in order],
        "status": status,
        "vehicle": run.stage("vehicle"),
        "model": run.stage("model"),
        "synthesis": run.stage("synthesis"),
        "reduction": run.stage("reduction"),
        "certificates": run.stage("certificates"),
        "verification": run.stage("verification"),
        "poles": _complex_list(run.arrays["model/poles"]) if "model/poles" in run.arrays else [],
        "zeros": _complex_list(run.arrays["model/zeros"]) if "model/zeros" in run.arrays else [],
        "figs": figs,
        "prov": res.get("provenance", {}),
        "sections": SECTIONS,
    }


def render_html(run: SavedRun | str | Path, figures: dict[str, str] | None = None) -> str:
    """The self-contained HTML report of a run folder.

    Parameters
    ----------
    run : SavedRun or path
        The run folder (or it read back with :func:`workbench.pipeline.load_run`).
    figures : dict, optional
        Figure SVGs from :func:`build_figures` (built when omitted).

    Returns
    -------
    str
        The HTML; depends only on the folder's contents.
    """
    if not isinstance(run, SavedRun):
        run = load_run(run)
    figs = build_figures(run) if figures is None else figures
    return _env().get_template("report.html.j2").render(**_context(run, figs))


def check_formats(formats) -> None:
    """Raise before a run if a format is unknown or its optional dependency is missing.

    Raises
    ------
    SpecError
        An unknown format (exit code 2).
    MissingDependency
        ``"pdf"`` without WeasyPrint (exit code 4).
    """
    for f in formats:
        if f not in ("html", "pdf"):
            raise SpecError("--format", f"got {f!r}; expected 'html', 'pdf' or 'both'")
    if "pdf" in formats:
        try:
            import weasyprint  # noqa: F401
        except ImportError as exc:
            raise MissingDependency("weasyprint", "PDF reports", extra="pdf") from exc
        except OSError as exc:  # its system libraries (pango) are missing
            raise MissingDependency("weasyprint", f"PDF reports ({exc})", extra="pdf") from exc


def write_pdf(html: str, path: str | Path, base: str | Path | None = None) -> Path:
    """Render ``html`` to a PDF with WeasyPrint (fonts from the system, no network)."""
    check_formats(("pdf",))
    import logging

    import weasyprint

    logging.getLogger("weasyprint").setLevel(logging.ERROR)
    logging.getLogger("fontTools").setLevel(logging.ERROR)

    def no_fetch(url, *args, **kwargs):  # a report has no external resources; refuse any
        raise ValueError(f"report tried to fetch {url!r}")

    path = Path(path)
    weasyprint.HTML(string=html, base_url=str(base) if base else None,
                    url_fetcher=no_fetch).write_pdf(path)
    return path


def write_reports(run_dir: str | Path, formats=("html",)) -> list[Path]:
    """Write ``figures/*.svg``, ``report.html`` and (if asked) ``report.pdf`` into a run folder.

    Returns
    -------
    list of Path
        The report files written (html first).
    """
    check_formats(formats)
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    figs = build_figures(run)
    fdir = run_dir / "figures"
    fdir.mkdir(exist_ok=True)
    for name, svg in figs.items():
        (fdir / f"{name}.svg").write_text(svg, encoding="utf-8")
    html = render_html(run, figs)
    out = []
    if "html" in formats or "pdf" in formats:
        p = run_dir / "report.html"
        p.write_text(html, encoding="utf-8")
        out.append(p)
    if "pdf" in formats:
        out.append(write_pdf(html, run_dir / "report.pdf", base=run_dir))
    return out

