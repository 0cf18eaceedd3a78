"""Every example notebook runs top to bottom on the venv's python and plots inline.

Each notebook in ``examples/`` is picked up by the glob below, so a new study's notebook is
executed by the suite as soon as it lands. Every one must run without an error output and
show at least one figure; the notebooks listed in ``EXPECT`` are also checked for what their
text must (and must not) contain.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "examples").glob("*.ipynb"))

# notebook -> (strings its printed text must contain, strings it must not, least figures)
EXPECT = {
    "rotor_failure": (
        ("flagship", "γ_min", "pass [    ideal]", "pass [realistic]"),
        ("FAIL",),
        5,  # pole map, σ plot, HSVs, envelopes, rotor speeds
    ),
    "crazyflie_wind": (
        (
            "crazyflie_wind_pd",
            "inside the stable region",
            "pass [adaptive/hold/realistic] max_position_error",
            "pass [      pd/hold/realistic] static offset in x",
            "Table II γ = 0.0157, 0.018, 0.5",
            "table2_case2     0.0157   False",
            "table1_case2      0.004   True",
        ),
        ("FAIL",),
        4,  # pole map, γ sweep, error envelopes (step, hold), worst run (x, y)
    ),
    "bebop2_sil": (
        (
            "bebop2_sil_study",
            "pass [        mil/takeoff/realistic] u_z < −2 m g runaway, as the paper reports",
            "pass [     nested/takeoff/realistic] no u_z < −2 m g runaway",
            "min u_z -2818 N, |z| 123 m",
            "Algorithm 1 gives acceptable flights",
        ),
        ("FAIL",),
        4,  # pole map, spectral radii, altitude (ideal, realistic), rotor speeds
    ),
    "octorotor_it2fnn": (
        (
            "octorotor_nf_vs_pid",
            "pass [ nf/stabilise/    ideal] Lyapunov (28): V(t) ≤ V(0)",
            "FAIL [ nf/gusts    /realistic] Lyapunov (28): V(t) ≤ V(0)",  # the study's finding
            "IT2-FNN 1.26 s, PID 2.34 s",
            "≤ 0.12 rad, IT2-FNN better",
        ),
        ("FAIL [pid", "max_abs_roll_pitch: 0.1"),
        4,  # pole map, Euler angles, weights and V(t), gust tilt
    ),
    "spherical_uav_nndob": (
        (
            "spherical_uav_nndob",
            "pass [nndob_si/disturbance /    ideal] disturbance estimate follows the applied torque",
            "V is non-increasing",
            "±0.4°      4.22, 2.16, 3.55°",
            "±2°        5.23, 4.42, 4.94°",
            "authority at hover 0.0188 N m < 0.02 N m",
        ),
        ("FAIL", "nndob_si/fault_within/realistic: did NOT"),
        5,  # pole map, V₂ and Fig. 4, roll errors, torque estimate, yaw error after the fault
    ),
}


def test_every_notebook_is_found():
    assert {nb.stem for nb in NOTEBOOKS} >= set(EXPECT)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[nb.stem for nb in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    # the "python3" kernel spec calls `python`: make that the interpreter running the tests
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb,
        kernel_name="python3",
        timeout=600,
        resources={"metadata": {"path": str(path.parent)}},
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    images = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.data]
    must, must_not, least_figures = EXPECT.get(path.stem, ((), (), 1))
    for s in must:
        assert s in text, s
    for s in must_not:
        assert s not in text, s
    assert len(images) >= least_figures
