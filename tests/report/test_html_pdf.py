"""Reports: every section and figure present (parsed), self-contained, re-renderable, PDF."""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "pipeline"))
import standins  # noqa: E402

from workbench.pipeline import run  # noqa: E402
from workbench.report import FIGURES, SECTIONS, write_reports  # noqa: E402


class Parsed(HTMLParser):
    """Section ids, figure ids, inline SVG count and every external reference."""

    def __init__(self):
        super().__init__()
        self.sections, self.figures, self.svgs, self.external, self.headings = [], [], 0, [], []
        self._h2 = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.sections.append(a.get("id"))
        if tag == "figure":
            self.figures.append(a.get("id", "").removeprefix("fig-"))
        if tag == "svg":
            self.svgs += 1
        if tag == "h2":
            self._h2 = True
        for key in ("src", "href", "xlink:href"):
            v = a.get(key)
            if v and not v.startswith(("#", "data:")):
                self.external.append((tag, key, v))
        if tag in ("link", "script", "iframe", "img") and tag != "img":
            self.external.append((tag, "", ""))

    def handle_endtag(self, tag):
        if tag == "h2":
            self._h2 = False

    def handle_data(self, data):
        if self._h2:
            self.headings.append(data.strip())


def parse(html: str) -> Parsed:
    p = Parsed()
    p.feed(html)
    return p


VOLATILE = re.compile(r'<span class="volatile">.*?</span>', re.S)


@pytest.fixture(scope="module")
def standin_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return run(standins.design(), out=out, stages=standins.stages(), formats=("html",))


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """The flagship through every real stage, on a small campaign."""
    out = tmp_path_factory.mktemp("real")
    return run(standins.small("flagship", duration=2.5, count=4), out=out,
               formats=("html", "pdf"))


@pytest.fixture(params=["standin", "real"])
def any_run(request):
    return request.getfixturevalue(f"{request.param}_run")


def test_html_holds_every_section_and_figure(any_run):
    standin_run = any_run
    html = (standin_run.run_dir / "report.html").read_text()
    p = parse(html)
    assert p.sections == [s for s, _ in SECTIONS]
    assert p.headings == [h for _, h in SECTIONS]
    assert sorted(p.figures) == sorted(FIGURES)
    assert p.svgs >= len(FIGURES)
    # every figure sits in its own section
    for fig, section in FIGURES.items():
        start = html.index(f'<section id="{section}">')
        end = html.index("</section>", start)
        assert f'id="fig-{fig}"' in html[start:end], fig
    # the figures are also written as files
    assert sorted(f.stem for f in (standin_run.run_dir / "figures").glob("*.svg")) == sorted(FIGURES)


def test_html_is_self_contained(standin_run):
    html = (standin_run.run_dir / "report.html").read_text()
    p = parse(html)
    assert p.external == []
    assert "http://" not in VOLATILE.sub("", html).replace("http://www.w3.org", "")
    assert "https://" not in html


def test_summary_shows_each_requirement_verdict_and_number(standin_run):
    html = (standin_run.run_dir / "report.html").read_text()
    summary = html[html.index('<section id="summary">'):html.index('<section id="vehicle">')]
    assert summary.count("max_abs_roll_pitch after 0.5 s") == 2  # ideal and realistic
    assert "<td>ideal</td>" in summary and "<td>realistic</td>" in summary
    assert summary.count('class="pass">pass') == 4
    assert "0.01" in summary and "0.05" in summary


def test_report_re_renders_a_saved_run_to_the_same_html(standin_run, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(standin_run.run_dir, copy)
    original = (copy / "report.html").read_text()
    (copy / "report.html").unlink()
    shutil.rmtree(copy / "figures")
    write_reports(copy, ("html",))
    assert (copy / "report.html").read_text() == original


def test_same_design_and_seed_give_the_same_report_apart_from_timestamps(standin_run, tmp_path):
    again = run(standins.design(), out=tmp_path, stages=standins.stages())
    a = VOLATILE.sub("", (standin_run.run_dir / "report.html").read_text())
    b = VOLATILE.sub("", (again.run_dir / "report.html").read_text())
    assert a == b


def test_real_report_shows_the_numbers_of_every_stage(real_run):
    import json

    html = (real_run.run_dir / "report.html").read_text()
    res = json.loads((real_run.run_dir / "results.json").read_text())
    assert res["exit_code"] == 0
    st = res["stages"]
    assert "every requirement met" in html
    assert "Stage <b>" not in html  # no failed stage
    # trim and feasibility, γ, chosen order, certificates, each requirement verdict
    assert "rotor 4 lost (spinning hover): feasible" in html
    syn = st["synthesis"]["result"]
    assert f"{syn['gamma_min']:.4g}" in html and f"{syn['gamma']:.4g}" in html
    red = st["reduction"]["result"]
    assert f"chosen order <b>{red['order']}</b>" in html
    assert html.count("Lyapunov LMI") >= 2 and "bounded-real LMI" in html
    for c in res["checks"]:
        assert c["name"] in html
    # provenance: package versions, seed, hash, wall times
    prov = res["provenance"]
    assert prov["design_hash"] in html and f"numpy {prov['packages']['numpy']}" in html
    assert "pipeline wall time" in html


def test_same_design_and_seed_give_the_same_real_report(real_run, tmp_path):
    again = run(standins.small("flagship", duration=2.5, count=4), out=tmp_path,
                formats=("html",))
    a = VOLATILE.sub("", (real_run.run_dir / "report.html").read_text())
    b = VOLATILE.sub("", (again.run_dir / "report.html").read_text())
    assert a == b


def test_pdf_has_pages_and_text(real_run):
    from pypdf import PdfReader

    standin_run = real_run
    reader = PdfReader(standin_run.run_dir / "report.pdf")
    assert len(reader.pages) >= 3
    text = "\n".join(page.extract_text() for page in reader.pages)
    for _, heading in SECTIONS:
        assert heading.split(":")[0] in text, heading
    for c in standin_run.checks:
        assert c.name.split(" after")[0] in text.replace("\n", " ")
    # the figures' text is in the PDF (inline SVG rendered as vector graphics)
    assert "time (s)" in text and "singular values (dB)" in text


def test_infeasible_and_ignored_limits_are_said_plainly(tmp_path):
    res = run(standins.design(model={"kind": "rotor_failure", "failed_rotor": 4,
                                     "ignore_limits": True}),
              out=tmp_path, stages=standins.stages(feasible=False))
    html = (res.run_dir / "report.html").read_text()
    assert "Actuator limits ignored." in html
    assert "Infeasible trim." in html and "need 2529 rad/s, limit 2500 rad/s" in html


@pytest.mark.parametrize("reversible", [False, True])
def test_ignored_limits_say_whether_rotors_can_pull(tmp_path, reversible):
    vehicle = {"preset": "crazyflie21", **({"reversible_rotors": True} if reversible else {})}
    res = run(standins.design(vehicle=vehicle,
                              model={"kind": "rotor_failure", "failed_rotor": 4,
                                     "ignore_limits": True}),
              out=tmp_path, stages=standins.stages())
    html = (res.run_dir / "report.html").read_text()
    assert ("rotors can also pull (negative thrust)" in html) == reversible
    assert ("A rotor still cannot pull" in html) == (not reversible)
