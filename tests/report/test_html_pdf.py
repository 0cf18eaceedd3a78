"""Reports of synthetic v2 run folders: sections, figures, tables, notes, determinism, PDF."""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest
import runfolders
from htmltree import external_references, parse
from runfolders import FIDELITIES, HINF, PD, SCENARIOS, fmt4, metric_value

from workbench.errors import SpecError
from workbench.report import (
    SECTIONS,
    build_figures,
    check_formats,
    render_html,
    report_figures,
    report_sections,
    write_reports,
)
from workbench.results import write_json
from workbench.runs import load_run

VOLATILE = re.compile(r'<span class="volatile">.*?</span>', re.S)
FIXED = [s for s, _ in SECTIONS]


def small(path, **kw):
    """A quick folder: one cascaded-PD variant, one scenario, one fidelity (6 figures)."""
    return runfolders.build_run(
        path, **{"controllers": (PD,), "scenarios": SCENARIOS[:1], "fidelities": ("ideal",), **kw}
    )


def html_of(run_dir) -> str:
    return (run_dir / "report.html").read_text(encoding="utf-8")


def section(root, sid):
    return root.find("section", id=sid)


def figures_in(node) -> dict:
    """figure id -> the <figure> node."""
    return {f.attrs["id"].removeprefix("fig-"): f for f in node.find_all("figure")}


def expected_figures(controllers, scenarios, fidelities, spinning=True):
    """figure id -> the section it belongs to."""
    out = {"pzmap": "trim"}
    for v, kind, _ in controllers:
        out[f"{v}-diagram"] = f"variant-{v}"  # every variant's block diagram
        if kind == "hinf_loopsyn":
            for k in ("sigma", "hsv", "controller-sigma", "controller-step"):
                out[f"{v}-{k}"] = f"variant-{v}"
    for s, _, _ in scenarios:
        for f in fidelities:
            qs = ["tilt", "position", "rotors"] + (["yaw_rate"] if spinning else [])
            for q in qs:
                out[f"cmp-{s}-{f}-{q}"] = "comparison"
        for v, _, _ in controllers:
            out[f"env-{v}-{s}"] = "montecarlo"
    return out


# ------------------------------------------------------------------ structure


def test_every_section_and_figure_is_present(two_run):
    html = html_of(two_run)
    root = parse(html)
    ids = [s.attrs["id"] for s in root.find_all("section")]
    assert ids == [
        "summary",
        "design",
        "vehicle",
        "trim",
        "variant-hinf",
        "variant-pd",
        "comparison",
        "montecarlo",
        "provenance",
    ]
    headings = [s.find("h2").text() for s in root.find_all("section")]
    assert headings == [h for _, h in report_sections(two_run)]
    assert headings[4] == "Controller hinf (hinf_loopsyn): H∞ loop shaping"
    assert headings[5] == "Controller pd (cascaded_pd): cascaded PD"
    for _, heading in SECTIONS:
        assert heading in headings
    expected = expected_figures((HINF, PD), SCENARIOS, FIDELITIES)
    for sid in set(expected.values()):
        for fid in figures_in(section(root, sid)):
            assert expected[fid] == sid, fid
    figs = figures_in(root)
    assert sorted(figs) == sorted(expected)
    assert sorted(report_figures(two_run)) == sorted(expected)
    for fid, node in figs.items():  # every one drawn, none replaced by a note
        assert node.find_all("svg") and "missing" not in node.classes, fid
    assert sorted(p.stem for p in (two_run / "figures").glob("*.svg")) == sorted(expected)
    # the table of contents links every section
    assert [a.attrs["href"] for a in root.find("nav").find_all("a")] == [f"#{i}" for i in ids]


def test_one_variant_folder_has_every_section(one_run):
    root = parse(html_of(one_run))
    ids = [s.attrs["id"] for s in root.find_all("section")]
    assert ids == FIXED[:4] + ["variant-hinf"] + FIXED[4:]
    expected = expected_figures((HINF,), SCENARIOS[:1], ("ideal",), spinning=False)
    assert sorted(figures_in(root)) == sorted(expected)
    assert not root.find_all("figure", cls="missing")
    trim = section(root, "trim").text()
    assert "has lost its thrust" not in trim and "spinning" not in trim
    assert not section(root, "trim").find_all("p", cls="trim-speeds")


