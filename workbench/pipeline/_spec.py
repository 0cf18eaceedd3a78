"""Design files (schema version 2): TOML -> a frozen, validated :class:`Design`.

A design file states the vehicle, the plant model the controllers are designed on,
one or more named controller **variants** (``[controllers.<name>]``, each with a
``kind`` from the registry of :mod:`workbench.pipeline.kinds`), the simulation
settings, one or more named **scenarios** (``[scenarios.<name>]``: initial states,
reference, wind, disturbances, timed faults), the requirements and the report.
Every variant flies every scenario at every fidelity with the same seeds.

The models are pydantic v2 (frozen, unknown keys refused, discriminated unions on
``kind``); :func:`json_schema` exports their JSON Schema (``designs/schema.json``)
and :func:`schema_markdown` the reference of ``designs/README.md``.  Every error
names the file, the dotted key, the value and what was expected, with a
did-you-mean for a misspelt key, all at once (:class:`DesignErrors`, exit code 2).
"""

from __future__ import annotations

import difflib
import functools
import hashlib
import json
import operator
import os
import tomllib
from pathlib import Path
from types import MappingProxyType, UnionType
from typing import Annotated, Any, Literal, Union

import tomli_w
from pydantic import Field, ValidationError, field_serializer, model_validator

from ..errors import SpecError
from ._base import Bool, Int, Name, Num, Spec, Str, field, rationale_field
from ._campaign import CampaignSpec, campaign_cross_errors, campaign_flights, campaign_steps
from ._kinds import all_kinds

__all__ = [
    "SCHEMA_VERSION",
    "METRICS",
    "Design",
    "VehicleSpec",
    "ModelSpec",
    "SimulationSpec",
    "NoiseSpec",
    "ScenarioSpec",
    "InitialStatesSpec",
    "WindSpec",
    "ReferenceSpec",
    "DisturbanceSpec",
    "FaultSpec",
    "RequirementSpec",
    "ReportSpec",
    "DesignErrors",
    "load_design",
    "parse_design",
    "design_to_toml",
    "design_hash",
    "with_seed",
    "with_changes",
    "json_schema",
    "schema_markdown",
    "FIDELITIES",
    "estimate_cost",
    "COST_BUDGET",
]

SCHEMA_VERSION = 2
#: A scenario lasts at least this many physics steps.
MIN_STEPS = 10
#: Design files larger than this are refused before parsing, bytes.
MAX_FILE_BYTES = 1 << 20
#: Arrays and inline tables nested deeper than this are refused before parsing.
MAX_NESTING = 32
FIDELITIES = ("ideal", "realistic")
Fid = Literal["ideal", "realistic"]
Vec3 = tuple[Num, Num, Num]

#: Requirement metrics: name -> (unit, meaning).  Each is evaluated per flight (variant,
#: scenario, fidelity) over every Monte-Carlo run and every time t >= ``after``; the
#: worst run counts.
METRICS = {
    "max_abs_roll_pitch": ("rad", "largest |φ| or |θ| (ZYX Euler angles)"),
    "max_yaw_rate_error": (
        "rad/s",
        "largest |r − r̄| (body yaw rate minus the spin rate of the plant flown, its own "
        "spinning equilibrium; r̄ = 0 at hover)",
    ),
    "max_yaw_error": ("rad", "largest |ψ − ψ_ref| (wrapped to [0, π])"),
    "max_altitude_error": (
        "m",
        "largest |z − z_ref| (z_ref: the reference altitude, or z(0) "
        "when the reference holds the start)",
    ),
    "max_position_error": ("m", "largest ‖p − p_ref‖ (position minus the reference)"),
    "final_position_error": ("m", "‖p − p_ref‖ at the end of the flight"),
    "rms_position_error": ("m", "root mean square of ‖p − p_ref‖ over t >= after"),
    "max_saturation_time": (
        "s",
        "total time during which a working rotor is commanded at one of its speed limits: "
        "the zero floor or the top speed (a lost rotor does not count)",
    ),
    "yaw_rate_error_trend": (
        "rad/s²",
        "slope of the running 1 s maximum of |r − r̄| over the last third of the flight "
        "(least squares): > 0 while the error still grows",
    ),
    "altitude_error_trend": (
        "m/s",
        "slope of the running 1 s maximum of |z − z_ref| over the last third of the flight "
        "(least squares): > 0 while the altitude still drifts away",
    ),
    "diverged_fraction": ("-", "fraction of runs that left the simulator's validity bounds"),
    "attitude_settling_time": (
        "s",
        "time after which the attitude error ‖(φ, θ, ψ − ψ_ref)‖ stays within 2° (0.0349 rad)",
    ),
    "attitude_overshoot": (
        "rad",
        "largest excursion of φ, θ or ψ − ψ_ref past zero, against the sign it started with",
    ),
    "attitude_ise": ("rad² s", "∫‖(φ, θ, ψ − ψ_ref)‖² dt over t >= after"),
    "max_rotor_command": ("rad/s", "largest commanded rotor speed"),
}

CHANGES_FROM_V1 = (
    "got 1; expected 2. Version 2 makes a design variants and scenarios: "
    "[synthesis], [reduction], [certificates] and [controller] move into a controller variant "
    '[controllers.<name>] with kind = "hinf_loopsyn" (as its [..synthesis], [..reduction], '
    "[..certificates] and [..inner_loop]; verification.controller_hz becomes its rate_hz); "
    "[verification] splits into [simulation] (physics_hz, fidelity, delay, seed, noise) and one "
    "or more [scenarios.<name>] (duration, initial_states, wind, faults); "
    "[[verification.requirements]] becomes top-level [[requirements]] (optionally per variant and "
    "scenario). See designs/README.md and designs/flagship.toml"
)


class DesignErrors(SpecError):
    """Every error found in one design file.

    Attributes
    ----------
    errors : list of SpecError
        One per problem, each naming the file and the dotted key.
    """

    def __init__(self, errors: list[SpecError], file: str | None = None):
        self.errors = list(errors)
        first = self.errors[0] if self.errors else SpecError("", "no errors")
        super().__init__(first.path, first.msg, file=file)
        self.args = ("\n".join(str(e) for e in self.errors),)

    def __str__(self) -> str:
        return "\n".join(str(e) for e in self.errors)


# ------------------------------------------------------------------ common sections


class VehicleSpec(Spec):
    """The vehicle: a preset of :mod:`workbench.vehicles` plus overrides.

    Examples
    --------
    >>> from workbench.pipeline import VehicleSpec
    >>> VehicleSpec(preset="crazyflie21", overrides={"mass": 0.029}).overrides["mass"]
    0.029
    """

    rationale: Str | None = rationale_field()
    preset: Str = field(doc="preset name (see `workbench list`)")
    overrides: dict[Str, Num | Str | list[Num] | None] = field(
        {},
        doc="Vehicle fields to change, e.g. `mass = 0.028` (SI units); checked by the "
        "vehicles room",
    )
    reversible_rotors: Bool = field(
        False,
        doc="true: at ideal fidelity the simulated rotors can pull (thrust k_f Ω|Ω|, "
        "negative speeds allowed) — physically impossible for fixed-pitch rotors; "
        "realistic fidelity keeps the zero-thrust floor",
    )

    @model_validator(mode="after")
    def _freeze(self):
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))
        return self

    @field_serializer("overrides", mode="wrap")
    def _table(self, v, handler):
        return handler(dict(v))


