"""The kind-section registry: discovery, generic sections for unknown kinds, errors shown."""

from __future__ import annotations

import pkgutil
from pathlib import Path

import pytest
import runfolders
from htmltree import parse
from runfolders import PD, SCENARIOS

from workbench.report import kinds, render_html
from workbench.report._blocks import Para, Table


def quick(path, controllers, **kw):
    return runfolders.build_run(
        path, controllers=controllers, scenarios=SCENARIOS[:1], fidelities=("ideal",), **kw
    )


def section(html, sid):
    return parse(html).find("section", id=sid)


def test_every_kind_module_is_discovered_and_registers_a_kind():
    folder = Path(kinds.__file__).parent
    modules = sorted(m.name for m in pkgutil.iter_modules([str(folder)]))
    # each kind with a section has its module; kinds are added by others at any time
    assert {"cascaded_pd", "hinf_loopsyn", "nimc"} <= set(modules)
    registered = {fn.__module__.rsplit(".", 1)[1] for fn in kinds.KINDS.values()}
    assert registered == set(modules)
    assert kinds.KINDS["pid"] is kinds.KINDS["cascaded_pd"]
    assert kinds.section_for("hinf_loopsyn").__module__.endswith("hinf_loopsyn")
    assert kinds.section_for("no_such_kind") is kinds.generic


def test_an_unknown_kind_gets_its_stages_scalar_results(tmp_path):
    run_dir = quick(tmp_path / "run", (("lqr1", "lqr", "LQR"), PD))
    html = render_html(run_dir)
    sec = section(html, "variant-lqr1")
    assert sec.find("h2").text() == "Controller lqr1 (lqr): LQR"
    assert "No report section knows controller kind 'lqr'" in sec.text()
    rows = sec.find("table").rows()
    assert ["order", "3"] in rows and ["note", "a new kind"] in rows
    assert ["poles", "[-1, -2]"] in rows
    assert not any(r[0] == "table" for r in rows)  # tables are not scalars
    # the known kind beside it still has its own section
    assert section(html, "variant-pd").find("table", cls="gains")


def test_a_registered_kind_renders_its_section(tmp_path, monkeypatch):
    monkeypatch.setitem(
        kinds.KINDS,
        "lqr",
        lambda run, v: [
            Para(f"LQR section of {v}"),
            Table(("order",), ((run.stage(f"{v}/design")["order"],),), cls="lqr"),
        ],
    )
    html = render_html(quick(tmp_path / "run", (("lqr1", "lqr", "LQR"),)))
    sec = section(html, "variant-lqr1")
    assert "LQR section of lqr1" in sec.text()
    assert sec.find("table", cls="lqr").rows() == [["order"], ["3"]]


def test_register_names_the_kinds_it_is_for(monkeypatch):
    monkeypatch.setattr(kinds, "KINDS", dict(kinds.KINDS))

    @kinds.register("a_kind", "b_kind")
    def sec(run, variant):
        return []

    assert kinds.KINDS["a_kind"] is sec and kinds.KINDS["b_kind"] is sec
    with pytest.raises(TypeError):
        kinds.register()


def test_a_broken_kind_section_is_shown_not_raised(tmp_path, monkeypatch):
    def broken(run, variant):
        raise KeyError("gains")

    monkeypatch.setitem(kinds.KINDS, "cascaded_pd", broken)
    html = render_html(quick(tmp_path / "run", (PD,)))
    sec = section(html, "variant-pd")
    err = sec.find("p", cls="error").text()
    assert err == "The report section of kind 'cascaded_pd' could not be built: KeyError: 'gains'"
    assert ["kind", "cascaded_pd"] in sec.find("table").rows()  # the generic listing follows
    # the rest of the report is there
    assert parse(html).find("section", id="comparison").find("table", cls="comparison")


def test_a_pd_variant_without_adaptive_terms_says_so(tmp_path):
    html = render_html(quick(tmp_path / "run", (PD,), adaptive=False))
    sec = section(html, "variant-pd")
    assert "No adaptive terms." in sec.text() and not sec.find_all("table", cls="gamma-analysis")


def test_a_variant_with_no_stage_says_so(tmp_path):
    run_dir = quick(tmp_path / "run", (PD,))
    import json

    res = json.loads((run_dir / "results.json").read_text())
    del res["stages"]["pd/gains"]
    res["stage_order"].remove("pd/gains")
    (run_dir / "results.json").write_text(json.dumps(res))
    sec = section(render_html(run_dir), "variant-pd")
    assert sec.find("p", cls="error").text() == "Stage pd/gains is not part of this run."