def test_html_is_self_contained(two_run):
    html = html_of(two_run)
    assert external_references(parse(html)) == []
    assert "http://" not in VOLATILE.sub("", html).replace("http://www.w3.org", "")
    assert "https://" not in html
    assert str(two_run) not in html  # nothing depends on where the folder sits


# ------------------------------------------------------------------ summary and design


def test_summary_has_one_checks_table_grouped_by_variant_and_scenario(two_run):
    root = parse(html_of(two_run))
    summary = section(root, "summary")
    assert len(summary.find_all("table", cls="checks")) == 1
    rows = summary.find("table", cls="checks").rows()
    assert rows[0] == ["check", "kind", "fidelity", "value", "limit", "unit", "verdict"]
    groups = [r[0] for r in rows[1:] if len(r) == 1]
    assert groups == [
        "Vehicle and model",
        "variant hinf: H∞ loop shaping — design and certificates",
        "variant hinf: H∞ loop shaping — scenario gust: Hover in a gust",
        "variant hinf: H∞ loop shaping — scenario step: Position step",
        "variant pd: cascaded PD — scenario gust: Hover in a gust",
        "variant pd: cascaded PD — scenario step: Position step",
    ]
    reqs = [r for r in rows if r[1:2] == ["requirement"]]
    assert len(reqs) == 2 * 2 * 2
    assert [r[2] for r in reqs[:2]] == ["ideal", "realistic"]
    # numbers and verdicts, in the group order
    values = [r[3] for r in reqs]
    want = [
        fmt4(metric_value("max_abs_roll_pitch", iv, js, kf))
        for iv in range(2)
        for js in range(2)
        for kf in range(2)
    ]
    assert values == want
    assert all(r[4] == "<= 0.05" and r[6] == "pass" for r in reqs)
    assert "every check passed" in summary.text() and "11 of 11 checks pass" in summary.text()
    stages = summary.find("table", cls="stages").rows()
    assert [r[0] for r in stages[1:]] == [
        "vehicle",
        "model",
        "hinf/synthesis",
        "hinf/reduction",
        "hinf/certificates",
        "pd/gains",
        "verification",
    ]
    assert all(r[2] == "ok" for r in stages[1:])


def test_design_lists_variants_and_scenarios_with_their_setup(two_run):
    root = parse(html_of(two_run))
    d = section(root, "design")
    v = d.find("table", cls="variants").rows()
    assert [r[:3] for r in v[1:]] == [
        ["hinf", "hinf_loopsyn", "H∞ loop shaping"],
        ["pd", "cascaded_pd", "cascaded PD"],
    ]
    assert [a.attrs["href"] for a in d.find("table", cls="variants").find_all("a")] == [
        "#variant-hinf",
        "#variant-pd",
    ]
    s = d.find("table", cls="scenarios").rows()
    assert [(r[0], r[2]) for r in s[1:]] == [(n, setup) for n, _, setup in SCENARIOS]
    assert "every variant" in d.text().lower()


def test_vehicle_and_trim(two_run):
    root = parse(html_of(two_run))
    veh = section(root, "vehicle")
    assert "crazyflie21" in veh.text() and "(guess)" in veh.text()
    trim = section(root, "trim")
    text = trim.text()
    assert "rotor 4 lost (spinning hover)" in text and "yes" in text
    assert "rotor 4 has lost its thrust" in text and "r̄ = 20 rad/s" in text
    assert trim.find("p", cls="trim-speeds").text() == (
        "Trim rotor speeds: rotor 1 2100, rotor 2 1500 (opposite the failed one), rotor 3 2100, "
        "rotor 4 0 (failed) rad/s."
    )
    assert "-2 + 3j" in text and "-4.5" in text
    assert "motor lag τ_m = 0.03 s" in text


# ------------------------------------------------------------------ variant sections


def test_hinf_section_shows_gamma_order_and_certificates(two_run):
    root = parse(html_of(two_run))
    sec = section(root, "variant-hinf")
    text = sec.text()
    assert [h.text() for h in sec.find_all("h3")] == [
        "Block diagram",
        "Loop shapes",
        "Synthesis: γ and margins",
        "Order reduction",
        "Full and reduced controller",
        "Closed-loop functions and disturbance responses",
        "Certificates",
    ]
    assert "γ = 2.580 against the optimum γ_min = 2.346" in text
    assert "Full order 8 → chosen order 4" in text
    table = sec.find("table", cls="order-table")
    marked = [tr for tr in table.find_all("tr") if "marked" in tr.classes]
    assert len(marked) == 1 and marked[0].find("td").text() == "4"
    cert = sec.find("table", cls="certificates").rows()
    assert [r[0] for r in cert[1:]] == [
        "ncfmargin b(G, K_r) of the reduced loop",
        "Lyapunov LMI: discrete closed loop stable",
    ]
    assert [r[3] for r in cert[1:]] == ["pass", "pass"]
    assert "Spectral radius of the discrete closed loop: 0.9055" in text