class ModelSpec(Spec):
    """The plant model the controllers are designed on.

    Examples
    --------
    >>> from workbench.pipeline import ModelSpec
    >>> m = ModelSpec(kind="rotor_failure", failed_rotor=4)
    >>> m.kind, m.failed_rotor, m.ignore_limits, m.actuator
    ('rotor_failure', 4, False, False)
    """

    rationale: Str | None = rationale_field()
    kind: Literal["hover", "rotor_failure"] = field(
        doc="`hover`: the hover linearisation (position, velocity, attitude, rates); "
        "`rotor_failure`: the reduced spinning-hover model (A_r, B_r) after a rotor loss"
    )
    failed_rotor: Int | None = field(
        None, ge=1, doc="1-based index of the lost rotor (rotor_failure only)"
    )
    ignore_limits: Bool = field(
        False,
        doc="design and verify without rotor-speed limits (as a paper did); the report says so",
    )
    actuator: Bool = field(
        False,
        doc="design on the plant in series with, on each input, the "
        "rotors' motor lag 1/(τ_m s + 1) and a first-order Padé "
        "approximation of 1.5 controller samples of delay (ZOH "
        "plus one sample of computation delay)",
    )
    geometry: Literal["nominal", "sil"] = field(
        "nominal",
        doc="rotor set of the design plant (rotor_failure only): `nominal`, or `sil`, the "
        "vehicle's as-built rotors (its `sil_rotors`), which the realistic fidelity flies; "
        "their spinning hover has its own trim and spin rate r̄",
    )

    @model_validator(mode="after")
    def _rotor(self):
        if self.kind == "rotor_failure" and self.failed_rotor is None:
            raise ValueError(
                "failed_rotor: missing; expected the 1-based index of the lost "
                "rotor when kind = 'rotor_failure'"
            )
        if self.kind == "hover" and self.failed_rotor is not None:
            raise ValueError(
                f"failed_rotor: got {self.failed_rotor}; a hover model has no "
                f"lost rotor (use a scenario fault for a rotor loss in flight)"
            )
        if self.kind == "hover" and self.geometry != "nominal":
            raise ValueError(
                f"geometry: got {self.geometry!r}; only a rotor_failure model is designed "
                f"on the as-built rotors"
            )
        return self


class NoiseSpec(Spec):
    """Sensor noise (realistic fidelity only), standard deviations.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> design.simulation.noise.attitude, design.simulation.noise.rates  # rad, rad/s
    (0.002, 0.01)
    """

    attitude: Num = field(0.0, ge=0, unit="rad", doc="on the attitude")
    rates: Num = field(0.0, ge=0, unit="rad/s", doc="on the body rates")
    position: Num = field(1e-3, ge=0, unit="m", doc="on the position (default: motion capture)")
    velocity: Num = field(1e-2, ge=0, unit="m/s", doc="on the velocity estimate")


class SimulationSpec(Spec):
    """Settings every flight shares.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> design.simulation.physics_hz, design.simulation.fidelity, design.simulation.seed
    (1000.0, ('ideal', 'realistic'), 1)
    """

    rationale: Str | None = rationale_field()
    physics_hz: Num = field(2000.0, ge=10, le=100000, unit="Hz", doc="physics (RK4) rate")
    log_hz: Num = field(
        200.0, ge=1, le=100000, unit="Hz", doc="logging rate (histories in the run folder)"
    )
    fidelity: tuple[Fid, ...] = field(
        FIDELITIES, min_length=1, doc="fidelity levels every variant flies"
    )
    delay: Bool = field(True, doc="one-sample computation delay at realistic fidelity")
    seed: Int = field(
        0, ge=0, doc="random seed (`--seed` overrides it); the same for every variant"
    )
    noise: NoiseSpec = field(NoiseSpec, doc="sensor noise at realistic fidelity")
    box: Num = field(
        100.0,
        gt=0,
        unit="m",
        doc="half-width of the validity box about the origin: a vehicle that leaves it is "
        "stopped (an attitude-only loop lets the position drift)",
    )
    box_centre: Literal["origin", "goal"] = field(
        "origin",
        doc="centre of the validity box: the origin, or each scenario's goal (where its "
        "reference ends), so that `box = 20` aborts a run more than 20 m (per axis) from "
        "the goal and counts it as lost control",
    )


class InitialStatesSpec(Spec):
    """Random initial states about the trim (seeded; the same for every variant).

    Examples
    --------
    >>> from workbench.pipeline import InitialStatesSpec
    >>> s = InitialStatesSpec(count=20, attitude=0.02)
    >>> s.count, s.distribution, s.attitude, s.position
    (20, 'uniform', 0.02, 0.0)
    """

    count: Int = field(100, ge=1, le=100000, doc="Monte-Carlo runs per flight")
    distribution: Literal["uniform", "normal"] = field(
        "uniform", doc="uniform on [−a, a] or normal with standard deviation a"
    )
    attitude: Num = field(0.0, ge=0, unit="rad", doc="a for roll and pitch")
    rates: Num = field(0.0, ge=0, unit="rad/s", doc="a for p and q")
    yaw_rate: Num = field(0.0, ge=0, unit="rad/s", doc="a for r about its trim value r̄")
    position: Num = field(0.0, ge=0, unit="m", doc="a for each position component")
    velocity: Num = field(0.0, ge=0, unit="m/s", doc="a for each velocity component")
    euler: Vec3 = field(
        (0.0, 0.0, 0.0),
        unit="rad",
        doc="fixed ZYX Euler angles (φ, θ, ψ) every run starts from; the drawn roll and "
        "pitch are added to φ and θ",
    )


class WindSpec(Spec):
    """Wind at every fidelity.

    Examples
    --------
    >>> from workbench.pipeline import WindSpec
    >>> w = WindSpec(force=(0.02, 0.01, 0.0), turbulence=0.3)
    >>> w.force, w.mean, w.turbulence
    ((0.02, 0.01, 0.0), (0.0, 0.0, 0.0), 0.3)
    """

    rationale: Str | None = rationale_field()
    mean: Vec3 = field(
        (0.0, 0.0, 0.0),
        unit="m/s",
        doc="mean wind velocity, world frame (acts through translational drag)",
    )
    turbulence: Num = field(0.0, ge=0, unit="m/s", doc="Dryden gust intensity σ")
    force: Vec3 = field((0.0, 0.0, 0.0), unit="N", doc="constant wind force, world frame")


class HoldReference(Spec):
    """Hold the start position (and yaw 0)."""

    kind: Literal["hold"] = "hold"
    position: Vec3 | None = field(
        None, unit="m", doc="position to hold; omitted: the trim position"
    )
    yaw: Num = field(0.0, unit="rad", doc="yaw to hold")


class StepReference(Spec):
    """A position (and yaw) step at a given time."""

    kind: Literal["step"] = "step"
    start: Vec3 = field((0.0, 0.0, 0.0), unit="m", doc="position before the step (the start)")
    target: Vec3 = field(unit="m", doc="position after the step")
    at: Num = field(0.0, ge=0, unit="s", doc="time of the step")
    yaw: Num = field(0.0, unit="rad", doc="yaw after the step")


class ScheduleReference(Spec):
    """Piecewise-constant positions and yaws: each holds from its time on."""

    kind: Literal["schedule"] = "schedule"
    times: tuple[Num, ...] = field(
        unit="s", min_length=1, doc="start time of each entry, increasing; the first is 0"
    )
    positions: tuple[Vec3, ...] = field(unit="m", min_length=1, doc="position of each entry")
    yaws: tuple[Num, ...] | None = field(None, unit="rad", doc="yaw of each entry (default 0)")

    @model_validator(mode="after")
    def _lengths(self):
        _check_times(self.times, len(self.positions), "positions")
        if self.yaws is not None and len(self.yaws) != len(self.times):
            raise ValueError(
                f"yaws: got {len(self.yaws)} values; expected {len(self.times)} (one per time)"
            )
        return self


class WaypointsReference(Spec):
    """Straight lines at constant speed between waypoints, held at the last."""

    kind: Literal["waypoints"] = "waypoints"
    points: tuple[Vec3, ...] = field(unit="m", min_length=2, doc="waypoints, the first the start")
    durations: tuple[Num, ...] = field(unit="s", doc="time of each leg (one fewer than points)")

    @model_validator(mode="after")
    def _lengths(self):
        _check_legs(self.points, self.durations)
        return self


