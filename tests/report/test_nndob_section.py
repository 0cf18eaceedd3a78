"""Report section of the spherical-UAV attitude variants (kinds nndob and pi), from a real run
folder of a shortened designs/spherical_uav_nndob.toml."""

import tomllib
from pathlib import Path

import pytest

from workbench.pipeline import parse_design, run
from workbench.report._blocks import Figure, Note, Table
from workbench.report.kinds import nndob as section_module
from workbench.runs import load_run

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "spherical_uav_nndob.toml"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    raw = tomllib.loads(DESIGN.read_text())
    raw["scenarios"] = {k: {**raw["scenarios"][k], "duration": 13.0} for k in ("fault",)}
    raw["simulation"]["fidelity"] = ["ideal"]
    d = parse_design(raw, name="small_nndob")
    res = run(d, out=tmp_path_factory.mktemp("runs"))
    return load_run(res.run_dir)


def test_the_section_says_what_breaks(saved):
    blocks = section_module.section(saved, "nndob_si")
    notes = [str(b.text) for b in blocks if isinstance(b, Note)]
    # the 0.02 N m yaw step is above the 18.8 mN m the rotors give at hover
    assert any("yaw torque reaches 20.0 mN m" in n and "18.8 mN m" in n for n in notes)
    assert any(
        "PI baseline" in n and "psi loop is unstable with the actuator lag" in n for n in notes
    )
    tables = {b.cls: b for b in blocks if isinstance(b, Table)}
    assert len(tables["attitude-comparison"].rows) == 3  # three variants, one scenario, ideal
    figs = {b.id: b for b in blocks if isinstance(b, Figure)}
    assert {"attitude-errors-fault", "disturbance-estimate-fault", "nndob_si-fig4"} <= set(figs)
    for f in figs.values():  # every figure draws from the saved arrays
        assert all(k in saved.arrays for k in f.needs), f.id
        f.draw()
    # the other variants point to the comparison instead of repeating it
    other = section_module.section(saved, "pi")
    assert any(isinstance(b, Note) and "nndob_si" in str(b.text) for b in other)