def test_pd_section_shows_gains_and_gamma_analysis(two_run):
    root = parse(html_of(two_run))
    sec = section(root, "variant-pd")
    gains = sec.find("table", cls="gains").rows()
    assert gains[1:] == [
        ["kp_pos", "6.5", "1/s²"],
        ["kd_pos", "4.25", "1/s"],
        ["kp_att", "[120, 120, 30]", "1/s²"],
    ]
    an = sec.find("table", cls="gamma-analysis").rows()
    assert an[1][:7] == ["x", "0.75", "3.125", "24 %", "1.234", "4.17", "yes"]
    assert "Injection torque" in sec.text()


# ------------------------------------------------------------------ comparison


def _comparison_rows(root):
    rows = section(root, "comparison").find("table", cls="comparison").rows()
    return rows[0], rows[1:]


def test_comparison_table_has_one_row_per_scenario_fidelity_variant(two_run):
    root = parse(html_of(two_run))
    header, rows = _comparison_rows(root)
    metrics = list(runfolders.METRICS)
    assert header[:5] == ["scenario", "fidelity", "variant", "runs", "outcomes"]
    assert [h.replace("(", " (") for h in header[5:-1]] == [
        f"{m} ({u})" if u != "-" else m  # a dimensionless metric has no unit shown
        for m, (u, _) in runfolders.METRICS.items()
    ]
    labels = {"hinf": "H∞ loop shapinghinf", "pd": "cascaded PDpd"}  # label<br><small>name
    want = [(s, f, v) for s, _, _ in SCENARIOS for f in FIDELITIES for v in ("hinf", "pd")]
    assert [tuple(r[:3]) for r in rows] == [(s, f, labels[v]) for s, f, v in want]
    for r, (s, f, v) in zip(rows, want):
        iv, js, kf = (
            ("hinf", "pd").index(v),
            [x for x, _, _ in SCENARIOS].index(s),
            FIDELITIES.index(f),
        )
        assert r[3] == str(runfolders.N) and r[4] == f"completed: {runfolders.N}"
        assert r[5 : 5 + len(metrics)] == [fmt4(metric_value(m, iv, js, kf)) for m in metrics]
    # the better variant of each (scenario, fidelity) is marked
    table = section(root, "comparison").find("table", cls="comparison")
    best = [
        tr.find_all("td")[5].text()
        for tr in table.find_all("tr")
        if tr.find_all("td") and "best" in tr.find_all("td")[5].classes
    ]
    assert best == [
        fmt4(metric_value("max_abs_roll_pitch", 0, js, kf)) for js in range(2) for kf in range(2)
    ]


def test_overlays_draw_one_run_0_curve_per_variant_plus_its_worst_run(two_run):
    run = load_run(two_run)
    figs = report_figures(run)
    res = run.results
    flights = {
        (f["variant"], f["scenario"], f["fidelity"]): f
        for f in res["stages"]["verification"]["result"]["flights"]
    }
    for s, _, _ in SCENARIOS:
        for f in FIDELITIES:
            for q in ("tilt", "position", "yaw_rate"):
                fig = figs[f"cmp-{s}-{f}-{q}"].draw()
                lines = [ln for ln in fig.axes[0].get_lines() if not ln.get_label().startswith("_")]
                solid = [ln for ln in lines if ln.get_linestyle() == "-"]
                dashed = [ln for ln in lines if ln.get_linestyle() == "--"]
                assert [ln.get_label().split(":")[0] for ln in solid] == [
                    "H∞ loop shaping",
                    "cascaded PD",
                ]
                n_worst = sum(flights[(v, s, f)]["worst_run"] != 0 for v in ("hinf", "pd"))
                assert len(dashed) == n_worst
                assert solid[0].get_color() != solid[1].get_color()
            # the run-0 curve is the first run's tilt, in degrees
            fig = figs[f"cmp-{s}-{f}-tilt"].draw()
            e = run.arrays[f"verification/pd/{s}/{f}/first/euler"]
            pd_line = [
                ln
                for ln in fig.axes[0].get_lines()
                if ln.get_label().startswith("cascaded PD: run 0")
            ][0]
            np.testing.assert_allclose(
                pd_line.get_ydata(), np.rad2deg(np.max(np.abs(e[:, :2]), axis=1))
            )
    # the requirement's limit holds from its "after" time on
    fig = figs["cmp-gust-ideal-tilt"].draw()
    limit = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"]
    assert len(limit) == 1
    np.testing.assert_allclose(limit[0].get_xdata(), [0.5, runfolders.DURATION])
    np.testing.assert_allclose(limit[0].get_ydata(), np.rad2deg([0.05, 0.05]))
    # the SVG legends name every variant
    root = parse(html_of(two_run))
    fig = figures_in(root)["cmp-gust-ideal-tilt"]
    texts = " ".join(t.text() for t in fig.find_all("text"))
    assert "H∞ loop shaping: run 0" in texts and "cascaded PD: run 0" in texts


