"""Helpers of the pipeline and CLI tests: small real designs and stand-in stages.

``shortened(name, ...)``
    A design of ``designs/`` with fewer Monte-Carlo runs (and, when asked, a shorter
    flight: the requirements' ``after`` times scale with it), HTML only.
``TOY``
    A small real design (Crazyflie hover, a PD and a PID variant, one 1 s scenario,
    two runs): the real stages in a few seconds.
``standin_stages(...)``
    Stand-in stages for the runner on its own: tiny results in microseconds, with
    switches for a failed check, a stage that raises and an interrupt.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import ModelError, NumericalError
from workbench.pipeline import Stage, load_design, parse_design, with_changes
from workbench.results import Check, Result, live

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = ROOT / "designs"
DESIGN_FILES = sorted(DESIGNS.glob("*.toml"))


def real(name: str):
    """The design ``designs/<name>.toml`` as it is."""
    return load_design(DESIGNS / f"{name}.toml")


def shortened(
    name: str,
    *,
    count: int | None = None,
    duration: float | None = None,
    fidelity: tuple | None = None,
    max_duration: float | None = None,
    **changes,
):
    """``designs/<name>.toml`` with a smaller campaign, HTML only.

    ``count`` replaces every scenario's ``initial_states.count``; ``duration`` every
    scenario's duration, and every requirement's ``after`` is scaled by the ratio (all
    scenarios of the designs that are shortened this way have one duration);
    ``max_duration`` caps every scenario's duration instead (for tests that look at the
    report, not at the verdicts), each requirement's ``after`` then at most half its
    shortest scenario;
    ``fidelity`` replaces ``simulation.fidelity`` and every requirement's fidelity.
    ``changes`` are further dotted keys (``with_changes``).
    """
    d = real(name)
    ch: dict = {"report.formats": ["html"]}
    reqs = [r.to_plain() for r in d.requirements]
    for s, _sc in d.scenarios.items():
        if count is not None:
            ch[f"scenarios.{s}.initial_states.count"] = count
        if duration is not None:
            ch[f"scenarios.{s}.duration"] = duration
        elif max_duration is not None:
            ch[f"scenarios.{s}.duration"] = min(_sc.duration, max_duration)
    if duration is not None:
        (old,) = {sc.duration for sc in d.scenarios.values()}
        for r in reqs:
            r["after"] = r["after"] * duration / old
    elif max_duration is not None:
        for r in reqs:
            short = min(
                min(d.scenarios[s].duration, max_duration) for s in r["scenarios"] or d.scenarios
            )
            r["after"] = min(r["after"], short / 2)
    if fidelity is not None:
        ch["simulation.fidelity"] = list(fidelity)
        for r in reqs:
            r["fidelity"] = list(fidelity)
    if d.campaign is not None:  # a [campaign]: a few chunks of `count` flights
        if count is not None:
            ch["campaign.flights"], ch["campaign.chunk"] = 4 * count, 2 * count
        if fidelity is not None:
            keep = [f for f in d.campaign.fidelity if f in fidelity]
            ch["campaign.fidelity"] = keep or list(fidelity)
    ch["requirements"] = reqs
    ch.update(changes)
    return with_changes(d, ch)


TOY = """\
schema_version = 2
name = "toy"
description = "Crazyflie 2.1 at hover, PD against PID (a small real design for the tests)"

[vehicle]
preset = "crazyflie21"

[model]
kind = "hover"

[controllers.pd]
kind = "cascaded_pd"
label = "PD"

[controllers.pid]
kind = "pid"
label = "PID"

[simulation]
physics_hz = 1000.0
seed = 3

[scenarios.hold]
label = "hold"
duration = 1.0

[scenarios.hold.initial_states]
count = 2
attitude = 0.05
rates = 0.2

[[requirements]]
metric = "max_abs_roll_pitch"
max = {tilt}

[[requirements]]
metric = "diverged_fraction"
max = 0.0

[report]
formats = ["html"]
"""
#: Initial roll and pitch are within ±0.05 rad; the PD and PID bring them back, so the
#: largest tilt of the flight is 0.05 rad at most and a limit of 0.001 rad must fail.
TOY_TILT_OK, TOY_TILT_FAIL = 0.2, 0.001


def toy_text(tilt: float = TOY_TILT_OK) -> str:
    return TOY.format(tilt=tilt)


def toy_file(folder: Path, tilt: float = TOY_TILT_OK, name: str = "toy.toml") -> Path:
    p = Path(folder) / name
    p.write_text(toy_text(tilt), encoding="utf-8")
    return p


def toy(tilt: float = TOY_TILT_OK):
    import tomllib

    return parse_design(tomllib.loads(toy_text(tilt)), file="toy.toml")


# ------------------------------------------------------------------ stand-in stages


@dataclass(frozen=True, eq=False)
class Toy(Result):
    """A stand-in stage result: a number, an array, its checks."""

    stage: str
    value: float
    data: np.ndarray
    check_list: tuple = live(())


STANDIN_IDS = ("vehicle", "model", "pd/gains", "verification")


def _check(name, kind, verdict, **kw):
    return Check(name, kind, verdict, 0.5 if verdict else 2.0, 1.0, "", "<=", **kw)


def standin_stages(
    *, feasible=True, certificate=True, requirement=True, fail=None, error=None, interrupt=None
):
    """The stand-in pipeline vehicle → model → pd/gains → verification.

    fail : stage id that raises ``error`` (default a NumericalError);
    interrupt : stage id that raises KeyboardInterrupt.
    """

    def vehicle():
        return Toy("vehicle", 1.0, np.arange(3.0))

    def model(vehicle):
        assert vehicle.stage == "vehicle"
        return Toy(
            "model",
            2.0,
            np.array([-1.0 + 2.0j, -1.0 - 2.0j]),
            (_check("trim within the rotor-speed limits", "feasibility", feasible),),
        )

    def gains(vehicle, model):
        assert (vehicle.stage, model.stage) == ("vehicle", "model")
        return Toy(
            "pd/gains",
            3.0,
            np.eye(2),
            (_check("a certificate", "certificate", certificate, variant="pd"),),
        )

    def verification(vehicle, model, gains):
        assert gains.stage == "pd/gains"
        return Toy(
            "verification",
            4.0,
            np.linspace(0.0, 1.0, 5),
            tuple(
                _check(
                    "max_abs_roll_pitch",
                    "requirement",
                    requirement,
                    fidelity=f,
                    variant="pd",
                    scenario="hold",
                )
                for f in ("ideal", "realistic")
            ),
        )

    spec = {
        "vehicle": (vehicle, (), ()),
        "model": (model, ("vehicle",), ()),
        "pd/gains": (gains, ("vehicle", "model"), ()),
        "verification": (
            verification,
            ("vehicle", "model", "pd/gains"),
            ("vehicle", "model", "gains"),
        ),
    }
    out = []
    for sid, (fn, needs, args) in spec.items():
        if sid == fail:
            exc = (
                error
                if error is not None
                else NumericalError(f"{sid}: stand-in failure (residual 1e3)")
            )

            def fn(_exc=exc, **kw):
                raise _exc
        elif sid == interrupt:

            def fn(**kw):
                raise KeyboardInterrupt

        out.append(Stage(sid, fn, needs, f"stand-in {sid}", args))
    return out


__all__ = [
    "ROOT",
    "DESIGNS",
    "DESIGN_FILES",
    "real",
    "shortened",
    "toy",
    "toy_text",
    "toy_file",
    "TOY_TILT_OK",
    "TOY_TILT_FAIL",
    "Toy",
    "STANDIN_IDS",
    "standin_stages",
    "ModelError",
]
