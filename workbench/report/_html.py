"""HTML and PDF reports from a saved run folder (Jinja2, inline SVG, no external resources)."""

from __future__ import annotations

import gc
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from markupsafe import Markup, escape

from ..errors import MissingDependency, SpecError
from ..parallel import env_threads, forked_map
from ..runs import ARRAYS, SavedRun, load_run
from . import _figures as F
from ._blocks import Cell, Figure, Note, Section, StageState, Table, fmt, stage_error
from ._sections import SECTIONS, build_sections

__all__ = [
    "SECTIONS",
    "report_sections",
    "report_figures",
    "render_html",
    "build_figures",
    "write_reports",
    "check_formats",
    "write_pdf",
    "missing_array_text",
]


def _as_run(run) -> SavedRun:
    return run if isinstance(run, SavedRun) else load_run(run)


def report_sections(run: SavedRun | str | Path) -> list[tuple[str, str]]:
    """(id, heading) of every section the report of ``run`` has, in order.

    Parameters
    ----------
    run : SavedRun or str or Path
        A loaded run, or the run folder to load.

    Returns
    -------
    list of (str, str)
        ``(section id, heading)`` in report order.

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> [key for key, title in report.report_sections(res.run_dir)][:4]
    ['summary', 'design', 'vehicle', 'trim']
    """
    return [(s.id, s.heading) for s in build_sections(_as_run(run))]


def _figure_blocks(sections: list[Section]):
    for sec in sections:
        for b in sec.blocks:
            if isinstance(b, Figure):
                yield sec, b


def report_figures(run: SavedRun | str | Path) -> dict[str, Figure]:
    """Every figure the report of ``run`` asks for: id -> :class:`Figure` (``draw()`` makes it).

    Includes figures whose arrays are missing (the report shows a note for those).

    Parameters
    ----------
    run : SavedRun or str or Path
        A loaded run, or the run folder to load.

    Returns
    -------
    dict of str -> Figure
        Figure id -> the figure block, in report order; nothing is drawn.

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> "pzmap" in report.report_figures(res.run_dir)
    True
    """
    return {b.id: b for _, b in _figure_blocks(build_sections(_as_run(run)))}


def _drawable(run: SavedRun, fig: Figure) -> bool:
    if fig.stage and stage_error(run, fig.stage):
        return False
    return all(k in run.arrays for k in fig.needs)


@contextmanager
def _collect_new_objects_only():
    """Garbage collection looks at the objects made inside the block only (``gc.freeze``).

    Drawing makes many matplotlib objects, so the collector runs often; each full collection
    would also walk every object of the process (the stages' results, the loaded libraries),
    ≈ 0.1 s a time. The objects there before are frozen (not collected, not freed) until the
    block ends; a caller's own freeze is left alone.
    """
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _draw_all(run: SavedRun, sections: list[Section]) -> tuple[dict, dict]:
    with _collect_new_objects_only():
        return _draw_each(run, sections)


def _draw_each(run: SavedRun, sections: list[Section]) -> tuple[dict, dict]:
    blocks = [b for _, b in _figure_blocks(sections) if _drawable(run, b)]
    drawn = forked_map(lambda b: _draw_one(run, b), blocks, figure_processes(len(blocks)))
    svgs, problems = {}, {}
    for b, (ok, text) in zip(blocks, drawn):
        (svgs if ok else problems)[b.id] = text
    return svgs, problems


def _draw_one(run: SavedRun, b: Figure) -> tuple[bool, str]:
    """(True, SVG text) of figure ``b``, or (False, why it could not be drawn)."""
    try:
        return True, F.to_svg(b.draw())
    except SpecError as exc:  # an array the figure reads but did not declare
        return False, _relative(run, exc.msg)
    except Exception as exc:  # a malformed array: say so in the report, keep the rest
        return False, f"{type(exc).__name__}: {exc}"


