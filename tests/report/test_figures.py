"""Figure functions: ``ax=None`` works, artists come back, SVG is deterministic."""

from __future__ import annotations

import numpy as np

from workbench.report import (
    envelope_plot,
    history_plot,
    hsv_plot,
    new_axes,
    overlay_plot,
    pzmap_plot,
    rotor_speed_plot,
    sigma_plot,
    step_plot,
    to_svg,
)

t = np.linspace(0, 1, 900)


def test_every_plot_draws_on_a_new_axes_and_returns_its_artists():
    w = np.logspace(-1, 2, 20)
    assert len(sigma_plot(w, {"G": np.ones((2, 20)), "target": np.ones(20)})) == 3
    assert len(pzmap_plot([-1 + 1j, -1 - 1j], [-2])) == 2
    assert len(hsv_plot([3, 2, 1, 0.1], order=2)) == 3
    assert len(step_plot(t, {"full": np.ones((900, 2, 2))})) == 2
    assert len(history_plot(t, {"a": t, "b": -t}, limits=(0.5,))) == 3
    assert len(envelope_plot(t, np.vstack([t] * 5), limits=(1.0,))) == 4
    arts = rotor_speed_plot(t, np.ones((900, 4)), omega_max=[2.0] * 4, saturated=t > 0.5)
    # 450 of 900 samples past 0.5 s, 1/899 s apart: the legend gives their total time
    assert [a.get_label() for a in arts][-1] == "saturated (0.50 s at 0 or the limit)"


def test_overlay_gives_one_colour_per_group_solid_then_dashed():
    lines = overlay_plot(
        {"A": {"run 0": (t, t), "worst (run 2)": (t, 2 * t)}, "B": {"run 0": (t, -t)}},
        limits=(0.3,),
        colors={"B": "#000000"},
    )
    assert [ln.get_label() for ln in lines[:3]] == ["A: run 0", "A: worst (run 2)", "B: run 0"]
    assert [ln.get_linestyle() for ln in lines[:3]] == ["-", "--", "-"]
    assert lines[0].get_color() == lines[1].get_color() != lines[2].get_color()
    assert lines[2].get_color() == "#000000"
    assert lines[0].get_xdata().size <= 401  # long series are thinned


def test_grid_axes_and_deterministic_svg():
    def draw():
        fig, axes = new_axes(2, nrows=3, width=6, height=6, sharey="row")
        for ax in axes:
            history_plot(t, {"x": np.sin(6 * t)}, ax=ax)
        return fig, axes

    fig, axes = draw()
    assert len(axes) == 6
    a, b = to_svg(fig), to_svg(draw()[0])
    assert a == b and a.startswith("<svg") and "<metadata>" not in a


def test_rotor_speed_shading_keeps_short_saturations_when_thinned():
    # 3000 samples thinned to at most MAX_POINTS: one saturated sample between two kept
    # ones is still shaded, and the legend's total is that of the full-resolution mask
    tt = np.arange(3000) * 1e-3
    sat = np.zeros(3000, bool)
    sat[1001] = True
    sat[2000:2100] = True
    arts = rotor_speed_plot(tt, np.ones((3000, 4)), omega_max=2.0, saturated=sat)
    shade = arts[-1]
    assert shade.get_label() == "saturated (0.10 s at 0 or the limit)"
    xs = np.concatenate([p.vertices[:, 0] for p in shade.get_paths()])
    assert xs.min() <= 1.001 <= xs.max() and np.any(np.abs(xs - 1.0) < 0.01)


def _former_svg(fig) -> str:
    """SVG text as to_svg made it before it shared one text converter between figures:
    every Text found by ``findobj`` composed, then matplotlib's own SVG canvas."""
    import io
    import re
    import unicodedata

    import matplotlib
    from matplotlib.text import Text

    for txt in fig.findobj(Text):
        text = txt.get_text()
        if not text or text.isascii():
            continue
        new = unicodedata.normalize("NFC", text)
        if "\u0304" in new and "$" not in new:
            new = re.sub(r"(\w)\u0304", lambda m: "$\\overline{" + m.group(1) + "}$", new)
        if new != text:
            txt.set_text(new)
    buf = io.StringIO()
    with matplotlib.rc_context(
        {"svg.hashsalt": "workbench", "svg.fonttype": "none", "svg.id": None}
    ):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "workbench"})
    svg = re.sub(r"^.*?(?=<svg)", "", buf.getvalue(), count=1, flags=re.S)
    return re.sub(r"\s*<metadata>.*?</metadata>", "", svg, count=1, flags=re.S)


