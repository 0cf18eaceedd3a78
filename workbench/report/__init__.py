"""Reports from saved run folders: figures, self-contained HTML, PDF.

The report reads a run folder alone (``results.json``, ``arrays.npz``,
``design.toml``) through :mod:`workbench.runs`; it never calls a stage.

Figures (each takes ``ax=None`` and returns its artists)
    sigma_plot, pzmap_plot, hsv_plot, step_plot, history_plot, overlay_plot,
    envelope_plot, rotor_speed_plot; ``to_svg`` renders deterministic SVG.
HTML and PDF
    render_html(run) -> str, build_figures(run) -> {id: svg},
    write_reports(run_dir, formats) -> [paths], write_pdf(html, path),
    check_formats(formats); SECTIONS (the fixed sections), report_sections(run)
    and report_figures(run) (what a given run's report holds).
Controller kinds
    :mod:`workbench.report.kinds`: one module per controller kind registers the
    section of its variants with ``@register("kind")``.

Examples
--------
>>> from workbench import report
>>> [key for key, title in report.SECTIONS][:3]
['summary', 'design', 'vehicle']
"""

from ._figures import (
    envelope_plot,
    history_plot,
    hsv_plot,
    new_axes,  # figures
    overlay_plot,
    pzmap_plot,
    rotor_speed_plot,
    sigma_plot,
    step_plot,
    to_svg,
)
from ._html import (
    SECTIONS,
    build_figures,
    check_formats,
    render_html,  # HTML, PDF
    report_figures,
    report_sections,
    write_pdf,
    write_reports,
)

__all__ = [
    "sigma_plot",
    "pzmap_plot",
    "hsv_plot",
    "step_plot",
    "history_plot",
    "overlay_plot",
    "envelope_plot",
    "rotor_speed_plot",
    "new_axes",
    "to_svg",
    "SECTIONS",
    "report_sections",
    "report_figures",
    "render_html",
    "build_figures",
    "write_reports",
    "write_pdf",
    "check_formats",
]