class MinJerkReference(Spec):
    """Minimum-jerk legs between waypoints, at rest at each, with optional stops."""

    kind: Literal["min_jerk"] = "min_jerk"
    points: tuple[Vec3, ...] = field(unit="m", min_length=2, doc="waypoints, the first the start")
    durations: tuple[Num, ...] = field(unit="s", doc="time of each leg (one fewer than points)")
    stop: Num = field(0.0, ge=0, unit="s", doc="rest at each intermediate waypoint")

    @model_validator(mode="after")
    def _lengths(self):
        _check_legs(self.points, self.durations)
        return self


class BangBangReference(Spec):
    """A straight rest-to-rest line: full acceleration to halfway, then full deceleration.

    The "linear bang-bang trajectory" of "Adaptive Control of Quadrotor Susceptible to
    Disturbance and Rotor Failure" (the Crazyflie wind study): from ``start`` to
    ``target`` (default the line y = x to [5, 5, 0]) with a constant acceleration
    ``acceleration`` along the line for the first half of the distance and the same
    deceleration for the second, at rest at both ends, then held.  Give the
    acceleration or the duration (T = 2 √(D/a) for a distance D); neither: 1 m/s².
    """

    kind: Literal["bang_bang"] = "bang_bang"
    start: Vec3 = field((0.0, 0.0, 0.0), unit="m", doc="position at rest before the move")
    target: Vec3 = field((5.0, 5.0, 0.0), unit="m", doc="position at rest after the move")
    acceleration: Num | None = field(
        None, gt=0, unit="m/s²", doc="acceleration along the line (default 1 m/s²)"
    )
    duration: Num | None = field(
        None, gt=0, unit="s", doc="time of the move (instead of the acceleration)"
    )
    at: Num = field(0.0, ge=0, unit="s", doc="start time of the move")
    yaw: Num = field(0.0, unit="rad", doc="yaw held throughout")

    @model_validator(mode="after")
    def _one_of(self):
        if self.acceleration is not None and self.duration is not None:
            raise ValueError(
                f"acceleration and duration: got both ({self.acceleration}, {self.duration}); "
                "expected one of them (the other follows from the distance)"
            )
        if all(a == b for a, b in zip(self.start, self.target)):
            raise ValueError(f"target: got {list(self.target)}; expected a point != start")
        return self


class CircleReference(Spec):
    """Minimum-jerk legs along a circle, at rest at each waypoint, with dwell times.

    The "circular minimum-jerk trajectory with stops at waypoints" of the Crazyflie wind
    study.  The angle on the circle follows a rest-to-rest minimum-jerk profile between
    consecutive waypoint angles, so the path stays on the circle and the vehicle stops at
    each waypoint for ``dwell`` s.  The study gives no radius, waypoints or timing; the
    defaults (radius 2 m about the origin in the plane z = 0, waypoints every 90° starting
    and ending at angle 0, 5 s legs, 2 s dwell: 26 s in a 30 s window) are the
    workbench's choice.
    """

    kind: Literal["circle"] = "circle"
    centre: Vec3 = field((0.0, 0.0, 0.0), unit="m", doc="centre of the circle")
    radius: Num = field(2.0, gt=0, unit="m", doc="radius, in the horizontal plane")
    angles: tuple[Num, ...] = field(
        (0.0, 90.0, 180.0, 270.0, 360.0),
        unit="deg",
        min_length=2,
        doc="waypoint angles from +x towards +y, the first the start",
    )
    durations: tuple[Num, ...] | Num = field(
        5.0, unit="s", doc="time of each leg (one for all, or one per leg)"
    )
    dwell: Num = field(2.0, ge=0, unit="s", doc="rest at each intermediate waypoint")
    yaw: Num = field(0.0, unit="rad", doc="yaw held throughout")

    @model_validator(mode="after")
    def _legs(self):
        if not isinstance(self.durations, tuple):
            if self.durations <= 0:
                raise ValueError(f"durations: got {self.durations}; expected > 0 s")
            return self
        _check_legs(self.angles, self.durations)
        return self


def _check_times(times, n, what):
    if len(times) != n:
        raise ValueError(f"times: got {len(times)} values; expected {n} (one per {what[:-1]})")
    if times[0] != 0 or any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f"times: got {list(times)}; expected increasing times starting at 0")


def _check_legs(points, durations):
    if len(durations) != len(points) - 1:
        raise ValueError(
            f"durations: got {len(durations)} values; expected {len(points) - 1} "
            f"(one per leg between {len(points)} points)"
        )
    if any(d <= 0 for d in durations):
        raise ValueError(f"durations: got {list(durations)}; expected every leg > 0 s")


class AttitudeReference(Spec):
    """Piecewise-constant Euler-angle commands (φ_C, θ_C, ψ_C), each held from its time on.

    For attitude-only loops (the spherical-UAV study); the position reference holds the
    start, and the reference vector carries φ_C, θ_C after the 11 usual entries.
    """

    kind: Literal["attitude"] = "attitude"
    times: tuple[Num, ...] = field(
        unit="s", min_length=1, doc="start time of each entry, increasing; the first is 0"
    )
    roll: tuple[Num, ...] = field(unit="rad", doc="φ_C of each entry")
    pitch: tuple[Num, ...] = field(unit="rad", doc="θ_C of each entry")
    yaw: tuple[Num, ...] = field(unit="rad", doc="ψ_C of each entry")

    @model_validator(mode="after")
    def _lengths(self):
        for name in ("roll", "pitch", "yaw"):
            _check_times(self.times, len(getattr(self, name)), name + "s")
        return self


ReferenceSpec = Annotated[
    HoldReference
    | StepReference
    | ScheduleReference
    | WaypointsReference
    | MinJerkReference
    | BangBangReference
    | CircleReference
    | AttitudeReference,
    Field(discriminator="kind"),
]


class ProfileDisturbance(Spec):
    """A force or torque as a function of time: offset + amplitude sin(2π f (t − start))."""

    kind: Literal["force", "torque"] = field(
        doc="`force`: world-frame force on the body, N; `torque`: body torque, N m"
    )
    offset: Vec3 = field((0.0, 0.0, 0.0), unit="N or N m", doc="constant part")
    amplitude: Vec3 = field((0.0, 0.0, 0.0), unit="N or N m", doc="sinusoid amplitude")
    frequency: Num = field(0.0, ge=0, unit="Hz", doc="sinusoid frequency")
    start: Num = field(0.0, ge=0, unit="s", doc="zero before this time")


class GustDisturbance(Spec):
    """'1 − cos' force bursts at given times."""

    kind: Literal["gusts"] = "gusts"
    amplitude: Vec3 = field(unit="N", doc="peak force of each burst, world frame")
    duration: Num = field(gt=0, unit="s", doc="length of each burst")
    times: tuple[Num, ...] = field(unit="s", min_length=1, doc="start time of each burst")
    torque: Vec3 = field(
        (0.0, 0.0, 0.0),
        unit="N m",
        doc="peak body torque of each burst (a gust whose centre of pressure is off the "
        "centre of mass), same profile as the force",
    )


class SensorNoiseDisturbance(Spec):
    """Band-limited white noise on the measured attitude and body rates (every fidelity)."""

    kind: Literal["sensor_noise"] = "sensor_noise"
    attitude: Num = field(0.0, ge=0, unit="rad", doc="σ of the small rotation about each body axis")
    rates: Num = field(0.0, ge=0, unit="rad/s", doc="σ on each body rate")
    bandwidth: Num = field(
        25.0, gt=0, unit="Hz", doc="B: a fresh value every 1/(2B) s, held in between"
    )


DisturbanceSpec = Annotated[
    ProfileDisturbance | GustDisturbance | SensorNoiseDisturbance, Field(discriminator="kind")
]


class RotorLossFault(Spec):
    """A rotor stops."""

    kind: Literal["rotor_loss"] = "rotor_loss"
    rotor: Int = field(ge=1, doc="1-based rotor index")
    at: Num = field(0.0, ge=0, unit="s", doc="onset time")


