"""The README's notebook snippet runs as printed and does what its comments say."""

import pathlib
import re

import numpy as np

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_snippet_runs_and_its_claims_hold():
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python snippet"
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    # the numbers its comments quote
    assert abs(ns["rf"].r_bar + 54.55) < 0.01
    assert "feasible" in ns["rf"].trim.feasibility.explanation
    # the Crazyflie line: Python unbinds `err` after its except block, so raise it once more
    import workbench as wb

    try:
        wb.linearize.trim("crazyflie21", failed_rotor=4)
        raise AssertionError("the Crazyflie's spinning hover should be infeasible")
    except wb.errors.InfeasibleTrim as err:
        msg = str(err)
    assert "2529 rad/s" in msg and "2500 rad/s" in msg and "29.3 g" in msg
    # the reduced controller is smaller than the full one and flies every start
    assert ns["table"].chosen_order < ns["design"].order
    res = ns["res"]
    assert all(o.value == "ok" for o in res.outcome)
    assert np.degrees(np.abs(res.euler()[:, -1, :2]).max()) < 2.0


def test_readme_design_file_example_is_a_valid_design_that_flies(tmp_path):
    """The README's TOML example is a schema-2 design; a shortened copy runs end to end."""
    import tomllib

    from workbench.pipeline import parse_design, run, with_changes

    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no design-file example"
    d = parse_design(tomllib.loads(blocks[0]), file="README.md")
    assert set(d.controllers) == {"pd", "adaptive"} and set(d.scenarios) == {"hold"}
    quick = with_changes(d, {"scenarios.hold.initial_states.count": 2})
    res = run(quick, out=tmp_path)
    # the adaptive variant holds the position in the wind force; the requirement says so
    checks = [c for c in res.checks if c.kind == "requirement"]
    assert checks and all(c.verdict for c in checks), checks