def test_one_variant_overlay_has_one_curve(one_run):
    fig = report_figures(one_run)["cmp-gust-ideal-tilt"].draw()
    solid = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"]
    assert len(solid) == 1 and solid[0].get_label().startswith("H∞ loop shaping: run 0")


def test_rotor_speeds_per_variant_and_envelopes_per_variant(two_run):
    run = load_run(two_run)
    figs = report_figures(run)
    fig = figs["cmp-gust-ideal-rotors"].draw()
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split(":")[0] for ax in visible] == ["H∞ loop shaping", "cascaded PD"]
    assert all(
        len([ln for ln in ax.get_lines() if ln.get_label().startswith("rotor")]) == 4
        for ax in visible
    )
    env = figs["env-pd-step"].draw()
    assert len(env.axes) == 3 * 2  # tilt, position error, yaw-rate error × two fidelities


# ------------------------------------------------------------------ missing data, failures


def test_a_missing_array_gives_a_visible_note_naming_it(tmp_path):
    key = "hinf/reduction/step_full"
    flight = "verification/pd/step/realistic/first/euler"
    run_dir = runfolders.build_run(tmp_path / "run", drop=(key, flight), scenarios=SCENARIOS[1:])
    write_reports(run_dir, ("html",))
    html = html_of(run_dir)
    root = parse(html)
    figs = figures_in(root)
    note = figs["hinf-controller-step"]
    assert "missing" in note.classes and not note.find_all("svg")
    assert f"has no array {key!r}" in note.text()
    assert "arrays.npz" in note.text() and str(tmp_path) not in html
    assert f"has no array {flight!r}" in figs["cmp-step-realistic-tilt"].text()
    # the rest is drawn
    assert figs["hinf-controller-sigma"].find_all("svg")
    assert figs["cmp-step-ideal-tilt"].find_all("svg")
    assert not (run_dir / "figures" / "hinf-controller-step.svg").exists()


def test_a_failed_stage_shows_its_message(failed_run):
    html = html_of(failed_run)
    root = parse(html)
    sec = section(root, "variant-hinf")
    errors = [p.text() for p in sec.find_all("p", cls="error")]
    assert (
        "Stage hinf/synthesis failed: NumericalError: hinf/synthesis: the Riccati solver did "
        "not converge (residual 3.2e-2)"
    ) in errors
    assert "Stage hinf/reduction skipped: Skipped: needs hinf/synthesis, which failed" in errors
    assert "Stage hinf/certificates skipped: Skipped: needs hinf/synthesis, which failed" in errors
    # the failed stages' figures give way to their error, shown once per stage (the block
    # diagram is drawn from the design, whatever ran)
    assert list(figures_in(sec)) == ["hinf-diagram"]
    assert sum("hinf/synthesis failed" in e for e in errors) == 1
    # the rest of the report is there
    assert figures_in(section(root, "comparison"))
    assert section(root, "variant-pd").find("table", cls="gains")
    summary = section(root, "summary")
    assert "a stage failed numerically" in summary.text()
    st = {r[0]: r[2] for r in summary.find("table", cls="stages").rows()[1:]}
    assert st["hinf/synthesis"] == "failed" and st["hinf/reduction"] == "skipped"


@pytest.mark.parametrize("stage", ["model", "verification"])
def test_a_failed_shared_stage_shows_its_error_where_its_results_would_be(tmp_path, stage):
    run_dir = small(tmp_path / "run", fail=stage)
    write_reports(run_dir, ("html",))
    root = parse(html_of(run_dir))
    where = {"model": ["trim"], "verification": ["comparison", "montecarlo"]}[stage]
    for sid in where:
        sec = section(root, sid)
        assert f"Stage {stage} failed: NumericalError" in sec.find("p", cls="error").text()
        assert not sec.find_all("figure")