def figure_processes(figures: int) -> int:
    """Processes the report's figures are drawn in: ``$WORKBENCH_REPORT_PROCESSES``.

    Default ``auto``: one per core this process may use, at most one per
    ``_FIGURES_PER_PROCESS`` figures; ``1`` draws them all here. The others are forked copies
    of this process (:func:`workbench.parallel.forked_map`: no imports, a failed one's
    figures drawn here), so the SVG text is the same bytes either way.
    """
    return env_threads("WORKBENCH_REPORT_PROCESSES", max(1, figures // _FIGURES_PER_PROCESS))


_FIGURES_PER_PROCESS = 4  # below that a fork (≈ 10 ms plus a copied page table) is not worth it


def build_figures(run: SavedRun | str | Path) -> dict[str, str]:
    """SVG text of every figure the run's data allows, keyed by figure id.

    Parameters
    ----------
    run : SavedRun or str or Path
        A loaded run, or the run folder to load.

    Returns
    -------
    dict of str -> str
        Figure id -> SVG text, for the figures that could be drawn (a figure whose
        arrays are missing is left out).

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> svg = report.build_figures(res.run_dir)["pzmap"]
    >>> svg.lstrip().startswith("<svg")
    True
    """
    run = _as_run(run)
    return _draw_all(run, build_sections(run))[0]


def _relative(run: SavedRun, text: str) -> str:
    """An error text without the run folder's absolute path (a report does not depend on it)."""
    return text.replace(str(run.path / ARRAYS), ARRAYS).replace(str(run.path), ".")


def missing_array_text(run: SavedRun, key: str) -> str:
    """:meth:`SavedRun.array`'s error for ``key``, with the folder's path made relative."""
    try:
        run.array(key)
    except SpecError as exc:
        return _relative(run, exc.msg)
    return ""


@dataclass(frozen=True)
class _FigureView:
    id: str
    caption: str
    svg: str | None
    note: str = ""


def _resolve(run: SavedRun, sections: list[Section], figs: dict, problems: dict) -> list:
    """Sections ready for the template: stage states become errors, figures their SVG or note."""
    out = []
    for sec in sections:
        shown = {
            b.stage for b in sec.blocks if isinstance(b, StageState) and stage_error(run, b.stage)
        }
        blocks, said = [], set()
        for b in sec.blocks:
            if isinstance(b, StageState):
                msg = stage_error(run, b.stage)
                if msg and b.stage not in said:  # once per section
                    blocks.append(Note(msg, "error"))
                    said.add(b.stage)
            elif isinstance(b, Figure):
                view = _figure_view(run, b, figs, problems, shown)
                if view is not None:
                    blocks.append(view)
            elif isinstance(b, Table):
                blocks.append(_without_empty_columns(b))
            else:
                blocks.append(b)
        out.append(Section(sec.id, sec.heading, blocks))
    return out


def _empty(v) -> bool:
    if isinstance(v, Cell):
        return v.colspan == 1 and _empty(v.value)
    if isinstance(v, float):
        return v != v  # NaN
    return v is None or (isinstance(v, str) and v in ("", "—"))


def _without_empty_columns(t: Table) -> Table:
    """``t`` without the columns in which no row has a value (e.g. a ν-gap not computed)."""
    n = len(t.columns)
    full = [r for r in t.rows if len(r) == n]
    if not full or n < 2 or not any(str(c) for c in t.columns):
        return t
    keep = [j for j in range(n) if not all(_empty(r[j]) for r in full)]
    if len(keep) == n or not keep:
        return t
    return replace(
        t,
        columns=tuple(t.columns[j] for j in keep),
        rows=tuple(tuple(r[j] for j in keep) if len(r) == n else r for r in t.rows),
        numeric=tuple(t.numeric[j] for j in keep if j < len(t.numeric)),
    )


def _figure_view(run, b: Figure, figs, problems, shown) -> _FigureView | None:
    if b.id in figs:
        return _FigureView(b.id, b.caption, figs[b.id])
    err = stage_error(run, b.stage) if b.stage else None
    if err:
        if b.stage in shown:
            return None  # the section already shows the stage's error in its place
        return _FigureView(b.id, b.caption, None, f"Figure {b.id} not drawn. {err}")
    missing = [k for k in b.needs if k not in run.arrays]
    if missing:
        more = (
            f" (and {len(missing) - 1} more missing arrays: "
            + ", ".join(repr(k) for k in missing[1:4])
            + (", …" if len(missing) > 4 else "")
            + ")"
            if len(missing) > 1
            else ""
        )
        return _FigureView(
            b.id,
            b.caption,
            None,
            f"Figure {b.id} not drawn: {missing_array_text(run, missing[0])}{more}.",
        )
    if b.id in problems:
        return _FigureView(
            b.id, b.caption, None, f"Figure {b.id} could not be drawn: {problems[b.id]}"
        )
    return _FigureView(
        b.id, b.caption, None, f"Figure {b.id} was not among the figures given to the report."
    )


#: What a unit column shows for a dimensionless quantity: nothing (not "-" as if a value).
NO_UNIT = ("-", "1")


def _cell(value, numeric: bool = False, column="") -> Markup:
    """One ``<td>`` (or ``<th>``) of a table block (in column ``column``)."""
    if str(column) == "unit" and isinstance(value, str) and value.strip() in NO_UNIT:
        value = ""
    cls, span, tag = [], 1, "td"
    if isinstance(value, Cell):
        cls += value.cls.split()
        span, tag = value.colspan, "th" if value.header else "td"
        value = value.value
        numeric = numeric and not cls
    if isinstance(value, Markup):
        body = value
    else:
        body = escape(value if isinstance(value, str) else fmt(value))
        if isinstance(value, (list, tuple, dict, np.ndarray)):
            cls.append("vec")  # may wrap
        elif numeric and not isinstance(value, str):
            cls.append("num")
    attrs = ""
    if cls:
        attrs += Markup(' class="{}"').format(" ".join(dict.fromkeys(cls)))
    if span > 1:
        attrs += Markup(' colspan="{}"').format(span)
    return Markup("<{}{}>{}</{}>").format(Markup(tag), attrs, body, Markup(tag))


def _btype(block) -> str:
    return type(block).__name__.lstrip("_")


def _env():
    try:
        import jinja2
    except ImportError as exc:  # jinja2 is a core dependency; say so plainly if it is gone
        raise MissingDependency("jinja2", "HTML reports") from exc
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("workbench.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters["fmt"] = fmt
    env.filters["cell"] = _cell
    env.filters["btype"] = _btype
    return env


def _render(run: SavedRun, sections: list[Section], figs: dict, problems: dict) -> str:
    res = run.results
    design = res.get("design", {}) or {}
    prov = res.get("provenance", {}) or {}
    title = (
        (design.get("report") or {}).get("title")
        or design.get("description")
        or design.get("name")
        or "workbench run"
    )
    return (
        _env()
        .get_template("report.html.j2")
        .render(
            title=title, design=design, prov=prov, sections=_resolve(run, sections, figs, problems)
        )
    )


def render_html(run: SavedRun | str | Path, figures: dict[str, str] | None = None) -> str:
    """The self-contained HTML report of a run folder.

    Parameters
    ----------
    run : SavedRun or path
        The run folder (or it read back with :func:`workbench.runs.load_run`).
    figures : dict, optional
        Figure SVGs from :func:`build_figures` (built when omitted).

    Returns
    -------
    str
        The HTML; depends only on the folder's contents.

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> html = report.render_html(res.run_dir)
    >>> html.lstrip().lower().startswith("<!doctype html>"), "2529" in html
    (True, True)
    """
    run = _as_run(run)
    sections = build_sections(run)
    if figures is None:
        figs, problems = _draw_all(run, sections)
    else:
        figs, problems = figures, {}
    return _render(run, sections, figs, problems)


def check_formats(formats) -> None:
    """Raise before a run if a format is unknown or its optional dependency is missing.

    Parameters
    ----------
    formats : iterable of str
        Requested report formats; each must be ``"html"`` or ``"pdf"``.

    Raises
    ------
    SpecError
        An unknown format (exit code 2).
    MissingDependency
        ``"pdf"`` without WeasyPrint (exit code 4).

    Examples
    --------
    >>> from workbench.errors import SpecError
    >>> from workbench.report import check_formats
    >>> check_formats(["html"])
    >>> try:
    ...     check_formats(["docx"])
    ... except SpecError as err:
    ...     print("refused")
    refused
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
    """Render ``html`` to a PDF with WeasyPrint (fonts from the system, no network).

    Parameters
    ----------
    html : str
        The HTML text; any fetch of an external resource raises.
    path : str or Path
        The PDF file to write.
    base : str or Path, optional
        Base URL for relative links (the run folder).

    Returns
    -------
    Path
        ``path``, written.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from workbench.report import write_pdf
    >>> path = write_pdf("<html><body><p>hover</p></body></html>", Path(tempfile.mkdtemp()) / "x.pdf")
    >>> path.read_bytes()[:5]
    b'%PDF-'
    """
    path = Path(path)
    _pdf_document(html, base).write_pdf(path)
    return path


def _pdf_document(html: str, base: str | Path | None = None):
    """The laid-out pages of ``html`` (a WeasyPrint ``Document``), as :func:`write_pdf` writes them."""
    check_formats(("pdf",))
    import logging

    import weasyprint

    logging.getLogger("weasyprint").setLevel(logging.ERROR)
    logging.getLogger("fontTools").setLevel(logging.ERROR)

    def no_fetch(url, *args, **kwargs):  # a report has no external resources; refuse any
        raise ValueError(f"report tried to fetch {url!r}")

    return weasyprint.HTML(
        string=html, base_url=str(base) if base else None, url_fetcher=no_fetch
    ).render()


def write_reports(run_dir: str | Path, formats=("html",)) -> list[Path]:
    """Write ``figures/*.svg``, ``report.html`` and (if asked) ``report.pdf`` into a run folder.

    Figures of an earlier rendering that this one does not draw are removed.

    Parameters
    ----------
    run_dir : str or Path
        The run folder (as written by :func:`workbench.pipeline.run`).
    formats : sequence of {"html", "pdf"}, optional
        Reports to write; ``"pdf"`` writes ``report.html`` too.

    Returns
    -------
    list of Path
        The report files written (html first).

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> [p.name for p in report.write_reports(res.run_dir, ("html",))]
    ['report.html']
    """
    check_formats(formats)
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    sections = build_sections(run)
    figs, problems = _draw_all(run, sections)
    fdir = run_dir / "figures"
    fdir.mkdir(exist_ok=True)
    for old in fdir.glob("*.svg"):
        if old.stem not in figs:
            old.unlink()
    for name, svg in figs.items():
        (fdir / f"{name}.svg").write_text(svg, encoding="utf-8")
    html = _render(run, sections, figs, problems)
    out = []
    if "html" in formats or "pdf" in formats:
        p = run_dir / "report.html"
        p.write_text(html, encoding="utf-8")
        out.append(p)
    if "pdf" in formats:
        out.append(write_pdf(html, run_dir / "report.pdf", base=run_dir))
    return out
