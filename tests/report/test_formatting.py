"""The report's one number formatter and the table rules built on it, on small run folders.

Oracles: numbers written out by hand; the structure of the rendered HTML; the SVG text of a
figure (no combining mark may reach it); line widths and z-orders of coincident curves.
"""

from __future__ import annotations

import json
import re
import unicodedata

import numpy as np
import pytest
import runfolders
from htmltree import parse

from workbench.report import new_axes, render_html, rotor_speed_plot, step_plot, to_svg
from workbench.report._blocks import complex_list, fmt
from workbench.report._sections import METRICS_PER_TABLE


@pytest.mark.parametrize(
    "value, text",
    [
        (0.0, "0"),
        (-0.0, "0"),
        (3, "3"),
        (1.875, "1.875"),
        (1.9, "1.9"),
        (1.89996, "1.900"),  # rounded to 4 digits: the zeros are digits, kept
        (0.1 + 0.2, "0.3"),  # 0.30000000000000004 is 0.3 but for binary rounding
        (0.017296875, "0.01730"),
        (12345.6, "1.235e+04"),
        (99999.7, "1.000e+05"),
        (2.5e-7, "2.500e-07"),
        (float("nan"), "—"),
        (float("inf"), "∞"),
        (None, "—"),
    ],
)
def test_fmt_gives_four_significant_digits_and_exact_zeros_as_0(value, text):
    assert fmt(value) == text


def test_a_part_rounding_left_on_a_complex_number_is_shown_as_0():
    # a plant pole on the imaginary axis, computed with a 2.3e-14 real part
    assert complex_list([2.309e-14 + 54.55j, 2.309e-14 - 54.55j]) == [
        "0 + 54.55j",
        "0 − 54.55j",
    ]
    # a real part that is small but not rounding (1e-4 of the magnitude) stays
    assert complex_list([-5.455e-3 + 54.55j]) == ["-0.005455 + 54.55j"]
    assert complex_list([-3 + 1e-20j, 4 + 0j]) == ["-3", "4"]


def _edit(path, fn):
    res = json.loads((path / "results.json").read_text())
    fn(res)
    (path / "results.json").write_text(json.dumps(res))


def _table_rows(root, cls):
    return [t.rows() for t in root.find_all("table", cls=cls)]


EXTRA = [f"extra_metric_{i}" for i in range(6)]


def _more_metrics(res):
    ver = res["stages"]["verification"]["result"]
    ver["metric_names"] = list(ver["metric_names"]) + EXTRA
    for m in EXTRA:
        ver["metrics"][m] = {"unit": "s", "meaning": "a further metric"}
    for i, f in enumerate(ver["flights"]):
        for j, m in enumerate(EXTRA):
            f["metrics"][m] = 0.25 * (i + j)


def test_a_wide_comparison_is_split_into_tables_that_keep_the_row_labels(tmp_path):
    path = runfolders.build_run(tmp_path / "run")
    _edit(path, _more_metrics)
    root = parse(render_html(path))
    tables = _table_rows(root, "comparison")
    names = list(runfolders.METRICS) + EXTRA
    assert len(tables) == -(-len(names) // METRICS_PER_TABLE) == 3
    shown = []
    for rows in tables:
        head = rows[0]
        assert head[:5] == ["scenario", "fidelity", "variant", "runs", "outcomes"]
        metrics = [h for h in head[5:] if h != "wall time (s)"]
        assert len(metrics) <= METRICS_PER_TABLE
        shown += [h.split("(")[0] for h in metrics]
        assert len(rows) == len(tables[0])  # every table has every flight's row
    assert shown == names  # each metric once, in order
    assert tables[-1][0][-1] == "wall time (s)" and tables[0][0][-1] != "wall time (s)"
    # the last flight's value of the last metric (row order: scenario, fidelity, variant)
    assert tables[-1][-1][-2] == fmt(0.25 * (7 + 5))


def test_outcomes_say_which_requirements_failed(tmp_path):
    path = runfolders.build_run(tmp_path / "run")
    v, s, f = "pd", "step", "realistic"

    def fail_one(res):
        for c in res["checks"]:
            if (c.get("variant"), c.get("scenario"), c.get("fidelity")) == (v, s, f):
                if c["kind"] == "requirement":
                    c["verdict"] = False
        res["exit_code"] = 1

    _edit(path, fail_one)
    rows = _table_rows(parse(render_html(path)), "comparison")[0][1:]
    failed = [r for r in rows if "failed:" in r[4]]
    assert len(failed) == 1
    assert failed[0][:2] == [s, f] and failed[0][2].endswith(v)
    assert failed[0][4].endswith("failed: max_abs_roll_pitch")
    assert all(r[4].startswith("completed") for r in rows)  # the flight outcomes still shown


def test_dimensionless_units_and_columns_without_values_are_not_printed(tmp_path):
    path = runfolders.build_run(tmp_path / "run")

    def no_nugap(res):
        red = res["stages"]["hinf/reduction"]["result"]
        for row in red.get("table") or []:
            row["nugap"] = None

    _edit(path, no_nugap)
    root = parse(render_html(path))
    checks = root.find("table", cls="checks").rows()
    unit = checks[0].index("unit")
    assert all(r[unit] != "-" for r in checks[1:] if len(r) > unit)
    order = root.find("table", cls="order-table").rows()
    assert "nugap" not in order[0] and "order" in order[0]
    # the synthesis quantities (unit "-") show no unit either
    html = render_html(path)
    assert not re.search(r"<td>-</td>", html)


def _texts(svg: str) -> list[str]:
    return re.findall(r">([^<>]+)<", svg)


def test_figure_text_never_holds_a_combining_mark():
    fig, (ax,) = new_axes()
    ax.plot([0, 1], [0, 1], label="r̄ ± the limit")
    ax.set_ylabel("r − r̄ (rad/s)")
    ax.set_title("e\u0301t\u00e9")  # é decomposed: composed to U+00E9
    ax.legend()
    svg = to_svg(fig)
    marks = [t for t in _texts(svg) if any(unicodedata.category(c) == "Mn" for c in t)]
    assert not marks
    assert "\u00e9t\u00e9" in svg
    # the macron is a rule (a rect) over an oblique r (mathtext), in the label and the legend
    label = svg[svg.index("<!-- r − $\\overline{r}$ (rad/s) -->") :]
    label = label[: label.index("</g>")]
    assert "font-style: oblique" in label and "<rect" in label
    assert svg.count("$\\overline{r}$") == 2


def test_coincident_curves_are_drawn_thinner_on_top():
    t = np.linspace(0, 1, 11)
    speeds = np.full((11, 4), 1000.0)  # four rotors at one speed: every curve coincides
    fig, (ax,) = new_axes()
    lines = rotor_speed_plot(t, speeds, ax=ax)[:4]
    widths = [ln.get_linewidth() for ln in lines]
    orders = [ln.get_zorder() for ln in lines]
    assert widths == sorted(widths, reverse=True) and len(set(widths)) == 4
    assert orders == sorted(orders) and len(set(orders)) == 4
    y = np.stack([np.ones((11, 2, 2)), np.ones((11, 2, 2))])
    lines = step_plot(t, {"full": y[0], "reduced": y[1]})
    assert len({ln.get_linewidth() for ln in lines if ln.get_label().endswith("ch1")}) == 1
    ch = [ln for ln in lines if ln.get_label().startswith("full")]
    assert ch[0].get_linewidth() > ch[1].get_linewidth()
    assert ch[0].get_zorder() < ch[1].get_zorder()
