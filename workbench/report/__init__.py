"""Reports from saved run folders: figures, self-contained HTML, PDF.

The report reads a run folder alone (``results.json``, ``arrays.npz``,
``design.toml``); it never calls a stage.

Figures (each takes ``ax=None`` and returns its artists)
    sigma_plot, pzmap_plot, hsv_plot, step_plot, history_plot, envelope_plot,
    rotor_speed_plot; ``to_svg`` renders deterministic SVG.
HTML and PDF
    render_html(run) -> str, write_reports(run_dir, formats) -> [paths],
    write_pdf(html, path), check_formats(formats), SECTIONS, FIGURES.
"""

from ._figures import (envelope_plot, history_plot, hsv_plot, new_axes, pzmap_plot,  # figures
                       rotor_speed_plot, sigma_plot, step_plot, to_svg)
from ._html import (FIGURES, SECTIONS, build_figures, check_formats, render_html,  # HTML, PDF
                    write_pdf, write_reports)

__all__ = [
    "sigma_plot", "pzmap_plot", "hsv_plot", "step_plot", "history_plot", "envelope_plot",
    "rotor_speed_plot", "new_axes", "to_svg",
    "SECTIONS", "FIGURES", "render_html", "build_figures", "write_reports", "write_pdf",
    "check_formats",
]