class PartialFault(Spec):
    """A rotor loses effectiveness."""

    kind: Literal["partial"] = "partial"
    rotor: Int = field(ge=1, doc="1-based rotor index")
    effectiveness: Num = field(ge=0, le=1, unit="-", doc="remaining fraction of thrust")
    at: Num = field(0.0, ge=0, unit="s", doc="onset time")


class InertiaFault(Spec):
    """The inertia changes (the controllers keep the nominal value)."""

    kind: Literal["inertia"] = "inertia"
    factor: Num = field(gt=0, unit="-", doc="inertia multiplier")
    at: Num = field(0.0, ge=0, unit="s", doc="onset time")


FaultSpec = Annotated[RotorLossFault | PartialFault | InertiaFault, Field(discriminator="kind")]


class ScenarioSpec(Spec):
    """One scenario every variant flies: initial states, reference, wind, disturbances, faults.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> hold = design.scenarios["hold"]
    >>> hold.duration, hold.reference.kind, hold.wind.force, hold.initial_states.count
    (15.0, 'hold', (0.02, 0.01, 0.0), 20)
    """

    rationale: Str | None = rationale_field()
    label: Str = field("", doc="human name; default: the scenario's key")
    description: Str = field("", doc="one line on what it tests")
    duration: Num = field(gt=0, le=3600, unit="s", doc="simulated time")
    initial_states: InitialStatesSpec = field(InitialStatesSpec, doc="random initial states")
    reference: ReferenceSpec = field(
        HoldReference,
        doc="the reference (kind: hold, step, schedule, waypoints, min_jerk, bang_bang, "
        "circle, attitude)",
    )
    wind: WindSpec = field(WindSpec, doc="wind")
    disturbances: tuple[DisturbanceSpec, ...] = field((), doc="force/torque profiles and gusts")
    faults: tuple[FaultSpec, ...] = field(
        (), doc="timed faults (rotor_failure models add their rotor loss at t = 0 themselves)"
    )


class RequirementSpec(Spec):
    """One pass/fail requirement.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> r = design.requirements[0]
    >>> r.metric, r.max, r.after, r.variants
    ('max_position_error', 0.03, 10.0, ('adaptive',))
    """

    rationale: Str | None = rationale_field()
    metric: Literal[tuple(METRICS)] = field(doc="what is measured (see the table below)")
    max: Num = field(ge=0, unit="metric's unit", doc="largest acceptable value")
    after: Num = field(0.0, ge=0, unit="s", doc="evaluate for t >= after")
    fidelity: tuple[Fid, ...] = field(FIDELITIES, min_length=1, doc="where it must hold")
    variants: tuple[Name, ...] = field((), doc="variants it applies to; empty: all")
    scenarios: tuple[Name, ...] = field((), doc="scenarios it applies to; empty: all")


class ReportSpec(Spec):
    """The report.

    Examples
    --------
    >>> from workbench.pipeline import ReportSpec
    >>> ReportSpec().formats
    ('html',)
    """

    rationale: Str | None = rationale_field()
    formats: tuple[Literal["html", "pdf"], ...] = field(
        ("html",), min_length=1, doc="`html`, `pdf` or both (`--format` overrides it)"
    )
    title: Str = field("", doc="report title; empty: the design's description")


def _variant_union():
    configs = [k.config for k in all_kinds().values()]
    if len(configs) == 1:
        return configs[0]
    union = functools.reduce(operator.or_, configs)
    return Annotated[union, Field(discriminator="kind")]


VariantSpec = _variant_union()


class Design(Spec):
    """A whole design file, resolved (defaults filled in).

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> design.name, list(design.controllers), list(design.scenarios)
    ('crazyflie_wind_pd', ['pd', 'adaptive'], ['step', 'hold'])
    >>> design.controllers["adaptive"].adaptive.gamma, len(design.hash)
    ('auto', 64)
    """

    schema_version: Literal[2] = field(doc="must be 2")
    name: Name = field(doc="short name (letters, digits, _ and -); default: the file name")
    description: Str = field("", doc="one line on what the design is")
    rationale: Str | None = rationale_field()
    vehicle: VehicleSpec = field(doc="the vehicle")
    model: ModelSpec = field(doc="the plant model used for design")
    controllers: dict[Name, VariantSpec] = field(
        min_length=1,
        doc="the controller variants, by name; each has a `kind` (see `workbench list`)",
    )
    simulation: SimulationSpec = field(SimulationSpec, doc="settings every flight shares")
    scenarios: dict[Name, ScenarioSpec] = field(min_length=1, doc="the scenarios, by name")
    requirements: tuple[RequirementSpec, ...] = field((), doc="pass/fail requirements")
    report: ReportSpec = field(ReportSpec, doc="the report")
    campaign: CampaignSpec | None = field(
        None,
        doc="a Monte-Carlo campaign of one scenario with sampled parameters and failure "
        "probabilities (`--flights` adds one)",
    )

    @field_serializer("controllers", "scenarios", mode="wrap")
    def _tables(self, v, handler):  # frozen mappings serialise as the dicts they hold
        return handler(dict(v))

    @model_validator(mode="after")
    def _cross(self):
        errs = cross_errors(self)
        if errs:
            raise ValueError("\n".join(errs))
        for name in ("controllers", "scenarios"):  # frozen all the way down
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))
        return self

    def to_dict(self) -> dict:
        """The resolved design as plain TOML-able data."""
        return self.to_plain()

    @property
    def hash(self) -> str:
        """sha256 of the resolved design (hex)."""
        return design_hash(self)

    @property
    def seed(self) -> int:
        return self.simulation.seed


def cross_errors(d) -> list[str]:
    """Cross-field problems of a design as ``"dotted.key: message"`` lines.

    ``d`` is a :class:`Design` or any object with the attributes ``model``,
    ``simulation``, ``controllers``, ``scenarios`` and ``requirements``; a part that is
    None (it failed its own validation) skips the checks that need it, so a file's
    section errors and cross-field errors are reported together.
    """
    errs = []
    sim, model = d.simulation, d.model
    for i, req in enumerate(d.requirements):
        for key, names, known in (
            ("variants", req.variants, d.controllers),
            ("scenarios", req.scenarios, d.scenarios),
        ):
            for n in names:
                if known is not None and n not in known:
                    errs.append(
                        f"requirements[{i}].{key}: got {n!r}; expected one of "
                        f"{', '.join(map(repr, known))}" + _hint(n, known)
                    )
        if sim is not None:
            missing = [f for f in req.fidelity if f not in sim.fidelity]
            if missing:
                errs.append(
                    f"requirements[{i}].fidelity: got {list(req.fidelity)}; "
                    f"{', '.join(missing)} is not in simulation.fidelity = "
                    f"{list(sim.fidelity)}, so it would never be checked"
                )
        for s_ in req.scenarios or tuple(d.scenarios):
            sc = d.scenarios.get(s_)
            if sc is not None and req.after >= sc.duration:
                errs.append(
                    f"requirements[{i}].after: got {req.after:g} s; expected less "
                    f"than scenarios.{s_}.duration = {sc.duration:g} s"
                )
    if sim is not None:
        for name, sc in d.scenarios.items():
            steps = sc.duration * sim.physics_hz
            if steps < MIN_STEPS - 1e-9:
                errs.append(
                    f"scenarios.{name}.duration: got {sc.duration:g} s; expected at least "
                    f"{MIN_STEPS} physics steps ({MIN_STEPS / sim.physics_hz:g} s at "
                    f"simulation.physics_hz = {sim.physics_hz:g} Hz)"
                )
            elif abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
                errs.append(
                    f"scenarios.{name}.duration: got {sc.duration:g} s; expected a whole "
                    f"number of physics steps of {1 / sim.physics_hz:g} s"
                )
    for name, v in d.controllers.items():
        kind = all_kinds()[v.kind]
        if model is not None and model.kind not in kind.plants:
            errs.append(
                f"controllers.{name}.kind: {v.kind!r} cannot be designed on "
                f"model.kind = {model.kind!r}; it takes "
                f"{', '.join(map(repr, kind.plants))}"
            )
        if sim is not None:
            ph, rate = sim.physics_hz, v.rate_hz
            if rate > ph:
                errs.append(
                    f"controllers.{name}.rate_hz: got {rate:g}; expected at most "
                    f"simulation.physics_hz = {ph:g} Hz"
                )
            elif abs(ph / rate - round(ph / rate)) > 1e-9:
                errs.append(
                    f"controllers.{name}.rate_hz: got {rate:g}; expected a divisor of "
                    f"simulation.physics_hz = {ph:g} Hz"
                )
        if kind.check is not None:
            errs.extend(f"controllers.{name}.{key}: {msg}" for key, msg in kind.check(d, name, v))
    errs += campaign_cross_errors(d)
    return errs


