"""The report section of kind ``nimc`` from a real (small) run of designs/bebop2_sil_study.toml."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.pipeline import load_design, parse_design, run
from workbench.report import render_html
from workbench.report._blocks import Table
from workbench.report.kinds import section_for
from workbench.runs import load_run

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "bebop2_sil_study.toml"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    raw = load_design(DESIGN).to_dict()
    raw["controllers"] = {
        k: v
        for k, v in raw["controllers"].items()
        if k in ("mil", "nested", "retuned", "nested_alg1")
    }
    raw["controllers"]["retuned"]["tuning"].update(iterations=1, population=1, duration=2.0)
    raw["scenarios"] = {"takeoff": raw["scenarios"]["takeoff"]}
    raw["scenarios"]["takeoff"]["initial_states"]["count"] = 1
    raw["scenarios"]["takeoff"]["duration"] = 4.0
    raw["report"] = {"formats": ["html"]}
    res = run(parse_design(raw), out=tmp_path_factory.mktemp("runs"))
    return load_run(res.run_dir)


def _tables(blocks):
    return {b.cls: b for b in blocks if isinstance(b, Table)}


def test_section_shows_the_papers_numbers(saved):
    assert section_for("nimc").__module__.endswith("kinds.nimc")
    t = _tables(section_for("nimc")(saved, "nested"))
    spectral = {r[0]: r for r in t["spectral"].rows}
    assert spectral["φ"][3] == "0.947" and spectral["φ"][5] == "1.050"
    assert spectral["ψ"][3] == "0.996" and spectral["ψ"][5] == "1.173"
    cons = t["constraints"].rows
    assert [round(r[1], 5) for r in cons[:2]] == [4.667, 2.78952]
    assert round(cons[2][1], 2) == 7.29 and cons[2][3] == 18.6
    assert "flights" in t and "vertical" in t


def test_mil_beside_sil_rows_and_the_tuning(saved):
    t = _tables(section_for("nimc")(saved, "mil"))
    fids = [r[1].value for r in t["flights"].rows]
    assert fids == ["MIL (ideal)", "SIL (realistic)"]
    ideal, real = t["flights"].rows
    assert float(ideal[3].value) > -4.905 and float(real[3].value) < -9.81
    (side,) = t["mil-sil"].rows
    assert side[0] == "takeoff" and side[1] > -4.905 and side[2] < -9.81
    assert side[5] == "0 of 1" and side[6].endswith("of 1")
    tt = _tables(section_for("nimc")(saved, "retuned"))
    assert "tuning" in tt and "tuning-cost" in tt


def test_algorithm1_beside_naive_clipping(saved):
    t = _tables(section_for("nimc")(saved, "nested_alg1"))
    rows = {(r[0], r[1]): r for r in t["clipping"].rows}
    assert set(rows) == {("takeoff", "ideal"), ("takeoff", "realistic")}
    # at ideal fidelity the mixer never clips: the two are the same flight
    assert rows[("takeoff", "ideal")][2] == rows[("takeoff", "ideal")][4]
    assert "clipping" not in _tables(section_for("nimc")(saved, "nested"))


def test_the_html_report_renders_without_section_errors(saved):
    html = render_html(saved)
    assert "could not be built" not in html
    assert "MIL beside SIL" in html and "Constraints (13)" in html
