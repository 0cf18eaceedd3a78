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
