"""The report gallery: run every shipped design and write the gallery page.

``python docs/_gallery.py OUT`` (``make docs``) runs each ``designs/*.toml`` with
``workbench run --out OUT/<design>`` and records each run's exit code in
``OUT/manifest.json``; ``docs/conf.py`` then writes ``gallery.md`` from that manifest and
copies ``OUT`` into the site (``html_extra_path``), so every report is one link away.

A design that takes long is run with fewer Monte-Carlo runs through
:func:`workbench.pipeline.with_changes` (``REDUCED`` below); the gallery page says so beside
its link. A design without a paragraph in ``SUMMARIES`` is still run and linked, with its own
one-line description and a note that no summary is written yet.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: one paragraph per shipped design: what its report shows
SUMMARIES = {
    "flagship": (
        "A Parrot Bebop 2 loses rotor 4, gives up yaw and spins about its body z axis "
        "(r̄ = m g d / k_r). The report shows the feasible spinning-hover trim with the "
        "highest rotor speed against its limit, the H∞ loop-shaping design on the reduced "
        "model (singular values of plant, shaped plant, target and loop; γ_min and γ), the "
        "certified order reduction with its Hankel singular values, the LMI and margin "
        "certificates, and the Monte-Carlo recovery from random body rates at ideal and "
        "realistic fidelity, with every requirement met."
    ),
    "crazyflie_wind_pd": (
        "A Crazyflie 2.1 in a constant wind force with Dryden turbulence, flown by a cascaded "
        "PD and by the same PD with Razinkova's adaptive terms, through a 1 m position step and "
        "a hold. The report shows the PD's static offset F/(m k_p) predicted and measured "
        "(0.167 m in x, 0.083 m in y), the γ analysis of the adaptive terms with its exact "
        "stability region, and the adaptive variant removing the offset to within 3 cm after "
        "10 s at both fidelities."
    ),
    "crazyflie_rotor_failure": (
        "The Crazyflie rotor-failure study with the real rotor limits. The report stops at the "
        "trim: holding the spinning hover on two rotors needs 2529 rad/s where 2500 rad/s are "
        "available (the largest mass that could hover this way is 29.3 g), so the run exits 1 "
        "and says why instead of designing a controller for an unreachable operating point."
    ),
    "crazyflie_rotor_failure_paper": (
        "The same study as the paper did it: no speed limits and rotors that can pull "
        "(reversible thrust), which fixed-pitch rotors cannot do; the report says so plainly. "
        "At ideal fidelity every requirement is met. Realistic fidelity keeps the physical "
        "zero-thrust floor, so the rotor opposite the lost one cannot pull and those "
        "requirements fail, and the reduced loop's coprime-factor margin b(G, K_r) = 0.007 "
        "is below the 0.01 asked: the run exits 1, and the report shows where and by how much."
    ),
    "bebop2_hover_hinf": (
        "H∞ loop shaping of the Bebop 2's altitude and attitude loops on the hover model with "
        "the motor lag and the sampling delay included: a PID-shaped target loop, a certified "
        "order reduction, the certificates, and a recovery, a climb and a yaw step flown at "
        "ideal and realistic fidelity."
    ),
    "bebop2_sil_study": (
        "The Bebop 2 software-in-the-loop study: a nonlinear internal-model controller tuned "
        "on the continuous, unsaturated model (model in the loop, ideal fidelity) and flown "
        "sampled, behind the motor lag, with rotor-speed and thrust clipping, noisy sensors "
        "and the as-built rotor geometry (realistic fidelity). The report compares the "
        "paper's gains, the nested saturation, the gains retuned at realistic fidelity, and "
        "naive against Algorithm 1 clipping, variant by variant at both fidelities."
    ),
    "octorotor_nf_vs_pid": (
        "The eight-rotor MAV with coaxial counter-rotating pairs: the interval type-2 "
        "fuzzy-neural adaptive attitude law with its projected adaptive law against the "
        "attitude PID, both with the same altitude hold, at the IMU's 50 Hz. The report shows "
        "the attitude responses of both, the projection and Lyapunov checks of the adaptive "
        "law along every flight, and the vehicle table with its placeholder values marked."
    ),
    "octorotor_nf_vs_pid_paper_pairs": (
        "The same comparison with the paper's mixer (co-rotating coaxial pairs), everything "
        "else as in `octorotor_nf_vs_pid`, so the two reports can be read side by side."
    ),
    "spherical_uav_nndob": (
        "The coaxial, flap-vectored spherical UAV: an outer loop on the Euler angles commands "
        "the rates and the inner law is the RBF neural-network disturbance observer in the "
        "paper's two forms (single integrator and NL-MIMO), against a PI baseline on the same "
        "outer loop; thrust and torques go to rotor speeds and flap angles by linearised "
        "inversion. The report compares attitude tracking and the observers' estimates."
    ),
    "crazyflie_table1": (
        "The Crazyflie wind study's Table I: a bang-bang flight along y = x to [5, 5, 0] in "
        "four constant-wind cases, the PD against PD + adaptive terms with the paper's γ and "
        "with the γ the workbench's analysis chooses, injected as torques and as "
        "accelerations, 30 s with the 20 m abort; the largest errors in flight and at the goal."
    ),
    "crazyflie_table2": (
        "Table II: a circular minimum-jerk trajectory with stops at the waypoints in four wind "
        "cases; the errors in flight and at the waypoints beside Table III, which cases need "
        "more thrust than the rotors have, and how the paper's γ lose control where the "
        "analysed γ does not."
    ),
    "bebop2_rotor_failure_wind": (
        "Rotor failure and wind together: the flagship's H∞ inner loop on the spinning Bebop 2 "
        "with an outer position loop commanding a world-fixed thrust direction, PD against "
        "PD + adaptive wind terms with γ chosen on the loop that includes the inner loop, "
        "against the inner loop alone, in 2 m/s wind with Dryden turbulence for 30 s."
    ),
    "flagship_campaign": (
        "The flagship over a Monte-Carlo campaign (10,000 flights in the design, 1,000 here): "
        "sampled inertia, rotor coefficients, wind, turbulence and noise, and the failure "
        "probability of each requirement with its Wilson and Clopper–Pearson intervals."
    ),
}

#: design -> dotted changes that keep the gallery build short (Monte-Carlo counts)
REDUCED: dict[str, dict] = {
    "octorotor_nf_vs_pid": {"scenarios.scatter.initial_states.count": 20},
    "octorotor_nf_vs_pid_paper_pairs": {"scenarios.scatter.initial_states.count": 20},
    "flagship_campaign": {"campaign.flights": 1000},
}


def designs() -> list[Path]:
    return sorted((ROOT / "designs").glob("*.toml"))


def build(out: Path) -> dict:
    import workbench.pipeline as pipeline
    import workbench.report as report
    from workbench.errors import WorkbenchError

    out.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for path in designs():
        name = path.stem
        design = pipeline.load_design(path)
        changes = REDUCED.get(name, {})
        if changes:
            design = pipeline.with_changes(design, changes)
        t0 = time.perf_counter()
        entry = {"description": design.description, "changes": changes}
        try:
            res = pipeline.run(
                design,
                out=out / name,
                finalize=lambda d: report.write_reports(d, ("html",)),
            )
        except WorkbenchError as err:  # bad input or a stage that could not compute
            entry["error"] = str(err).splitlines()[0]
        else:
            entry["exit_code"] = res.exit_code
            failed = [c.name for c in res.checks if not c.verdict]
            if failed:
                entry["error"] = f"{len(failed)} failed check(s), first: {failed[0]}"
            if res.run_dir is not None and (Path(res.run_dir) / "report.html").exists():
                entry["folder"] = str(Path(res.run_dir).relative_to(out))
        entry["seconds"] = round(time.perf_counter() - t0, 1)
        manifest[name] = entry
        print(f"gallery: {name} {entry.get('folder', 'no report')} {entry['seconds']} s")
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


def page(out: Path) -> str:
    """The gallery page (MyST) from the manifest in ``out``, or a note when not built."""
    lines = ["# Report gallery", ""]
    manifest_path = out / "manifest.json"
    if not manifest_path.exists():
        lines += [
            "This build of the site was made without the gallery (the test suite's quick",
            "build). `make docs` runs every shipped design and links its HTML report here.",
        ]
        return "\n".join(lines) + "\n"
    manifest = json.loads(manifest_path.read_text())
    lines += [
        "The HTML report of every design in `designs/`, produced by `make docs` with",
        "`workbench.pipeline.run` exactly as `workbench run designs/<name>.toml --out ...`",
        "writes it. Each report is self-contained: open it, or rerun the command to get the",
        "same numbers (the seed is the design's).",
        "",
    ]
    for name, entry in manifest.items():
        lines += [f"## {name}", ""]
        summary = SUMMARIES.get(name)
        if summary is None:
            summary = (
                f"{entry['description']} (No summary of this report is written yet; this is "
                "the design's own description.)"
            )
        lines += [summary, ""]
        if entry.get("changes"):
            ch = ", ".join(f"`{k} = {v}`" for k, v in entry["changes"].items())
            lines += [f"Run for the gallery with fewer Monte-Carlo runs than the file: {ch}.", ""]
        if "folder" in entry:
            href = f"gallery/{entry['folder']}/report.html"
            verdict = (
                "every requirement met"
                if entry.get("exit_code") == 0
                else f"the run exits with a failed check: {entry.get('error', 'see the report')}"
            )
            lines += [
                f'<a href="{href}">Open the report of <code>{name}</code></a> ({verdict}; '
                f"built in {entry['seconds']} s).",
                "",
            ]
        else:
            lines += [f"No report was written: {entry.get('error', 'unknown error')}.", ""]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    build(Path(sys.argv[1]))