def _partial_cross_errors(raw: dict, file: str | None) -> list[SpecError]:
    """The cross-field errors among the sections of ``raw`` that validate on their own."""
    from types import SimpleNamespace

    from pydantic import TypeAdapter

    def one(typ, value):
        try:
            return TypeAdapter(typ).validate_python(value)
        except (ValidationError, TypeError, ValueError):
            return None

    def table(key):
        v = raw.get(key)
        return v if isinstance(v, dict) else {}

    ns = SimpleNamespace(
        model=one(ModelSpec, raw["model"]) if isinstance(raw.get("model"), dict) else None,
        simulation=one(SimulationSpec, table("simulation")),
        controllers={
            k: c for k, v in table("controllers").items() if (c := one(VariantSpec, v)) is not None
        },
        scenarios={
            k: c for k, v in table("scenarios").items() if (c := one(ScenarioSpec, v)) is not None
        },
        requirements=tuple(
            r
            for v in (raw["requirements"] if isinstance(raw.get("requirements"), list) else [])
            if (r := one(RequirementSpec, v)) is not None
        ),
    )
    out = []
    for line in cross_errors(ns):
        key, _, msg = line.partition(": ")
        out.append(SpecError(key, msg, file=file))
    return out


def _hint(word: str, choices) -> str:
    m = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1)
    return f"; did you mean {m[0]!r}?" if m else ""


# ------------------------------------------------------------------ errors


def _walk(loc):
    """(dotted key as the file spells it, model owning the last key) of a pydantic loc.

    Walks the annotations from :class:`Design`: dict keys and array indices are kept,
    the member tag pydantic inserts for a discriminated union is dropped.
    """
    from typing import get_args, get_origin

    out, ann, owner = [], Design, None
    for part in loc:
        while get_origin(ann) is Annotated:
            ann = get_args(ann)[0]
        origin = get_origin(ann)
        models = _union_models(ann)
        if origin is dict:
            out.append(part)
            ann = get_args(ann)[1]
            continue
        if origin is tuple and isinstance(part, int):
            out.append(part)
            args = get_args(ann)
            ann = args[0] if args else None
            continue
        if len(models) > 1 and isinstance(part, str):
            m = next((m for m in models if part in _tags(m)), None)
            if m is not None:  # pydantic's union-member segment: not in the file
                ann = m
                continue
        if not models and get_origin(ann) in (Union, UnionType) and isinstance(part, str):
            continue  # pydantic names the member of a plain union it tried ("float", "str")
        if len(models) >= 1 and isinstance(part, str):
            model = models[0]
            owner = model
            out.append(part)
            f = model.model_fields.get(part)
            ann = f.annotation if f is not None else None
            continue
        out.append(part)
        ann = None
    return out, owner


def _dotted(loc) -> str:
    out = ""
    for part in _walk(loc)[0]:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _model_at(loc):
    """The pydantic model class that owns the last key of ``loc`` (for did-you-mean)."""
    return _walk(loc)[1]


def _union_at(loc) -> list:
    """The members of the discriminated union at ``loc`` (for a missing or bad tag)."""
    from typing import get_args, get_origin

    ann = Design
    for part in loc:
        while get_origin(ann) is Annotated:
            ann = get_args(ann)[0]
        if get_origin(ann) is dict:
            ann = get_args(ann)[1]
        elif get_origin(ann) is tuple and isinstance(part, int):
            ann = get_args(ann)[0]
        else:
            models = _union_models(ann)
            m = next((m for m in models if isinstance(part, str) and part in m.model_fields), None)
            ann = m.model_fields[part].annotation if m is not None else None
    out = _union_models(ann)
    return out if len(out) > 1 else []


def _tags(m) -> tuple:
    from typing import get_args

    f = m.model_fields.get("kind")
    return get_args(f.annotation) if f is not None else ()


def _inner_model(ann):
    from typing import get_args

    from pydantic import BaseModel

    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in get_args(ann):
        m = _inner_model(a)
        if m is not None:
            return m
    return None


