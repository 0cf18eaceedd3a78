"""The design's reasoning (``rationale`` strings) reaches the report beside its section."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from workbench import pipeline
from workbench.errors import SpecError
from workbench.pipeline import load_design, parse_design, with_changes
from workbench.report import write_reports

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))

#: dotted key -> (rationale, the report section it must appear in, the heading it follows)
WHERE = {
    "rationale": ("R-design-whole", "design", None),
    "model.rationale": ("R-model-actuator", "trim", None),
    "vehicle.rationale": ("R-vehicle-preset", "vehicle", None),
    "simulation.rationale": ("R-simulation-rates", "design", None),
    "scenarios.recovery.rationale": ("R-scenario-recovery", "design", "Scenarios"),
    "scenarios.recovery.wind.rationale": ("R-wind-drag", "design", "Scenarios"),
    "controllers.hinf.rationale": ("R-variant-hinf", "variant-hinf", None),
    "controllers.hinf.synthesis.rationale": ("R-synthesis", "variant-hinf", "Loop shapes"),
    "controllers.hinf.synthesis.target.rationale": ("R-target-lag", "variant-hinf", "Loop shapes"),
    "controllers.hinf.reduction.rationale": ("R-reduction", "variant-hinf", "Order reduction"),
    "controllers.hinf.certificates.rationale": ("R-certs", "variant-hinf", "Certificates"),
    "controllers.hinf.inner_loop.rationale": (
        "R-inner-loop",
        "variant-hinf",
        "Full and reduced controller",
    ),
}


def _section(html: str, sid: str) -> str:
    m = re.search(rf'<section id="{sid}">(.*?)</section>', html, re.S)
    assert m, f"no section {sid}"
    return m.group(1)


def _after_heading(section: str, heading: str) -> str:
    """The part of a section from its heading ``heading`` to the next heading."""
    m = re.search(rf"<h3>{re.escape(heading)}</h3>(.*?)(?=<h3>|$)", section, re.S)
    assert m, f"no heading {heading}"
    return m.group(1)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    design = load_design(ROOT / "designs" / "flagship.toml")
    changes = {k: v[0] for k, v in WHERE.items()}
    reqs = [r.to_plain() for r in design.requirements]
    reqs[2]["rationale"] = "R-requirement-altitude"  # the third, whichever it is
    changes["requirements"] = reqs
    design = with_changes(design, changes)
    stages = pipeline.design_stages(design)[:2]  # the rationales need no stage to run
    res = pipeline.run(design, out=tmp_path_factory.mktemp("rationale"), stages=stages)
    write_reports(res.run_dir, ("html",))
    return design, (res.run_dir / "report.html").read_text(encoding="utf-8")


@pytest.mark.parametrize("key", list(WHERE))
def test_rationale_is_printed_beside_its_section(report, key):
    _, html = report
    text, sid, heading = WHERE[key]
    part = _section(html, sid)
    if heading is not None:
        part = _after_heading(part, heading)
    assert re.search(rf'<p class="rationale"><b>Rationale[^<]*\.</b> {text}</p>', part), key
    # and nowhere else but the design's overview table (and the resolved design's TOML)
    others = html.replace(_section(html, sid), "").replace(_section(html, "provenance"), "")
    overview = _after_heading(_section(html, "design"), "Design rationale")
    assert others.count(text) == (0 if sid == "design" else overview.count(text))


def test_requirement_rationale_beside_the_requirements_not_in_their_table(report):
    design, html = report
    metric = design.requirements[2].metric
    reqs = _after_heading(_section(html, "design"), "Requirements")
    table = re.search(r"<table.*?</table>", reqs, re.S).group(0)
    assert "R-requirement-altitude" not in table and ">rationale<" not in table
    assert re.search(
        rf'<p class="rationale"><b>Rationale \(requirement 3, {metric}\)\.</b> '
        r"R-requirement-altitude</p>",
        reqs,
    )


def test_overview_lists_every_rationale_by_key(report):
    _, html = report
    overview = _after_heading(_section(html, "design"), "Design rationale")
    for key, (text, _, _) in WHERE.items():
        shown = key.removesuffix(".rationale") if key != "rationale" else "(the design)"
        assert f"<code>{shown}</code>" in overview and text in overview
    assert "<code>requirements[3]</code>" in overview


def test_rationale_is_part_of_the_design_and_must_be_text():
    d = load_design(ROOT / "designs" / "flagship.toml")
    plain = d.to_dict()
    # a section without a rationale keeps the design's hash (the key is omitted)
    assert d.vehicle.rationale is None and "rationale" not in plain["vehicle"]
    plain["vehicle"]["rationale"] = "why"
    with_r = parse_design(plain)
    assert with_r.vehicle.rationale == "why" and with_r.hash != d.hash
    plain["vehicle"]["rationale"] = 3
    with pytest.raises(SpecError, match="vehicle.rationale"):
        parse_design(plain)


def test_the_shipped_flagship_explains_itself(tmp_path):
    """The flagship file's own rationale strings (why the actuator is in the design plant,
    why no integrator, why b(G, K_r) depends on the scaling) are in its report."""
    from markupsafe import escape

    d = load_design(ROOT / "designs" / "flagship.toml")
    res = pipeline.run(d, out=tmp_path, stages=pipeline.design_stages(d)[:2])
    write_reports(res.run_dir, ("html",))
    html = (res.run_dir / "report.html").read_text(encoding="utf-8")
    hinf = d.controllers["hinf"]
    assert "not an integrator" in hinf.synthesis.target.rationale
    assert "depends on that scaling" in hinf.certificates.rationale
    assert "actuator is in the design plant" in d.model.rationale
    for text, sid, heading in (
        (d.rationale, "design", None),
        (d.model.rationale, "trim", None),
        (hinf.synthesis.target.rationale, "variant-hinf", "Loop shapes"),
        (hinf.certificates.rationale, "variant-hinf", "Certificates"),
        (d.scenarios["recovery"].wind.rationale, "design", "Scenarios"),
    ):
        part = _section(html, sid)
        if heading is not None:
            part = _after_heading(part, heading)
        assert str(escape(text)) in part
