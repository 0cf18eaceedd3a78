"""Report figures: each function draws on ``ax`` (a new one if None) and returns its artists.

Computation lives in the stages; these functions only draw arrays read from a
run folder.  :func:`to_svg` renders a figure to deterministic SVG text (fixed
hash salt, no date), so the same run gives byte-identical figures.
"""

from __future__ import annotations

import io
import re

import numpy as np

__all__ = [
    "sigma_plot",
    "pzmap_plot",
    "hsv_plot",
    "step_plot",
    "history_plot",
    "envelope_plot",
    "rotor_speed_plot",
    "overlay_plot",
    "new_axes",
    "to_svg",
]

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")


def _mpl():
    """matplotlib, the Agg backend chosen; the figures are made without pyplot (not imported)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    return matplotlib


def new_axes(
    ncols: int = 1,
    *,
    nrows: int = 1,
    width: float = 6.4,
    height: float = 3.0,
    sharey: bool | str = False,
    sharex: bool = False,
):
    """A figure with ``nrows`` × ``ncols`` axes (Figure, list of Axes row by row), no pyplot state.

    Parameters
    ----------
    ncols : int, optional
        Columns of axes.
    nrows : int, optional
        Rows of axes.
    width, height : float, optional
        Size of the whole figure, inches.
    sharey : bool or "row", optional
        Share the y axis between all axes, or along each row only (``"row"``).
    sharex : bool, optional
        Share the x axis between all axes.

    Returns
    -------
    fig : matplotlib Figure
        The figure, not registered with pyplot.
    axes : list of Axes
        The ``nrows * ncols`` axes, row by row.

    Examples
    --------
    >>> from workbench.report import new_axes
    >>> fig, axes = new_axes(2, nrows=2)
    >>> len(axes), fig.get_size_inches().tolist()  # the whole figure, inches
    (4, [6.4, 3.0])
    """
    _mpl()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    axes = fig.subplots(nrows, ncols, sharey=sharey, sharex=sharex, squeeze=False).ravel()
    # a fixed layout: constrained layout would double the drawing time of a report
    gap = 0.55  # inches between rows, room for the x label and the next title
    ax_h = max((height - 0.8 - gap * (nrows - 1)) / nrows, 0.3)
    fig.subplots_adjust(
        left=0.85 / width,
        right=1 - 0.15 / width,
        bottom=0.5 / height,
        top=1 - 0.3 / height,
        wspace=0.12 if sharey else 0.3,
        hspace=gap / ax_h,
    )
    return fig, list(axes)


def _ax(ax):
    if ax is None:
        _, axes = new_axes()
        return axes[0]
    return ax


#: Largest number of points drawn per time series (more only slows the PDF down).
MAX_POINTS = 400


def _thin(t, *ys):
    """Every k-th sample so that at most :data:`MAX_POINTS` remain (the last one kept)."""
    t = np.asarray(t)
    k = max(1, int(np.ceil(t.size / MAX_POINTS)))
    if k == 1:
        return (t, *ys)
    idx = np.r_[np.arange(0, t.size - 1, k), t.size - 1]
    return (
        t[idx],
        *(
            np.asarray(y)[..., idx]
            if np.ndim(y) and np.shape(y)[-1] == t.size
            else np.asarray(y)[idx]
            for y in ys
        ),
    )


def _thin_band(t, q):
    """(t, q) of an envelope (rows: min, 5 %, median, 95 %, max) with at most
    :data:`MAX_POINTS` points, that hides no extreme: the samples are cut into runs of
    consecutive ones like :func:`_thin`'s, each drawn at its first time with the run's least
    value of the two lower rows, its largest of the two upper ones and the median row's
    first value. Every sample then lies inside the bands drawn over its run (every-k-th
    sampling can miss a short peak between two kept samples)."""
    t = np.asarray(t)
    q = np.asarray(q, float)
    k = max(1, int(np.ceil(t.size / MAX_POINTS)))
    if k == 1:
        return t, q
    idx = np.r_[np.arange(0, t.size - 1, k), t.size - 1]
    lo = np.minimum.reduceat(q[:2], idx, axis=1)
    hi = np.maximum.reduceat(q[3:], idx, axis=1)
    return t[idx], np.vstack([lo, q[2:3, idx], hi])


def _layer(i: int, n: int, lw: float = 1.1) -> dict:
    """Width and z-order of curve ``i`` of ``n`` on one axes, so that none hides another.

    The first curve is the widest and lowest; each later one is thinner and drawn on top,
    so two curves that coincide show as a line inside a wider one of the other colour.
    """
    if n <= 1:
        return {"lw": lw, "zorder": 2.0}
    return {"lw": lw * (1.9 - 1.1 * i / (n - 1)), "zorder": 2.0 + i / n}


def _db(x):
    return 20.0 * np.log10(np.maximum(np.asarray(x, float), 1e-300))


def sigma_plot(omega, curves: dict, ax=None, *, title: str = ""):
    """Singular values in dB against frequency.

    Parameters
    ----------
    omega : (W,) array
        Frequencies, rad/s.
    curves : dict of label -> (k, W) array
        Singular values (absolute) of each system; every row is drawn, the
        first with the label.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).

    Returns
    -------
    list of Line2D
        One line per singular-value row, in the order drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> w = np.logspace(-1, 2, 50)
    >>> lines = sigma_plot(w, {"G": np.abs(1 / (1j * w + 1))[None, :]}, ax=ax)
    >>> len(lines) >= 1, ax.get_xscale()
    (True, 'log')
    """
    ax = _ax(ax)
    lines = []
    for i, (label, sv) in enumerate(curves.items()):
        sv = np.atleast_2d(np.asarray(sv, float))
        style = "--" if "target" in label.lower() else "-"
        for j, row in enumerate(sv):
            lines += ax.semilogx(
                omega,
                _db(row),
                style,
                color=_COLORS[i % len(_COLORS)],
                lw=1.2,
                label=label if j == 0 else None,
            )
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("singular values (dB)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title, fontsize=9)
    return lines


def pzmap_plot(poles, zeros, ax=None, *, title: str = ""):
    """Poles (×) and transmission zeros (○) in the complex plane; returns the artists.

    Parameters
    ----------
    poles : array of complex
        Poles, 1/s (flattened).
    zeros : array of complex
        Transmission zeros, 1/s (flattened); may be empty.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).

    Returns
    -------
    list of PathCollection
        The poles' scatter, then the zeros' scatter when there are zeros.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> artists = pzmap_plot(np.array([-1.0, -2.0 + 3.0j, -2.0 - 3.0j]), np.array([-5.0]), ax=ax)
    >>> bool(artists)
    True
    """
    ax = _ax(ax)
    poles = np.asarray(poles, complex).ravel()
    zeros = np.asarray(zeros, complex).ravel()
    arts = [ax.scatter(poles.real, poles.imag, marker="x", color=_COLORS[0], label="poles")]
    if zeros.size:
        arts.append(
            ax.scatter(
                zeros.real,
                zeros.imag,
                marker="o",
                facecolors="none",
                edgecolors=_COLORS[1],
                label="zeros",
            )
        )
    ax.axhline(0, color="0.6", lw=0.6)
    ax.axvline(0, color="0.6", lw=0.6)
    ax.set_xlabel("real (1/s)")
    ax.set_ylabel("imaginary (rad/s)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return arts


def hsv_plot(hsv, order: int | None = None, ax=None, *, bound=None):
    """Hankel singular values (log scale) with the chosen order marked; returns the artists.

    Parameters
    ----------
    hsv : (n,) array
        Hankel singular values, largest first.
    order : int, optional
        Kept order: the first ``order`` values are drawn filled, the rest hollow, with a
        dashed line between them; by default all are kept.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    bound : float, optional
        A threshold drawn as a dotted horizontal line.

    Returns
    -------
    list of Artist
        The kept markers, the truncated markers, the order line and the threshold line,
        each when drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> artists = hsv_plot(np.array([10.0, 1.0, 0.1, 0.01]), order=2, ax=ax)
    >>> bool(artists), ax.get_yscale()
    (True, 'log')
    """
    ax = _ax(ax)
    hsv = np.asarray(hsv, float)
    idx = np.arange(1, hsv.size + 1)
    kept = idx <= (order if order is not None else hsv.size)
    arts = [ax.semilogy(idx[kept], hsv[kept], "o", color=_COLORS[0], label="kept")[0]]
    if (~kept).any():
        arts.append(
            ax.semilogy(idx[~kept], hsv[~kept], "o", color="0.6", mfc="none", label="truncated")[0]
        )
    if order is not None and order < hsv.size:
        arts.append(
            ax.axvline(order + 0.5, color=_COLORS[1], lw=1, ls="--", label=f"chosen order {order}")
        )
    if bound is not None:
        arts.append(ax.axhline(bound, color="0.4", lw=0.8, ls=":", label="threshold"))
    ax.set_xlabel("state index")
    ax.set_ylabel("Hankel singular value")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    return arts


def _time_axes(ax, ylabel, title, *, legend_size=7, ncol=1):
    """The finish every time-history plot shares: time axis, grid, legend, title."""
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=legend_size, ncol=ncol)
    if title:
        ax.set_title(title, fontsize=9)


def _limit_lines(ax, limits, t_end=None):
    """Dotted horizontal limits: a number spans the plot, ``(value, t_from)`` starts at ``t_from``."""
    out = []
    for lim in limits or ():
        if isinstance(lim, tuple) and t_end is not None and lim[1] > 0:
            v, t0 = float(lim[0]), float(lim[1])
            out += ax.plot([t0, max(t0, float(t_end))], [v, v], color="k", lw=0.8, ls=":")
        else:
            out.append(
                ax.axhline(
                    float(lim[0] if isinstance(lim, tuple) else lim), color="k", lw=0.8, ls=":"
                )
            )
    return out


def step_plot(t, responses: dict, ax=None, *, title: str = "", ylabel: str = "output"):
    """Step responses: ``responses`` maps label -> (T, ny, nu) array; diagonal channels drawn.

    Parameters
    ----------
    t : (T,) array
        Time, s.
    responses : dict of label -> (T, ny, nu) or (T,) array
        Step responses; a (T,) array is one channel. The first response is drawn solid,
        the others dashed.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).
    ylabel : str, optional
        Label of the y axis.

    Returns
    -------
    list of Line2D
        One line per response and diagonal channel, in the order drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> t = np.linspace(0.0, 5.0, 101)
    >>> lines = step_plot(t, {"first order": 1 - np.exp(-t)}, ax=ax)
    >>> len(lines)
    1
    """
    ax = _ax(ax)
    lines = []
    for i, (label, y) in enumerate(responses.items()):
        y = np.asarray(y, float)
        if y.ndim == 1:
            y = y[:, None, None]
        style = "-" if i == 0 else "--"
        nch = min(y.shape[1], y.shape[2])
        for k in range(nch):
            lines += ax.plot(
                t,
                y[:, k, k],
                style,
                color=_COLORS[k % len(_COLORS)],
                label=f"{label} ch{k + 1}",
                **_layer(k, nch),
            )
    _time_axes(ax, ylabel, title, legend_size=6, ncol=2)
    return lines


def history_plot(
    t, signals: dict, ax=None, *, title: str = "", ylabel: str = "", limits: tuple | None = None
):
    """Time histories: ``signals`` maps label -> (T,) array; optional horizontal limit lines.

    Parameters
    ----------
    t : (T,) array
        Time, s.
    signals : dict of label -> (T,) array
        The signals, each drawn in the next palette colour.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).
    ylabel : str, optional
        Label of the y axis.
    limits : tuple, optional
        Horizontal limit lines (dotted): a number, or ``(value, t_from)`` for a limit
        that holds from ``t_from`` on.

    Returns
    -------
    list of Line2D
        The signals' lines, then the limit lines.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> t = np.linspace(0.0, 5.0, 101)
    >>> lines = history_plot(t, {"x": np.sin(t), "y": np.cos(t)}, ax=ax, limits=(1.0,))
    >>> len(lines) >= 2
    True
    """
    ax = _ax(ax)
    lines = []
    for i, (label, y) in enumerate(signals.items()):
        tt, yy = _thin(t, np.asarray(y, float))
        lines += ax.plot(tt, yy, color=_COLORS[i % len(_COLORS)], lw=1.0, label=label)
    lines += _limit_lines(ax, limits, np.max(t) if np.size(t) else None)
    _time_axes(ax, ylabel, title)
    return lines


def overlay_plot(
    groups: dict,
    ax=None,
    *,
    title: str = "",
    ylabel: str = "",
    limits: tuple | None = None,
    colors: dict | None = None,
):
    """Curves of several groups (e.g. controller variants), one colour per group.

    Parameters
    ----------
    groups : dict of group label -> dict of curve label -> (t, y)
        The first curve of a group is drawn solid, the others dashed, all in the
        group's colour; the legend reads ``"<group>: <curve>"``.
    colors : dict of group label -> colour, optional
        Fixed colours (so a group keeps its colour across figures); by default the
        groups take the palette in order.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).
    ylabel : str, optional
        Label of the y axis.
    limits : tuple, optional
        Horizontal limit lines (dotted): a number, or ``(value, t_from)`` for a limit
        that holds from ``t_from`` on.

    Returns
    -------
    list of Line2D
        The curves (then the limit lines), in the order drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> t = np.linspace(0.0, 5.0, 101)
    >>> groups = {"PD": {"median": (t, np.exp(-t))}, "adaptive": {"median": (t, np.exp(-2 * t))}}
    >>> lines = overlay_plot(groups, ax=ax, ylabel="m")
    >>> sorted(line.get_label() for line in lines)[:2]
    ['PD: median', 'adaptive: median']
    """
    ax = _ax(ax)
    lines, t_end = [], None
    for i, (group, curves) in enumerate(groups.items()):
        c = (colors or {}).get(group, _COLORS[i % len(_COLORS)])
        for j, (label, (t, y)) in enumerate(curves.items()):
            tt, yy = _thin(t, np.asarray(y, float))
            lines += ax.plot(
                tt,
                yy,
                "-" if j == 0 else "--",
                color=c,
                label=f"{group}: {label}",
                **_layer(i, len(groups), 1.1 if j == 0 else 0.9),
            )
            if np.size(t):
                t_end = max(float(np.max(t)), t_end if t_end is not None else -np.inf)
    lines += _limit_lines(ax, limits, t_end)
    _time_axes(ax, ylabel, title, legend_size=6, ncol=2 if len(lines) > 4 else 1)
    return lines


def envelope_plot(
    t,
    quantiles,
    ax=None,
    *,
    title: str = "",
    ylabel: str = "",
    limits: tuple | None = None,
    color: str | None = None,
    label: str = "",
):
    """Monte-Carlo envelope: ``quantiles`` is (5, T): min, 5 %, median, 95 %, max.

    Long histories are drawn over at most :data:`MAX_POINTS` runs of samples, each band
    edge at its run's extreme, so no peak of the minimum or maximum is lost to the thinning.

    Parameters
    ----------
    t : (T,) array
        Time, s.
    quantiles : (5, T) array
        Minimum, 5 % quantile, median, 95 % quantile and maximum at each time.
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).
    ylabel : str, optional
        Label of the y axis.
    limits : tuple, optional
        Horizontal limit lines (dotted): a number, or ``(value, t_from)`` for a limit
        that holds from ``t_from`` on.
    color : str, optional
        Colour of the bands and the median; by default the first palette colour.
    label : str, optional
        Prefix of the legend entries (``"<label> median"``, ...).

    Returns
    -------
    list of Artist
        The min–max band, the 5–95 % band, the median line, then the limit lines.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> t = np.linspace(0.0, 5.0, 101)
    >>> q = np.exp(-t) * np.array([0.5, 0.8, 1.0, 1.2, 1.5])[:, None]  # min, 5 %, median, 95 %, max
    >>> artists = envelope_plot(t, q, ax=ax, ylabel="deg")
    >>> bool(artists)
    True
    """
    ax = _ax(ax)
    t, q = _thin_band(t, np.asarray(quantiles, float))
    c = color or _COLORS[0]
    arts = [
        ax.fill_between(t, q[0], q[4], color=c, alpha=0.15, lw=0, label=f"{label} min–max".strip()),
        ax.fill_between(t, q[1], q[3], color=c, alpha=0.35, lw=0, label=f"{label} 5–95 %".strip()),
    ]
    arts += ax.plot(t, q[2], color=c, lw=1.0, label=f"{label} median".strip())
    arts += _limit_lines(ax, limits, np.max(t) if np.size(t) else None)
    _time_axes(ax, ylabel, title)
    return arts


def rotor_speed_plot(t, speeds, omega_max=None, ax=None, *, title: str = "", saturated=None):
    """Rotor speeds (T, n_rotors) rad/s against their limits; saturated samples shaded.

    Parameters
    ----------
    t : (T,) array
        Time, s.
    speeds : (T, n_rotors) array
        Rotor speeds, rad/s.
    omega_max : float or (n_rotors,) array, optional
        Speed limits, rad/s, drawn as dotted lines (each distinct finite value once).
    ax : matplotlib Axes, optional
        Where to draw; by default a new figure's single axes.
    title : str, optional
        Axes title (none when empty).
    saturated : (T,) bool array, optional
        Samples at which a working rotor is commanded at one of its speed limits, the zero
        floor or the top speed (the samples ``max_saturation_time`` counts), shaded. A thinned
        sample is shaded when any sample it stands for is; the legend gives the total time.

    Returns
    -------
    list of Artist
        The rotors' lines, the limit lines, then the shading when drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.report import new_axes
    >>> fig, (ax,) = new_axes()
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> artists = rotor_speed_plot(t, np.full((11, 4), 1788.6), omega_max=2500.0, ax=ax)
    >>> bool(artists)
    True
    """
    ax = _ax(ax)
    t_all = np.asarray(t)
    t, speeds = _thin(t_all, np.asarray(speeds, float).T)
    speeds = speeds.T
    sat_time = 0.0
    if saturated is not None:
        sat_full = np.asarray(saturated, bool)
        if t_all.size > 1:
            sat_time = float(sat_full.sum() * np.median(np.diff(t_all)))
        k = max(1, int(np.ceil(t_all.size / MAX_POINTS)))
        idx = np.r_[np.arange(0, t_all.size - 1, k), t_all.size - 1] if k > 1 else None
        saturated = sat_full if idx is None else np.logical_or.reduceat(sat_full, idx)
    arts = []
    for i in range(speeds.shape[1]):
        arts += ax.plot(
            t,
            speeds[:, i],
            color=_COLORS[i % len(_COLORS)],
            label=f"rotor {i + 1}",
            **_layer(i, speeds.shape[1], 1.0),
        )
    if omega_max is not None:
        for w in np.unique(np.asarray(omega_max, float)):
            if np.isfinite(w):
                arts.append(ax.axhline(w, color="k", lw=0.8, ls=":", label="speed limit"))
    if saturated is not None and np.any(saturated):
        lo, hi = ax.get_ylim()
        arts.append(
            ax.fill_between(
                t,
                lo,
                hi,
                where=np.asarray(saturated, bool),
                color="r",
                alpha=0.12,
                lw=0,
                label=f"saturated ({sat_time:.2f} s at 0 or the limit)",
            )
        )
        ax.set_ylim(lo, hi)
    _time_axes(ax, "rotor speed (rad/s)", title, legend_size=6, ncol=2)
    return arts


_SVG_HEAD = re.compile(r"^.*?(?=<svg)", re.S)
_SVG_META = re.compile(r"\s*<metadata>.*?</metadata>", re.S)


_MACRON = re.compile(r"(\w)\u0304")


def _texts(artist):
    """The Text artists of ``artist`` and its children, tick labels left out.

    A tick label gets its text from the axis formatter when the figure is drawn (whatever
    was set before), so it is not looked at; the axis is not asked for its ticks, which
    would make every tick before the draw does.
    """
    from matplotlib.axis import Axis
    from matplotlib.text import Text

    if isinstance(artist, Axis):
        yield from (artist.label, artist.offsetText)
        return
    if isinstance(artist, Text):
        yield artist
    for child in artist.get_children():
        yield from _texts(child)


def _no_lone_marks(fig) -> None:
    r"""Rewrite figure text so that no combining mark is drawn on its own.

    SVG text is drawn glyph by glyph in the PDF (no text shaping there), so "r̄" (r and a
    combining macron) would show the macron on a dotted circle: characters with a
    precomposed form are composed (NFC) and a remaining macron becomes mathtext
    ``$\overline{r}$`` (a rule, not a glyph).
    """
    import unicodedata

    for t in _texts(fig):
        text = t.get_text()
        if not text or text.isascii():
            continue
        new = unicodedata.normalize("NFC", text)
        if "\u0304" in new and "$" not in new:
            new = _MACRON.sub(lambda m: "$\\overline{" + m.group(1) + "}$", new)
        if new != text:
            t.set_text(new)


def to_svg(fig) -> str:
    """Deterministic SVG text of ``fig`` (no XML header, fixed hash salt, no date).

    Parameters
    ----------
    fig : matplotlib Figure or str
        The figure to render; SVG text (starting at ``<svg``) is returned as it is.

    Returns
    -------
    str
        The SVG text, starting at ``<svg`` and without its ``<metadata>`` block.

    Examples
    --------
    The same figure gives the same text: reports are reproducible byte for byte.

    >>> from workbench.report import new_axes, to_svg
    >>> fig, (ax,) = new_axes()
    >>> _ = ax.plot([0, 1], [0, 1])
    >>> svg = to_svg(fig)
    >>> svg.startswith("<svg"), svg == to_svg(fig)
    (True, True)
    """
    if isinstance(fig, str):  # SVG text already (the block diagrams draw no matplotlib figure)
        return fig
    matplotlib = _mpl()
    _no_lone_marks(fig)
    buf = io.StringIO()
    canvas = fig.canvas
    _svg_canvas()(fig)  # the figure's canvas until the SVG is written (savefig prints with it)
    try:
        with matplotlib.rc_context(
            {"svg.hashsalt": "workbench", "svg.fonttype": "none", "svg.id": None}
        ):
            fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "workbench"})
    finally:
        fig.set_canvas(canvas)
    return _SVG_META.sub("", _SVG_HEAD.sub("", buf.getvalue(), count=1), count=1)


_SVG_CANVAS = None


def _svg_canvas():
    r"""matplotlib's SVG canvas, its renderers sharing one text-to-path converter.

    Each SVG renderer makes its own converter, whose mathtext parser caches per parser: every
    figure would parse its log-axis tick labels (``$\mathdefault{10^{2}}$``, ...) again,
    several ms each (72 parses for the flagship's figures, 20 distinct). The canvas draws as
    ``FigureCanvasSVG.print_svg`` does, with the shared converter; the SVG text is the same.
    """
    global _SVG_CANVAS
    if _SVG_CANVAS is not None:
        return _SVG_CANVAS
    import codecs

    from matplotlib import cbook
    from matplotlib.backends.backend_mixed import MixedModeRenderer
    from matplotlib.backends.backend_svg import FigureCanvasSVG, RendererSVG
    from matplotlib.textpath import TextToPath

    text2path = TextToPath()

    class Canvas(FigureCanvasSVG):
        def print_svg(self, filename, *, bbox_inches_restore=None, metadata=None, **_):
            # print_figure passes dpi, facecolor, ... for other formats: the SVG canvas takes
            # the figure's own (matplotlib drops them before its print_svg too)
            with cbook.open_file_cm(filename, "w", encoding="utf-8") as fh:
                if not cbook.file_requires_unicode(fh):
                    fh = codecs.getwriter("utf-8")(fh)
                dpi = self.figure.dpi
                self.figure.dpi = 72
                width, height = self.figure.get_size_inches()
                svg = RendererSVG(width * 72, height * 72, fh, image_dpi=dpi, metadata=metadata)
                svg._text2path = text2path
                renderer = MixedModeRenderer(
                    self.figure,
                    width,
                    height,
                    dpi,
                    svg,
                    bbox_inches_restore=bbox_inches_restore,
                )
                self.figure.draw(renderer)
                renderer.finalize()

    _SVG_CANVAS = Canvas
    return Canvas