def _fmt_input(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"  # as TOML spells it
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _errors_from(exc: ValidationError, file: str | None) -> list[SpecError]:
    out = []
    for e in exc.errors(include_url=False):
        loc = tuple(e["loc"])
        typ = e["type"]
        if (
            typ == "value_error"
            and "\n" in str(e.get("ctx", {}).get("error", ""))
            or (typ == "value_error" and not loc)
        ):
            msg = str(e["ctx"]["error"]) if "ctx" in e else e["msg"]
            for line in msg.splitlines():
                key, _, rest = line.partition(": ")
                prefix = _dotted(loc)
                out.append(SpecError(f"{prefix}.{key}" if prefix else key, rest, file=file))
            continue
        path = _dotted(loc)
        if typ == "extra_forbidden":
            cls = _model_at(loc)
            names = list(cls.model_fields) if cls is not None else []
            hint = _hint(loc[-1], names)
            out.append(
                SpecError(
                    path,
                    "unknown key"
                    + (hint or (f"; expected one of {', '.join(names)}" if names else "")),
                    file=file,
                )
            )
        elif typ == "missing":
            out.append(SpecError(path, "missing; " + _expected_for(loc), file=file))
        elif typ == "value_error":
            msg = str(e["ctx"]["error"]) if "ctx" in e else e["msg"]
            key, sep, rest = msg.partition(": ")
            if sep and " " not in key:
                out.append(SpecError(f"{path}.{key}" if path else key, rest, file=file))
            else:
                out.append(SpecError(path, msg, file=file))
        elif typ == "string_pattern_mismatch":
            out.append(
                SpecError(
                    path,
                    f"got {_fmt_input(e.get('input'))}; expected letters, "
                    f"digits, _ and - only (at most 64, starting with a "
                    f"letter or digit): it names folders and keys",
                    file=file,
                )
            )
        elif typ in ("union_tag_invalid", "union_tag_not_found"):
            tags = [t for m in _union_at(loc) for t in _tags(m)]
            got = e.get("ctx", {}).get("tag")
            expected = ", ".join(map(repr, tags)) or e.get("ctx", {}).get("expected_tags", "")
            out.append(
                SpecError(
                    path + ".kind",
                    (f"got {got!r}; " if got else "missing; ")
                    + f"expected one of {expected}"
                    + (_hint(got, tags) if got else ""),
                    file=file,
                )
            )
        elif typ == "literal_error":
            import ast

            exp = e.get("ctx", {}).get("expected", "")
            choices = []
            for tok in str(exp).replace(" or ", ", ").split(", "):
                try:
                    choices.append(ast.literal_eval(tok.strip()))
                except (ValueError, SyntaxError):
                    pass
            got = e.get("input")
            out.append(
                SpecError(
                    path,
                    f"got {_fmt_input(got)}; expected {exp}"
                    + (_hint(got, [str(c) for c in choices]) if isinstance(got, str) else ""),
                    file=file,
                )
            )
        else:
            out.append(
                SpecError(path, f"got {_fmt_input(e.get('input'))}; {_lower(e['msg'])}", file=file)
            )
    return out


def _merge(errors: list[SpecError]) -> list[SpecError]:
    """One error per key: a value refused by every member of a union says all it could be."""
    out: dict = {}
    for e in errors:
        key = (e.path, getattr(e, "file", None))
        if key in out and e.msg != out[key].msg:
            a, b = out[key].msg, e.msg
            got, _, exp_a = a.partition("; expected ")
            got_b, _, exp_b = b.partition("; expected ")
            if got == got_b and exp_a and exp_b:
                out[key] = SpecError(e.path, f"{got}; expected {exp_a} or {exp_b}", file=e.file)
                continue
        out.setdefault(key, e)
    return list(out.values())


def _lower(msg: str) -> str:
    msg = msg.replace("Input should be", "expected")
    return msg[:1].lower() + msg[1:]


def _expected_for(loc) -> str:
    cls = _model_at(loc)
    if cls is not None:
        f = cls.model_fields.get(loc[-1])
        if f is not None and f.description:
            return f"expected {f.description}"
    return "expected a value"


# ------------------------------------------------------------------ reading and writing


def parse_design(
    raw: dict, *, file: str | None = None, name: str | None = None, check_vehicle: bool = True
) -> Design:
    """Build a :class:`Design` from an already parsed TOML table.

    Parameters
    ----------
    raw : dict
        The table, as ``tomllib.load`` returns it.
    file : str, optional
        Named in error messages.
    name : str, optional
        Default for ``name`` when the table has none.
    check_vehicle : bool
        Check the preset and overrides against :mod:`workbench.vehicles`.

    Returns
    -------
    Design
        The checked design, every default filled in.

    Raises
    ------
    DesignErrors
        With every error found (exit code 2).

    Examples
    --------
    The smallest design: the rest takes its defaults, and the table is checked like a file.

    >>> from workbench.pipeline import parse_design
    >>> d = parse_design({
    ...     "schema_version": 2, "name": "hover", "vehicle": {"preset": "crazyflie21"},
    ...     "model": {"kind": "hover"}, "controllers": {"pd": {"kind": "cascaded_pd"}},
    ...     "scenarios": {"hold": {"duration": 5.0}},
    ... })
    >>> d.name, d.controllers["pd"].rate_hz, d.simulation.fidelity
    ('hover', 500.0, ('ideal', 'realistic'))
    """
    if not isinstance(raw, dict):
        raise DesignErrors([SpecError("<toml>", "expected a table", file=file)], file)
    if EXTENDS_KEY in raw or UNSET_KEY in raw:  # resolved by load_design, from a file
        key = EXTENDS_KEY if EXTENDS_KEY in raw else UNSET_KEY
        raise DesignErrors(
            [
                SpecError(
                    key,
                    f"got {raw[key]!r} in a table; expected it in a design file "
                    "(load_design resolves it relative to the file)",
                    file=file,
                )
            ],
            file,
        )
    version = raw.get("schema_version")
    if version == 1:
        raise DesignErrors([SpecError("schema_version", CHANGES_FROM_V1, file=file)], file)
    if name is not None and "name" not in raw:
        raw = {**raw, "name": name}
    try:
        design = Design.model_validate(raw)
    except ValidationError as exc:
        errors = _merge(_errors_from(exc, file))
        seen = {(x.path, x.msg) for x in errors}
        errors += [x for x in _partial_cross_errors(raw, file) if (x.path, x.msg) not in seen]
        preset = (
            raw.get("vehicle", {}).get("preset") if isinstance(raw.get("vehicle"), dict) else None
        )
        if check_vehicle and isinstance(preset, str):  # a bad preset is worth saying too
            from ..vehicles import list_presets

            presets = list(list_presets())
            if preset not in presets:
                errors.append(
                    SpecError(
                        "vehicle.preset",
                        f"got {preset!r}; expected one of "
                        + ", ".join(presets)
                        + _hint(preset, presets),
                        file=file,
                    )
                )
        raise DesignErrors(errors, file) from None
    except RecursionError:
        raise DesignErrors([SpecError("<toml>", "nested too deeply", file=file)], file) from None
    if check_vehicle:
        errors = _check_vehicle(design, file)
        if errors:
            raise DesignErrors(errors, file)
    return design


def _check_vehicle(design: Design, file: str | None) -> list[SpecError]:
    """The preset, override keys and values against workbench.vehicles; rotor indices."""
    from ..errors import ModelError
    from ..vehicles import OVERRIDES, list_presets, load

    presets = list(list_presets())
    if design.vehicle.preset not in presets:
        return [
            SpecError(
                "vehicle.preset",
                f"got {design.vehicle.preset!r}; expected one of "
                + ", ".join(presets)
                + _hint(design.vehicle.preset, presets),
                file=file,
            )
        ]
    names = list(OVERRIDES)
    errors = []
    for key in design.vehicle.overrides:
        if key not in names or key == "name":
            errors.append(
                SpecError(
                    f"vehicle.overrides.{key}",
                    "unknown override"
                    + (
                        _hint(key, names)
                        or f"; expected one of {', '.join(n for n in names if n != 'name')}"
                    ),
                    file=file,
                )
            )
    if errors:
        return errors
    try:
        v = load(design.vehicle.preset, **design.vehicle.overrides)
    except (ModelError, TypeError, ValueError) as exc:
        return [SpecError("vehicle.overrides", str(exc), file=file)]
    n = v.n_rotors
    if design.model.failed_rotor is not None and design.model.failed_rotor > n:
        errors.append(
            SpecError(
                "model.failed_rotor",
                f"got {design.model.failed_rotor}; {v.name} has rotors 1..{n}",
                file=file,
            )
        )
    for s, sc in design.scenarios.items():
        for i, f in enumerate(sc.faults):
            r = getattr(f, "rotor", None)
            if r is not None and r > n:
                errors.append(
                    SpecError(
                        f"scenarios.{s}.faults[{i}].rotor",
                        f"got {r}; {v.name} has rotors 1..{n}",
                        file=file,
                    )
                )
    return errors


def load_design(path: str | os.PathLike, *, seed: int | None = None) -> Design:
    """Read and check a design file.

    Parameters
    ----------
    path : path-like
        The ``.toml`` file.
    seed : int, optional
        Overrides ``simulation.seed``.

    Returns
    -------
    Design
        The checked design, every default filled in.

    Raises
    ------
    DesignErrors
        Every problem in the file, each naming the file and the dotted key.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> design.vehicle.preset, design.model.kind, design.simulation.seed
    ('crazyflie21', 'hover', 1)
    >>> pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml", seed=5).simulation.seed
    5
    """
    p = Path(path)
    file = str(path)
    raw = _read_toml(p, file)
    origin: dict = {}
    if EXTENDS_KEY in raw or UNSET_KEY in raw:
        raw, origin = _resolve_extends(raw, p, file, ())
    try:
        design = parse_design(raw, file=file, name=p.stem)
    except DesignErrors as exc:
        if not origin:
            raise
        errors = [
            SpecError(e.path, e.msg, file=_origin_of(origin, e.path, file)) for e in exc.errors
        ]
        raise DesignErrors(errors, file) from None
    return with_seed(design, seed) if seed is not None else design


def _read_toml(p: Path, file: str) -> dict:
    """The table of one TOML file (size, nesting and syntax checked)."""
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise DesignErrors(
            [SpecError("<file>", f"cannot read: {exc.strerror}", file=file)], file
        ) from None
    if len(text) > MAX_FILE_BYTES:
        raise DesignErrors(
            [
                SpecError(
                    "<file>",
                    f"{len(text)} bytes; expected at most {MAX_FILE_BYTES} for a design file",
                    file=file,
                )
            ],
            file,
        )
    depth = _nesting(text)
    if depth > MAX_NESTING:
        raise DesignErrors(
            [
                SpecError(
                    "<toml>",
                    f"arrays or inline tables nested {depth} deep; expected at most {MAX_NESTING}",
                    file=file,
                )
            ],
            file,
        )
    try:
        raw = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DesignErrors(
            [SpecError("<toml>", f"not valid TOML: {exc}", file=file)], file
        ) from None
    except RecursionError:
        raise DesignErrors([SpecError("<toml>", "nested too deeply", file=file)], file) from None
    return raw


#: The top-level key naming the design file a design file extends (path relative to it).
EXTENDS_KEY = "extends"
#: The top-level key listing dotted keys of the extended design to delete before merging.
UNSET_KEY = "unset"
#: Longest chain of ``extends``.
MAX_EXTENDS = 16


def _resolve_extends(raw: dict, p: Path, file: str, chain: tuple) -> tuple[dict, dict]:
    """(merged table, origin) of a design file that extends another.

    The base file (``extends``, relative to ``p``) is resolved first (chains allowed,
    cycles refused), its ``name`` dropped, the dotted keys of ``unset`` deleted from it,
    and this file's tables merged over it key by key (arrays and scalars replace).
    ``origin`` maps every dotted key (arrays as one key) to the file it came from.
    """
    here = p.resolve()
    chain = chain + (here,)
    ext = raw.get(EXTENDS_KEY)
    unset = raw.get(UNSET_KEY, [])
    own = {k: v for k, v in raw.items() if k not in (EXTENDS_KEY, UNSET_KEY)}
    if ext is None:
        if UNSET_KEY in raw:
            raise DesignErrors(
                [
                    SpecError(
                        UNSET_KEY, "given without extends; expected it beside extends", file=file
                    )
                ],
                file,
            )
        return own, _origins(own, file, "", {})
    if not isinstance(ext, str) or not ext:
        raise DesignErrors(
            [SpecError(EXTENDS_KEY, f"got {ext!r}; expected the path of a design file", file=file)],
            file,
        )
    if not (isinstance(unset, list) and all(isinstance(k, str) and k for k in unset)):
        raise DesignErrors(
            [SpecError(UNSET_KEY, f"got {unset!r}; expected a list of dotted keys", file=file)],
            file,
        )
    bp = Path(ext) if Path(ext).is_absolute() else p.parent / ext
    bfile = str(bp)
    if bp.resolve() in chain:
        loop = " -> ".join(str(c) for c in chain + (bp.resolve(),))
        raise DesignErrors(
            [SpecError(EXTENDS_KEY, f"got {ext!r}: a cycle of extends ({loop})", file=file)], file
        )
    if len(chain) > MAX_EXTENDS:
        raise DesignErrors(
            [
                SpecError(
                    EXTENDS_KEY,
                    f"got {ext!r}: more than {MAX_EXTENDS} files in the chain of extends",
                    file=file,
                )
            ],
            file,
        )
    if not bp.is_file():
        raise DesignErrors(
            [
                SpecError(
                    EXTENDS_KEY,
                    f"got {ext!r}: cannot read {bfile} (no such file); expected a design "
                    f"file, its path relative to {file}",
                    file=file,
                )
            ],
            file,
        )
    base, origin = _resolve_extends(_read_toml(bp, bfile), bp, bfile, chain)
    base.pop("name", None)  # a name is not inherited: default the extending file's stem
    origin.pop("name", None)
    errors = []
    for key in unset:
        parts = key.split(".")
        t = base
        for part in parts[:-1]:
            t = t.get(part) if isinstance(t, dict) else None
        if not isinstance(t, dict) or parts[-1] not in t:
            errors.append(
                SpecError(
                    UNSET_KEY,
                    f"got {key!r}; expected a key of the design it extends ({bfile})",
                    file=file,
                )
            )
            continue
        del t[parts[-1]]
        _drop_origin(origin, key)
    if errors:
        raise DesignErrors(errors, file)
    return _merge_over(base, own, origin, file, ""), origin


def _merge_over(base: dict, over: dict, origin: dict, file: str, prefix: str) -> dict:
    """``over`` merged into ``base`` (in place): tables key by key, the rest replaced."""
    for k, v in over.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            _merge_over(base[k], v, origin, file, key)
        else:
            _drop_origin(origin, key)
            base[k] = v
            _origins({k: v}, file, prefix, origin)
    return base


def _origins(table: dict, file: str, prefix: str, out: dict) -> dict:
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        out[key] = file
        if isinstance(v, dict):
            _origins(v, file, key, out)
    return out


def _drop_origin(origin: dict, key: str) -> None:
    for k in [k for k in origin if k == key or k.startswith(key + ".")]:
        del origin[k]


def _origin_of(origin: dict, path: str, default: str) -> str:
    """The file the dotted key ``path`` (``a.b[2].c``) came from: its longest known prefix's."""
    cut = [i for i, c in enumerate(path) if c in ".["] + [len(path)]
    for i in reversed(cut):
        if path[:i] in origin:
            return origin[path[:i]]
    return default


#: Above this many simulated vehicle-steps, ``workbench run`` asks for ``--force``.
COST_BUDGET = 2e9
#: Measured closed-loop simulator throughput used for the time estimate, vehicle-steps/s.
STEPS_PER_SECOND = 3e6


def estimate_cost(design: Design) -> dict:
    """What the verification will simulate: flights, vehicle-steps and a lower bound on the time.

    The time is at the simulator's closed-loop throughput with a compiled controller
    (:data:`STEPS_PER_SECOND`); controllers written in Python and tuning stages take longer.

    vehicle-steps = Σ over scenarios of runs × duration × physics_hz, times the number of
    variants and fidelities (every variant flies every scenario at every fidelity), plus a
    ``[campaign]``'s flights × duration × physics_hz × its variants and fidelities.

    Parameters
    ----------
    design : Design
        The design whose verification is estimated.

    Returns
    -------
    dict
        ``flights`` (int, variants × fidelities × scenarios), ``campaign_flights`` (int,
        the ``[campaign]``'s flights × its variants and fidelities; 0 without one),
        ``vehicle_steps`` (float),
        ``seconds`` (float, s, lower bound), ``budget`` (float, vehicle-steps allowed) and
        ``over_budget`` (bool).

    Examples
    --------
    >>> from workbench.pipeline import load_design
    >>> c = estimate_cost(load_design("designs/flagship.toml"))
    >>> c["flights"], c["vehicle_steps"]  # 100 runs x 30 s x 1000 Hz, ideal and realistic
    (2, 6000000.0)
    """
    sim = design.simulation
    per_flight = sum(
        sc.initial_states.count * sc.duration * sim.physics_hz for sc in design.scenarios.values()
    )
    k = len(design.controllers) * len(sim.fidelity)
    steps = float(per_flight * k) + campaign_steps(design)
    return {
        "flights": k * len(design.scenarios),
        "campaign_flights": campaign_flights(design),
        "vehicle_steps": steps,
        "seconds": steps / STEPS_PER_SECOND,
        "budget": COST_BUDGET,
        "over_budget": steps > COST_BUDGET,
    }


def _nesting(text: bytes) -> int:
    """Deepest nesting of ``[``/``{`` in TOML values (outside strings and comments).

    Header brackets (``[table]``, ``[[array]]``) count too, which only adds 2.
    """
    depth = best = 0
    quote = None
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if quote is not None:
            if c == 0x5C and quote == 0x22:  # backslash escape inside "..."
                i += 2
                continue
            if c == quote:
                quote = None
        elif c in (0x22, 0x27):  # " or '
            quote = c
        elif c == 0x23:  # comment to the end of the line
            j = text.find(b"\n", i)
            i = n if j < 0 else j
            continue
        elif c in (0x5B, 0x7B):
            depth += 1
            best = max(best, depth)
        elif c in (0x5D, 0x7D):
            depth = max(depth - 1, 0)
        elif c == 0x0A and depth == 0:
            quote = None
        i += 1
    return best


def with_seed(design: Design, seed: int) -> Design:
    """A copy of ``design`` with ``simulation.seed`` replaced.

    Parameters
    ----------
    design : Design
        The design to copy (left unchanged).
    seed : int
        The new seed, >= 0; anything else raises :class:`SpecError`.

    Returns
    -------
    Design
        The copy.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> other = pipeline.with_seed(design, 5)
    >>> other.simulation.seed, other.hash != design.hash
    (5, True)
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError("simulation.seed", f"got {seed!r}; expected an integer >= 0")
    return design.model_copy(
        update={"simulation": design.simulation.model_copy(update={"seed": seed})}
    )


def with_changes(design: Design, changes: dict) -> Design:
    """A copy of ``design`` with values replaced by dotted key, checked like a file.

    Parameters
    ----------
    design : Design
        The design to copy (left unchanged).
    changes : dict of str -> value
        Dotted key (``"simulation.physics_hz"``) -> new value; a missing table is created,
        a tuple is written as a list.

    Returns
    -------
    Design
        The changed copy, checked by :func:`parse_design` (which raises
        :class:`DesignErrors` on a bad value).

    Examples
    --------
    >>> d = parse_design({"schema_version": 2, "name": "x", "vehicle": {"preset": "bebop2"},
    ...                   "model": {"kind": "hover"},
    ...                   "controllers": {"pd": {"kind": "cascaded_pd"}},
    ...                   "scenarios": {"hold": {"duration": 5.0}}}, check_vehicle=False)
    >>> with_changes(d, {"scenarios.hold.duration": 1.0}).scenarios["hold"].duration
    1.0
    """
    raw = design.to_dict()
    for key, value in changes.items():
        node = raw
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise DesignErrors([SpecError(key, "not a table key")])
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return parse_design(raw)


def design_hash(design: Design) -> str:
    """sha256 (hex) of the resolved design's canonical JSON.

    Parameters
    ----------
    design : Design
        The design to hash.

    Returns
    -------
    str
        64 hex digits.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> h = pipeline.design_hash(design)
    >>> h == design.hash, len(h)
    (True, 64)
    """
    blob = json.dumps(design.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def design_to_toml(design: Design) -> str:
    """The resolved design as TOML text; ``load_design`` of it gives ``design`` back.

    Parameters
    ----------
    design : Design
        The design to write.

    Returns
    -------
    str
        TOML text, headed by a comment with the design's name and sha256.

    Examples
    --------
    The resolved design (every default filled in) reads back as the same design.

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> import tomllib
    >>> text = pipeline.design_to_toml(design)
    >>> pipeline.parse_design(tomllib.loads(text)).hash == design.hash
    True
    """
    return f"# resolved design {design.name}, sha256 {design.hash}\n" + tomli_w.dumps(
        design.to_dict()
    )


# ------------------------------------------------------------------ schema exports


def json_schema() -> dict:
    """The JSON Schema of a design file (what ``designs/schema.json`` holds).

    Returns
    -------
    dict
        A JSON Schema (draft 2020-12) document.

    Examples
    --------
    >>> from workbench.pipeline import json_schema
    >>> s = json_schema()
    >>> s["title"], "controllers" in s["properties"]
    ('workbench design file', True)
    """
    schema = Design.model_json_schema(mode="validation")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "workbench design file"
    schema["description"] = (
        "A workbench design (schema_version 2). Generated from the "
        "pydantic models of workbench.pipeline; do not edit by hand."
    )
    # a model's docstring example is for the API reference, not for an editor's hover text
    for d in schema.get("$defs", {}).values():
        if "description" in d:
            d["description"] = d["description"].split("\n\nExamples\n--------")[0]
    return schema


def _type_name(ann) -> str:
    from typing import get_args, get_origin

    origin = get_origin(ann)
    if origin is Literal:
        return " \\| ".join(repr(a) for a in get_args(ann))
    if origin is Annotated:
        return _type_name(get_args(ann)[0])
    if origin in (Union,) or type(ann).__name__ == "UnionType":
        return " or ".join(_type_name(a) for a in get_args(ann) if a is not type(None))
    if origin is tuple:
        args = get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}"
        return f"array of {len(args)} {_type_name(args[0])}"
    if origin is dict:
        return f"table of {_type_name(get_args(ann)[1])}"
    if origin is list:
        return f"array of {_type_name(get_args(ann)[0])}"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(
        ann, getattr(ann, "__name__", str(ann))
    )


def _rows(cls, prefix: str):
    from pydantic_core import PydanticUndefined

    for name, f in cls.model_fields.items():
        key = f"{prefix}{name}"
        ann = f.annotation
        sub = _inner_model(ann)
        unit = (
            (f.json_schema_extra or {}).get("unit", "")
            if isinstance(f.json_schema_extra, dict)
            else ""
        )
        bounds = [
            f"{sym} {getattr(m, attr):g}"
            for m in f.metadata
            for attr, sym in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<"))
            if getattr(m, attr, None) is not None
        ]
        if f.default is not PydanticUndefined:
            d = f.default
            default = (
                "`"
                + json.dumps(
                    d.to_plain()
                    if hasattr(d, "to_plain")
                    else (list(d) if isinstance(d, tuple) else d),
                    ensure_ascii=False,
                )
                + "`"
            )
        elif f.default_factory is not None:
            default = "(table)"
        else:
            default = "required"
        yield (
            key,
            _type_name(ann) + (" " + ", ".join(bounds) if bounds else ""),
            unit,
            default,
            f.description or "",
        )
        from typing import get_origin

        if get_origin(ann) is dict and sub is not None and len(_union_models(ann)) == 1:
            yield from _rows(sub, f"{key}.<name>.")
        elif sub is not None and get_origin(ann) is not dict and sub is not cls:
            sub_models = _union_models(ann)
            if len(sub_models) > 1:
                for m in sub_models:
                    tag = " or ".join(map(repr, _tags(m)))
                    yield from _rows(
                        m, f"{key}{'[]' if get_origin(ann) is tuple else ''} (kind = {tag})."
                    )
            else:
                yield from _rows(sub, f"{key}{'[]' if get_origin(ann) is tuple else ''}.")


def _union_models(ann) -> list:
    from typing import get_args

    from pydantic import BaseModel

    out = []
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    for a in get_args(ann):
        for m in _union_models(a):
            if m not in out:
                out.append(m)
    return out


def schema_markdown() -> str:
    """The design-file reference (``designs/README.md`` body): every key, type, unit, default.

    Returns
    -------
    str
        Markdown: the design's key table, one table per controller kind, then the
        requirement metrics.

    Examples
    --------
    >>> from workbench.pipeline import schema_markdown
    >>> schema_markdown().splitlines()[0]
    '| key | type | unit | default | meaning |'
    """
    out = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]

    def table(cls, prefix):
        for key, tname, unit, default, doc in _rows(cls, prefix):
            cells = [f"`{key}`", tname, unit, default, doc]
            out.append(
                "| "
                + " | ".join(c.replace("|", "\\|").replace("\\\\|", "\\|") for c in cells)
                + " |"
            )

    table(Design, "")
    for kind in all_kinds().values():
        out.append("")
        out.append(f"### `controllers.<name>` with kind = `{kind.name}`")
        out.append("")
        out.append(f"{kind.summary} Plant models: {', '.join(kind.plants)}. Needs: {kind.needs}")
        out.append("")
        out.append("| key | type | unit | default | meaning |")
        out.append("|---|---|---|---|---|")
        table(kind.config, "controllers.<name>.")
    out.append("")
    out.append("### Requirement metrics (`requirements[].metric`)")
    out.append("")
    out.append("| metric | unit | meaning |")
    out.append("|---|---|---|")
    for k, (u, m) in METRICS.items():
        out.append(f"| `{k}` | {u} | {m.replace('|', chr(92) + '|')} |")
    return "\n".join(out) + "\n"