def _log_figure(k: int):
    """Two axes, both log (mathtext tick labels), a macron in the labels and the legend."""
    fig, axes = new_axes(2, width=7.0, height=3.0)
    w = np.logspace(-2, 3, 300)
    sigma_plot(w, {"L": np.abs(1 / (1j * w + k))[None, :]}, ax=axes[0], title="r̄ loop")
    hsv_plot(np.logspace(1, -6, 8), order=3, ax=axes[1])
    axes[1].set_xticks([2, 4], ["ē₁", "x\u0304"])  # labels the formatter gives at draw time
    axes[1].set_ylabel("r − r̄ (rad/s)")
    fig.suptitle("e\u0301t\u00e9 ±")
    return fig


def test_svg_is_the_text_matplotlibs_own_svg_canvas_gives():
    from matplotlib.backend_bases import FigureCanvasBase

    for k in (1, 2, 1):  # later figures reuse the parsed tick labels of the first
        fig = _log_figure(k)
        svg = to_svg(fig)
        assert type(fig.canvas) is FigureCanvasBase  # the figure's canvas is given back
        assert svg == _former_svg(_log_figure(k)) == to_svg(fig)
        assert "$\\overline{r}$" in svg and "\u00e9t\u00e9" in svg


def test_figures_parse_each_mathtext_label_once(monkeypatch):
    import functools

    from matplotlib import mathtext

    from workbench.report import _figures

    parse = mathtext.MathTextParser._parse_cached.__wrapped__
    calls = []

    def counted(self, s, *args):
        calls.append(s)
        return parse(self, s, *args)

    monkeypatch.setattr(mathtext.MathTextParser, "_parse_cached", functools.lru_cache(50)(counted))
    monkeypatch.setattr(_figures, "_SVG_CANVAS", None)  # a fresh converter, as in a new process
    to_svg(_log_figure(1))
    first = len(calls)
    assert first and any("10^{" in s for s in calls)
    to_svg(_log_figure(1))
    to_svg(_log_figure(3))
    assert len(calls) == first  # the same tick labels, parsed for the first figure only


def test_drawing_collects_its_own_garbage_and_leaves_the_freeze_as_it_was():
    import gc
    import weakref

    from workbench.report._html import _collect_new_objects_only

    class Node:
        pass

    assert gc.get_freeze_count() == 0
    before = Node()
    before.self = before  # a cycle made before the block: frozen, kept until the block ends
    old = weakref.ref(before)
    del before
    with _collect_new_objects_only():
        assert gc.get_freeze_count() > 0
        new = Node()
        new.self = new  # a cycle made inside: collected there
        ref = weakref.ref(new)
        del new
        gc.collect()
        assert ref() is None and old() is not None
    assert gc.get_freeze_count() == 0
    gc.collect()
    assert old() is None
    gc.freeze()  # a caller's own freeze is neither undone nor added to
    try:
        n = gc.get_freeze_count()
        with _collect_new_objects_only():
            assert gc.get_freeze_count() == n
        assert gc.get_freeze_count() == n
    finally:
        gc.unfreeze()


def test_envelope_thinning_keeps_every_extreme():
    from workbench.report._figures import MAX_POINTS, _thin_band

    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 30.0, 6001)
    med = np.sin(t)
    q = np.vstack([med - 1.0, med - 0.5, med, med + 0.5, med + 1.0])
    q[4, 3331] += 7.0  # a one-sample peak of the maximum between two kept samples
    q[0, 1207] -= 5.0  # and a dip of the minimum
    q[1:4] += rng.normal(0.0, 0.01, (3, t.size))
    tt, qq = _thin_band(t, q)
    assert tt.size <= MAX_POINTS + 1 and tt[0] == t[0] and tt[-1] == t[-1]
    assert qq[4].max() == q[4].max() and qq[0].min() == q[0].min()
    # every sample lies inside the bands drawn over its run
    run = np.searchsorted(tt, t, side="right") - 1
    assert np.all(q[0] >= qq[0, run]) and np.all(q[1] >= qq[1, run])
    assert np.all(q[3] <= qq[3, run]) and np.all(q[4] <= qq[4, run])
    np.testing.assert_array_equal(qq[2], q[2, np.searchsorted(t, tt)])  # the median sampled
    short = np.linspace(0.0, 1.0, 50)
    same_t, same_q = _thin_band(short, q[:, :50])
    assert same_t is short or np.array_equal(same_t, short)
    np.testing.assert_array_equal(same_q, q[:, :50])