def test_a_figure_of_a_failed_stage_elsewhere_shows_the_error_in_its_place(failed_run):
    from workbench.report._blocks import Figure, Section
    from workbench.report._html import _render

    run = load_run(failed_run)
    blocks = [
        Figure(
            "lonely",
            "A figure of the failed stage.",
            lambda: None,
            ("hinf/synthesis/omega",),
            "hinf/synthesis",
        )
    ]
    node = figures_in(parse(_render(run, [Section("x", "X", blocks)], {}, {})))["lonely"]
    assert "missing" in node.classes
    assert "Stage hinf/synthesis failed: NumericalError" in node.text()


def test_a_figure_that_cannot_be_drawn_says_why(tmp_path):
    run_dir = small(tmp_path / "run", controllers=(HINF,))
    with np.load(run_dir / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["hinf/reduction/hsv"] = np.array(["a", "b"])  # not numbers
    np.savez(run_dir / "arrays.npz", **arrays)
    write_reports(run_dir, ("html",))
    node = figures_in(parse(html_of(run_dir)))["hinf-hsv"]
    assert "missing" in node.classes
    assert "Figure hinf-hsv could not be drawn: ValueError" in node.text()


# ------------------------------------------------------------------ determinism


def test_same_folder_gives_the_same_html(two_run):
    assert render_html(two_run) == html_of(two_run)  # write_reports wrote it before


def test_report_re_renders_a_copied_folder_to_the_same_files(two_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(two_run, copy)
    original = html_of(copy)
    svgs = {p.name: p.read_text() for p in (copy / "figures").glob("*.svg")}
    (copy / "report.html").unlink()
    shutil.rmtree(copy / "figures")
    write_reports(copy, ("html",))
    assert html_of(copy) == original
    assert {p.name: p.read_text() for p in (copy / "figures").glob("*.svg")} == svgs


def test_build_figures_matches_the_inline_svgs(one_run):
    figs = build_figures(one_run)
    html = html_of(one_run)
    for fid, svg in figs.items():
        assert svg in html, fid


# ------------------------------------------------------------------ notes and inputs


def test_infeasible_and_ignored_limits_are_said_plainly(tmp_path):
    run_dir = small(tmp_path / "run", feasible=False, limits_ignored=True)
    write_reports(run_dir, ("html",))
    summary = section(parse(html_of(run_dir)), "summary")
    notes = " ".join(p.text() for p in summary.find_all("p", cls="note"))
    assert "Actuator limits ignored." in notes
    assert "Infeasible trim." in notes and "need 2529 rad/s, limit 2500 rad/s" in notes
    assert "a requirement, certificate or feasibility check failed" in summary.text()
    rows = summary.find("table", cls="checks").rows()
    assert [r[-1] for r in rows if r[0].startswith("trim feasible")] == ["FAIL"]


@pytest.mark.parametrize("reversible", [False, True])
def test_ignored_limits_say_whether_rotors_can_pull(tmp_path, reversible):
    run_dir = small(
        tmp_path / "run", limits_ignored=True, vehicle_extra={"reversible_rotors": reversible}
    )
    html = render_html(run_dir)
    assert ("rotors can also pull (negative thrust)" in html) == reversible
    assert ("A rotor still cannot pull" in html) == (not reversible)


def test_an_older_layout_is_refused(tmp_path):
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    write_json(run_dir / "results.json", {"schema": 1, "stages": {}})
    with pytest.raises(SpecError, match="results layout 1"):
        write_reports(run_dir, ("html",))


def test_check_formats_refuses_an_unknown_format():
    with pytest.raises(SpecError, match="'docx'"):
        check_formats(("html", "docx"))
    check_formats(("html",))


def test_the_report_does_not_import_the_pipeline_or_the_cli():
    import subprocess
    import sys

    code = (
        "import sys, workbench.report, workbench.report.kinds; "
        "bad = sorted(m for m in sys.modules if m.startswith(('workbench.pipeline', "
        "'workbench.cli'))); print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


# ------------------------------------------------------------------ PDF


def _pdf_or_skip():
    try:
        import weasyprint  # noqa: F401
    except (ImportError, OSError) as exc:
        pytest.skip(f"WeasyPrint cannot import here ({exc}); the PDF is not rendered")
    from pypdf import PdfReader

    return PdfReader


@pytest.fixture(scope="module")
def pdf_text(two_run, tmp_path_factory):
    from workbench.report import write_pdf

    reader_cls = _pdf_or_skip()
    path = write_pdf(html_of(two_run), tmp_path_factory.mktemp("pdf") / "report.pdf")
    reader = reader_cls(path)
    return len(reader.pages), "\n".join(page.extract_text() for page in reader.pages)


def test_pdf_has_pages_and_the_comparison_table(pdf_text):
    pages, text = pdf_text
    assert pages >= 8
    flat = re.sub(r"\s+", " ", text)
    for _, heading in SECTIONS:
        assert heading.split(":")[0] in flat, heading
    assert "Controller hinf (hinf_loopsyn): H∞ loop shaping" in flat
    # the comparison table's numbers and labels
    for iv in range(2):
        for js in range(2):
            for kf in range(2):
                assert fmt4(metric_value("max_position_error", iv, js, kf)) in flat
    assert "cascaded PD pd" in flat and "completed: 3" in flat
    # the checks and the figures' text (inline SVG rendered as vector graphics)
    assert "max_abs_roll_pitch after 0.5 s" in flat
    assert "time (s)" in flat and "singular values (dB)" in flat


def test_write_reports_writes_the_pdf_beside_the_html(tmp_path):
    reader_cls = _pdf_or_skip()
    run_dir = small(tmp_path / "run")
    paths = write_reports(run_dir, ("pdf",))
    assert [p.name for p in paths] == ["report.html", "report.pdf"]
    assert len(reader_cls(paths[1]).pages) >= 3


def test_variants_with_the_same_label_keep_their_own_curves(tmp_path):
    run_dir = runfolders.build_run(
        tmp_path / "run",
        controllers=(("a", "cascaded_pd", "PD"), ("b", "cascaded_pd", "PD")),
        scenarios=SCENARIOS[:1],
        fidelities=("ideal",),
    )
    fig = report_figures(run_dir)["cmp-gust-ideal-tilt"].draw()
    solid = [ln.get_label() for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"]
    assert [x.rsplit(": ", 1)[0] for x in solid] == ["a: PD", "b: PD"]


def test_diverged_and_unmeasured_metrics_and_flight_messages(tmp_path):
    from workbench.results import read_json

    run_dir = runfolders.build_run(
        tmp_path / "run", controllers=(HINF, PD), scenarios=SCENARIOS[:1], fidelities=("ideal",)
    )
    res = read_json(run_dir / "results.json")
    fl = res["stages"]["verification"]["result"]["flights"]
    fl[0]["metrics"]["max_abs_roll_pitch"] = float("inf")
    fl[1]["metrics"]["max_abs_roll_pitch"] = float("nan")
    fl[0]["messages"] = ["2 of 3 runs left the validity bounds"]
    write_json(run_dir / "results.json", res)
    root = parse(render_html(run_dir))
    _, rows = _comparison_rows(root)
    assert [r[5] for r in rows] == ["∞", "—"]
    notes = [p.text() for p in section(root, "comparison").find_all("p", cls="note")]
    assert "hinf / gust / ideal: 2 of 3 runs left the validity bounds" in notes
    # a variant that did not fly has a row saying so, and no curve
    del fl[1]
    write_json(run_dir / "results.json", res)
    _, rows = _comparison_rows(parse(render_html(run_dir)))
    assert rows[1][2:4] == ["cascaded PDpd", "not flown"]
    fig = report_figures(run_dir)["cmp-gust-ideal-tilt"].draw()
    assert [
        ln.get_label().split(":")[0] for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"
    ] == ["H∞ loop shaping"]


def test_figures_drawn_in_forked_processes_are_the_same_bytes(one_run, monkeypatch):
    from workbench.report._html import figure_processes

    monkeypatch.setenv("WORKBENCH_REPORT_PROCESSES", "1")
    assert figure_processes(40) == 1
    alone = build_figures(one_run)
    monkeypatch.setenv("WORKBENCH_REPORT_PROCESSES", "3")
    assert figure_processes(40) == 3 and figure_processes(5) == 1  # a few figures: here
    assert len(alone) >= 3 * 2
    # shares of two figures each at least: set the bar so the run's figures fork
    monkeypatch.setattr("workbench.report._html._FIGURES_PER_PROCESS", 2)
    forked = build_figures(one_run)
    assert list(forked) == list(alone) and forked == alone
