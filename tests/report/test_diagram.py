"""The block diagram of each variant: parses as SVG, shows what the design enables, only that.

The expected blocks are derived here from the typed design (the pydantic objects), the
diagram from the resolved design's plain data in the run folder: two readings of one design.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from workbench import pipeline
from workbench.report import write_reports
from workbench.report._diagram import diagram_blocks, diagram_svg
from workbench.runs import SavedRun

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))
from pipeline_toys import DESIGN_FILES  # noqa: E402

SVG = "{http://www.w3.org/2000/svg}"
ALL = {
    "reference",
    "prefilter",
    "controller",
    "inner_law",
    "altitude_loop",
    "allocation",
    "clipping",
    "rate_limit",
    "sampling",
    "delay",
    "saturation",
    "actuator",
    "plant",
    "sensors",
    "noise",
    "wind",
    "disturbances",
    "faults",
}


def _expected(d, v: str) -> set:
    """The blocks ``d``'s variant ``v`` must show, from the typed design."""
    spec = d.controllers[v]
    realistic = "realistic" in d.simulation.fidelity
    il = getattr(spec, "inner_loop", None)
    out = {"reference", "controller", "allocation", "plant", "sensors"}
    if il is not None and getattr(il, "ref_filter", ()):
        out.add("prefilter")
    if spec.kind == "hinf_loopsyn" and d.model.kind == "rotor_failure":
        out |= {"inner_law", "altitude_loop"}
    clip = getattr(il, "clipping", None) if il is not None else getattr(spec, "clipping", None)
    if clip not in (None, "none"):
        out.add("clipping")
    if il is not None and getattr(il, "force_rate_max", 0.0):
        out.add("rate_limit")
    if realistic:
        out |= {"sampling", "saturation", "actuator"}
        if d.simulation.delay:
            out.add("delay")
        n = d.simulation.noise
        if any(getattr(n, k) > 0 for k in ("attitude", "rates", "position", "velocity")):
            out.add("noise")
    for sc in d.scenarios.values():
        w = sc.wind
        if any(w.mean) or w.turbulence or any(w.force):
            out.add("wind")
        if sc.disturbances:
            out.add("disturbances")
        if sc.faults:
            out.add("faults")
    return out


def _nodes(svg: str) -> list[str]:
    root = ET.fromstring(svg)
    assert root.tag == f"{SVG}svg"
    return [g.get("data-block") for g in root.iter(f"{SVG}g") if g.get("class") == "block"]


def _run(d) -> SavedRun:
    return SavedRun(path=None, results={"design": d.to_dict()}, arrays={}, design_toml="")


@pytest.mark.parametrize("path", DESIGN_FILES, ids=[p.stem for p in DESIGN_FILES])
def test_every_design_every_variant(path):
    d = pipeline.load_design(path)
    run = _run(d)
    for v in d.controllers:
        svg = diagram_svg(diagram_blocks(run, v), uid=f"{v}-bd")
        nodes = _nodes(svg)
        assert len(nodes) == len(set(nodes)), nodes  # one node per block
        assert set(nodes) <= ALL
        assert set(nodes) == _expected(d, v), (path.stem, v)
        # every box inside the drawing
        root = ET.fromstring(svg)
        w, h = (float(x) for x in root.get("viewBox").split()[2:])
        for r in root.iter(f"{SVG}rect"):
            x, y = float(r.get("x")), float(r.get("y"))
            assert 0 <= x and x + float(r.get("width")) <= w
            assert 0 <= y and y + float(r.get("height")) <= h


def test_switches_the_design_turns_on_and_off():
    d = pipeline.load_design(ROOT / "designs" / "flagship.toml")
    base = set(_nodes(diagram_svg(diagram_blocks(_run(d), "hinf"))))
    assert {"actuator", "delay", "noise", "wind", "rate_limit"} <= base
    assert not base & {"prefilter", "faults", "disturbances"}
    ideal = pipeline.with_changes(
        d,
        {
            "simulation.fidelity": ["ideal"],
            "requirements": [{**r.to_plain(), "fidelity": ["ideal"]} for r in d.requirements],
            "controllers.hinf.inner_loop.force_rate_max": 0.0,
            "scenarios.recovery.wind.mean": [0.0, 0.0, 0.0],
            "scenarios.recovery.wind.turbulence": 0.0,
            "scenarios.recovery.faults": [{"kind": "rotor_loss", "rotor": 2, "at": 1.0}],
        },
    )
    nodes = set(_nodes(diagram_svg(diagram_blocks(_run(ideal), "hinf"))))
    assert not nodes & {"actuator", "delay", "sampling", "saturation", "noise", "wind"}
    assert not nodes & {"rate_limit"}
    assert "faults" in nodes


def test_the_verification_stages_switches_win_over_the_defaults():
    d = pipeline.load_design(ROOT / "designs" / "flagship.toml")
    settings = {
        "ideal": {"motor_lag": False, "saturation": False, "controller_rates": False},
        "realistic": {
            "motor_lag": False,  # as if the run had flown the realistic level without motors
            "saturation": True,
            "controller_rates": True,
            "controller_delay": False,
            "sensor_noise": True,
        },
    }
    results = {
        "design": d.to_dict(),
        "stages": {"verification": {"status": "ok", "result": {"fidelity_settings": settings}}},
    }
    run = SavedRun(path=None, results=results, arrays={}, design_toml="")
    blocks = {b.id: b for b in diagram_blocks(run, "hinf")}
    assert "actuator" not in blocks and "delay" not in blocks
    assert blocks["saturation"].where == ("realistic",)
    svg = diagram_svg(list(blocks.values()))
    root = ET.fromstring(svg)
    dashed = {
        g.get("data-block")
        for g in root.iter(f"{SVG}g")
        if g.find(f"{SVG}rect").get("stroke-dasharray")
    }
    assert dashed == {"saturation", "sampling", "noise"}


def test_report_has_the_diagram_in_the_variant_section(tmp_path):
    d = pipeline.load_design(ROOT / "designs" / "flagship.toml")
    res = pipeline.run(d, out=tmp_path, stages=pipeline.design_stages(d)[:2])
    write_reports(res.run_dir, ("html",))
    html = (res.run_dir / "report.html").read_text(encoding="utf-8")
    sec = html.split('<section id="variant-hinf">', 1)[1].split("</section>", 1)[0]
    assert '<figure id="fig-hinf-diagram">' in sec and "<h3>Block diagram</h3>" in sec
    svg = (res.run_dir / "figures" / "hinf-diagram.svg").read_text(encoding="utf-8")
    assert set(_nodes(svg)) == _expected(d, "hinf")
