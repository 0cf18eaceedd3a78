"""Design files: TOML -> frozen dataclasses, with every error collected.

A design file describes one design end to end: the vehicle, the model to
design on, the synthesis, the order reduction, the certificates, the
verification campaign with its pass/fail requirements, and the report.
``designs/README.md`` lists every key with its type, unit and default; it is
generated from the classes below (:func:`schema_markdown`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import SpecError
from ._schema import DesignErrors, FrozenTable, build, option, schema_rows, to_plain

__all__ = [
    "SCHEMA_VERSION",
    "Design",
    "VehicleSpec",
    "ModelSpec",
    "TargetSpec",
    "WeightSpec",
    "ScalingSpec",
    "SynthesisSpec",
    "ReductionSpec",
    "CertificatesSpec",
    "ControllerSpec",
    "InitialStatesSpec",
    "WindSpec",
    "NoiseSpec",
    "FaultSpec",
    "RequirementSpec",
    "VerificationSpec",
    "ReportSpec",
    "DesignErrors",
    "load_design",
    "parse_design",
    "design_to_toml",
    "design_hash",
    "with_seed",
    "with_changes",
    "schema_markdown",
    "METRICS",
]

SCHEMA_VERSION = 1

#: Requirement metrics: name -> (unit, meaning).  Each is evaluated per fidelity
#: over every Monte-Carlo run and every time t >= ``after``; the worst run counts.
METRICS = {
    "max_abs_roll_pitch": ("rad", "largest |φ| or |θ| (ZYX Euler angles)"),
    "max_yaw_rate_error": ("rad/s", "largest |r − r̄| (body yaw rate minus its trim value)"),
    "max_altitude_error": ("m", "largest |z − z(0)|"),
    "max_saturation_time": ("s", "longest total time a working rotor is commanded at or above "
                                 "its speed limit"),
    "diverged_fraction": ("-", "fraction of runs that left the simulator's validity bounds"),
}


@dataclass(frozen=True, kw_only=True)
class VehicleSpec:
    """The vehicle: a preset of :mod:`workbench.vehicles` plus overrides."""

    preset: str = option(kind=str, doc="preset name (see `workbench list`)")
    overrides: FrozenTable = option(FrozenTable(), kind="table",
                                    doc="Vehicle fields to change, e.g. `mass = 0.028` (SI units)")
    reversible_rotors: bool | None = option(
        None, kind=bool,
        doc="true: at ideal fidelity the simulated rotors can pull (thrust k_f Ω|Ω|, negative "
            "speeds allowed), as in the seed paper — physically impossible for fixed-pitch "
            "rotors; realistic fidelity keeps the zero-thrust floor. Omitted: rotors only push")


@dataclass(frozen=True, kw_only=True)
class ModelSpec:
    """The model the controller is designed on."""

    kind: str = option(kind=str, choices=("rotor_failure",),
                       doc="`rotor_failure`: Lanzon's reduced spinning-hover model after a "
                           "rotor loss (the only kind the pipeline verifies so far)")
    failed_rotor: int | None = option(None, kind=int, ge=1,
                                      doc="1-based index of the lost rotor (rotor_failure only)")
    ignore_limits: bool = option(False, kind=bool,
                                 doc="design and verify without rotor-speed limits (as the "
                                     "seed paper did); the report says so")
    actuator: bool = option(False, kind=bool,
                            doc="design on the scaled plant in series with, on each input, the "
                                "rotors' first-order motor lag 1/(tau_m s + 1) and a first-order "
                                "Padé approximation of 1.5 controller samples of delay (ZOH + "
                                "one-sample computation delay); synthesis, reduction and "
                                "certificates all use that plant")

    def __post_init__(self):
        if self.kind == "rotor_failure" and self.failed_rotor is None:
            raise SpecError("failed_rotor", "missing; expected the 1-based index of the lost "
                                            "rotor when kind = 'rotor_failure'")


@dataclass(frozen=True, kw_only=True)
class TargetSpec:
    """Target loop shape G_d(s), the same on every channel."""

    kind: str = option("integrator", kind=str, choices=("integrator", "lag"),
                       doc="`integrator`: G_d = ω_c/s; `lag`: G_d = gain/(tau s + 1)")
    crossover: float = option(10.0, kind=float, gt=0, unit="rad/s",
                              doc="ω_c of the integrator target")
    gain: float = option(1000.0, kind=float, gt=0, unit="-", doc="DC gain of the lag target")
    tau: float = option(10.0, kind=float, gt=0, unit="s", doc="time constant of the lag target")


@dataclass(frozen=True, kw_only=True)
class WeightSpec:
    """ncfsyn pre-compensator W1 = gain (s + zero)/s on every channel (zero = 0: W1 = gain)."""

    gain: float = option(1.0, kind=float, gt=0, unit="-", doc="W1 gain")
    zero: float = option(0.0, kind=float, ge=0, unit="rad/s", doc="W1 PI zero; 0 for a static W1")


@dataclass(frozen=True, kw_only=True)
class ScalingSpec:
    """Input and output scalings of the design plant, G_scaled = Dy⁻¹ G Du."""

    inputs: Any = option("auto", kind="floats|auto", gt=0, unit="plant input units",
                         doc="Du diagonal; `auto` takes the model's physical scales")
    outputs: Any = option("auto", kind="floats|auto", gt=0, unit="plant output units",
                          doc="Dy diagonal; `auto` takes the model's physical scales")


@dataclass(frozen=True, kw_only=True)
class SynthesisSpec:
    """H∞ loop-shaping synthesis."""

    method: str = option(kind=str, choices=("loopsyn", "ncfsyn"),
                         doc="`loopsyn`: shape to a target loop; `ncfsyn`: Glover–McFarlane "
                             "with the weight W1")
    gamma_factor: float = option(1.1, kind=float, ge=1.0, unit="-",
                                 doc="γ = gamma_factor · γ_min")
    target: TargetSpec = option(TargetSpec, kind=TargetSpec, doc="loopsyn target loop")
    weights: WeightSpec = option(WeightSpec, kind=WeightSpec, doc="ncfsyn weight W1")
    scaling: ScalingSpec = option(ScalingSpec, kind=ScalingSpec, doc="plant scalings")


@dataclass(frozen=True, kw_only=True)
class ReductionSpec:
    """Controller order reduction."""

    method: str = option("certified", kind=str, choices=("certified", "fixed", "none"),
                         doc="`certified`: smallest order whose closed loop is stable and keeps "
                             "the margin; `fixed`: the given order; `none`: keep the full order")
    order: int | None = option(None, kind=int, ge=1, doc="the order for method = 'fixed'")
    nugap: bool = option(False, kind=bool,
                         doc="also certify with the ν-gap δν(K, K_r) (less conservative than the "
                             "coprime-factor bound, and much slower)")
    margin_keep: float = option(2 / 3, kind=float, gt=0, le=1, unit="-",
                                doc="the reduced loop must keep this fraction of the full "
                                    "loop's ncfmargin (certified)")

    def __post_init__(self):
        if self.method == "fixed" and self.order is None:
            raise SpecError("order", "missing; expected an integer >= 1 when method = 'fixed'")


@dataclass(frozen=True, kw_only=True)
class CertificatesSpec:
    """Certificates computed on the reduced, discretised loop."""

    lyapunov: bool = option(True, kind=bool,
                            doc="Lyapunov LMI: the discrete closed loop is stable")
    bounded_real: bool = option(True, kind=bool,
                                doc="bounded-real LMI: a certified bound on the peak sensitivity "
                                    "M_s = ‖(I + G K_r)⁻¹‖∞")
    hinf_max: float = option(2.0, kind=float, gt=0, unit="-",
                             doc="the certified M_s bound must not exceed this (2 = 6 dB)")
    ncfmargin_min: float = option(0.01, kind=float, gt=0, lt=1, unit="-",
                                  doc="the reduced loop's b(G, K_r) on the scaled design plant "
                                      "must be at least this (it depends on the scaling)")
    disk_margin_min: float | None = option(None, kind=float, gt=0, unit="-",
                                           doc="smallest loop-at-a-time disk margin α at the "
                                               "plant input of the reduced loop on the design "
                                               "plant (α = 0.54 guarantees ±30° and ±4.8 dB); "
                                               "none: reported, not checked")
    disk_margin_multiloop_min: float | None = option(
        None, kind=float, gt=0, unit="-",
        doc="smallest multiloop (all inputs at once) disk margin α at the plant input of the "
            "reduced loop on the design plant (α = 0.5: ±28° and ±4.4 dB); none: reported, "
            "not checked")
    b_shaped_min: float | None = option(None, kind=float, gt=0, lt=1, unit="-",
                                        doc="the shaped design's b(G_s, K_s) must be at least "
                                            "this (0.3, i.e. γ ≤ 3.3, is the usual rule); "
                                            "none: reported, not checked")


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """The inner loop that runs in the simulator around the reduced K."""

    law: str = option("rates", kind=str, choices=("rates", "exact"),
                      doc="feedback-linearising law u = α(x) + β(x) v: `rates` cancels the "
                          "gyroscopic terms, `exact` also the attitude kinematics")
    clipping: str = option("priority", kind=str, choices=("priority", "naive", "none"),
                           doc="when the rotor opposite the lost one would need negative thrust:"
                               " `priority` holds it at 0 and keeps thrust and the free moment "
                               "(the yaw rate gives way); `naive` clips each force alone; "
                               "`none`: no zero-thrust floor (F ≤ F_max only) and signed speed "
                               "commands, for rotors that can pull (`vehicle.reversible_rotors`)")
    force_rate_max: float = option(0.0, kind=float, ge=0, unit="N/s",
                                   doc="largest rate of change of each rotor force; 0: none")
    altitude_kp: float = option(4.0, kind=float, ge=0, unit="1/s²", doc="altitude loop P gain")
    altitude_kd: float = option(3.0, kind=float, ge=0, unit="1/s", doc="altitude loop D gain")
    altitude_ki: float = option(0.0, kind=float, ge=0, unit="1/s³", doc="altitude loop I gain")


@dataclass(frozen=True, kw_only=True)
class InitialStatesSpec:
    """Random initial states about the trim point (seeded)."""

    count: int = option(100, kind=int, ge=1, doc="number of Monte-Carlo runs per fidelity")
    distribution: str = option("uniform", kind=str, choices=("uniform", "normal"),
                               doc="uniform on [−a, a] or normal with standard deviation a")
    attitude: float = option(0.1, kind=float, ge=0, unit="rad", doc="a for roll and pitch")
    rates: float = option(0.5, kind=float, ge=0, unit="rad/s", doc="a for p and q")
    yaw_rate: float = option(2.0, kind=float, ge=0, unit="rad/s",
                             doc="a for r about its trim value r̄")


@dataclass(frozen=True, kw_only=True)
class WindSpec:
    """Wind, at every fidelity (an environment condition, like the initial states)."""

    mean: tuple = option((0.0, 0.0, 0.0), kind="floats", length=3, unit="m/s",
                         doc="mean wind velocity in the world frame (acts through the vehicle's "
                             "translational drag)")
    turbulence: float = option(0.0, kind=float, ge=0, unit="m/s",
                               doc="gust intensity (standard deviation)")


@dataclass(frozen=True, kw_only=True)
class NoiseSpec:
    """Sensor noise (realistic fidelity only), standard deviations."""

    attitude: float = option(0.0, kind=float, ge=0, unit="rad", doc="on the attitude")
    rates: float = option(0.0, kind=float, ge=0, unit="rad/s", doc="on the body rates")


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """An extra fault besides the model's rotor loss."""

    kind: str = option(kind=str, choices=("partial",), doc="`partial`: a rotor loses "
                                                          "effectiveness")
    rotor: int = option(kind=int, ge=1, doc="1-based rotor index")
    effectiveness: float = option(1.0, kind=float, ge=0, le=1, unit="-",
                                  doc="remaining fraction of thrust")
    at: float = option(0.0, kind=float, ge=0, unit="s", doc="onset time")


@dataclass(frozen=True, kw_only=True)
class RequirementSpec:
    """One pass/fail requirement."""

    metric: str = option(kind=str, choices=tuple(METRICS), doc="what is measured (see below)")
    max: float = option(kind=float, ge=0, unit="metric's unit", doc="largest acceptable value")
    after: float = option(0.0, kind=float, ge=0, unit="s", doc="evaluate for t >= after")
    fidelity: tuple = option(("ideal", "realistic"), kind="strs",
                             choices=("ideal", "realistic"), doc="where it must hold")


@dataclass(frozen=True, kw_only=True)
class VerificationSpec:
    """Nonlinear-simulation verification campaign."""

    duration: float = option(kind=float, gt=0, unit="s", doc="simulated time")
    physics_hz: float = option(2000.0, kind=float, gt=0, unit="Hz", doc="physics rate")
    controller_hz: float = option(500.0, kind=float, gt=0, unit="Hz",
                                  doc="controller rate (realistic fidelity; ideal runs at the "
                                      "physics rate)")
    fidelity: tuple = option(("ideal", "realistic"), kind="strs",
                             choices=("ideal", "realistic"), doc="fidelity levels to run")
    delay: bool = option(True, kind=bool,
                         doc="one-sample computation delay at realistic fidelity")
    seed: int = option(0, kind=int, ge=0, doc="random seed (`--seed` overrides it)")
    initial_states: InitialStatesSpec = option(InitialStatesSpec, kind=InitialStatesSpec,
                                               doc="random initial states")
    wind: WindSpec = option(WindSpec, kind=WindSpec, doc="wind")
    noise: NoiseSpec = option(NoiseSpec, kind=NoiseSpec, doc="sensor noise")
    faults: tuple = option((), kind=("list", FaultSpec), doc="extra faults")
    requirements: tuple = option((), kind=("list", RequirementSpec),
                                 doc="pass/fail requirements")

    def __post_init__(self):
        errs = []
        if self.controller_hz > self.physics_hz:
            errs.append(SpecError("controller_hz", f"got {self.controller_hz:g}; expected at most "
                                                   f"physics_hz = {self.physics_hz:g} Hz"))
        else:
            ratio = self.physics_hz / self.controller_hz
            if abs(ratio - round(ratio)) > 1e-9:
                errs.append(SpecError("controller_hz", f"got {self.controller_hz:g}; expected a "
                                                       f"divisor of physics_hz = "
                                                       f"{self.physics_hz:g} Hz"))
        for i, req in enumerate(self.requirements):
            missing = [f for f in req.fidelity if f not in self.fidelity]
            if missing:
                errs.append(SpecError(f"requirements[{i}].fidelity",
                                      f"got {list(req.fidelity)}; {', '.join(missing)} is not in "
                                      f"verification.fidelity = {list(self.fidelity)}, so it "
                                      f"would never be checked"))
            if req.after >= self.duration:
                errs.append(SpecError(f"requirements[{i}].after",
                                      f"got {req.after:g} s; expected less than duration = "
                                      f"{self.duration:g} s"))
        if errs:
            raise DesignErrors(errs)


@dataclass(frozen=True, kw_only=True)
class ReportSpec:
    """The report."""

    formats: tuple = option(("html",), kind="strs", choices=("html", "pdf"),
                            doc="`html`, `pdf` or both (`--format` overrides it)")
    title: str = option("", kind=str, doc="report title; empty: the design's description")


@dataclass(frozen=True, kw_only=True)
class Design:
    """A whole design file, resolved (defaults filled in)."""

    schema_version: int = option(kind=int, choices=(SCHEMA_VERSION,),
                                 doc=f"must be {SCHEMA_VERSION}")
    name: str = option(kind=str, doc="short name; default: the file name without .toml")
    description: str = option("", kind=str, doc="one line on what the design is")
    vehicle: VehicleSpec = option(kind=VehicleSpec, doc="the vehicle")
    model: ModelSpec = option(kind=ModelSpec, doc="the design model")
    synthesis: SynthesisSpec = option(kind=SynthesisSpec, doc="the synthesis")
    reduction: ReductionSpec = option(ReductionSpec, kind=ReductionSpec, doc="order reduction")
    certificates: CertificatesSpec = option(CertificatesSpec, kind=CertificatesSpec,
                                            doc="certificates")
    controller: ControllerSpec = option(ControllerSpec, kind=ControllerSpec,
                                        doc="the inner loop around K in the simulator")
    verification: VerificationSpec = option(kind=VerificationSpec,
                                            doc="verification campaign")
    report: ReportSpec = option(ReportSpec, kind=ReportSpec, doc="the report")

    def to_dict(self) -> dict:
        """The resolved design as plain TOML-able data."""
        return to_plain(self)

    @property
    def hash(self) -> str:
        """sha256 of the resolved design (hex)."""
        return design_hash(self)


def _check_vehicle(design: Design, file: str | None) -> list[SpecError]:
    """Check the preset name and override keys against workbench.vehicles, if it is there."""
    try:
        from ..vehicles import list_presets
    except ImportError:  # the vehicles room is missing: the run's vehicle stage will say so
        return []
    import difflib

    errors = []
    presets = list(list_presets())
    if design.vehicle.preset not in presets:
        hint = difflib.get_close_matches(design.vehicle.preset, presets, n=1)
        errors.append(SpecError("vehicle.preset", f"got {design.vehicle.preset!r}; expected one of "
                                + ", ".join(presets)
                                + (f"; did you mean {hint[0]!r}?" if hint else ""), file=file))
        return errors
    try:
        from ..vehicles import OVERRIDES
    except ImportError:
        return errors
    names = list(OVERRIDES)
    for key, _ in design.vehicle.overrides:
        if key not in names:
            hint = difflib.get_close_matches(key, names, n=1)
            errors.append(SpecError(f"vehicle.overrides.{key}", "unknown override"
                                    + (f"; did you mean {hint[0]!r}?" if hint
                                       else f"; expected one of {', '.join(names)}"), file=file))
    if not errors:  # the values themselves: the vehicle must build
        from ..errors import ModelError
        from ..vehicles import load

        try:
            load(design.vehicle.preset, **design.vehicle.overrides.as_dict())
        except ModelError as exc:
            errors.append(SpecError("vehicle.overrides", str(exc), file=file))
    return errors


def parse_design(raw: dict, *, file: str | None = None, name: str | None = None,
                 check_vehicle: bool = True) -> Design:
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

    Raises
    ------
    DesignErrors
        With every error found (exit code 2).
    """
    errors: list[SpecError] = []
    context = {"name": name} if name is not None else {}
    design = build(Design, raw, "", file, errors, context)
    if design is not None and check_vehicle:
        errors.extend(_check_vehicle(design, file))
    if errors:
        raise DesignErrors(errors, file)
    return design


def load_design(path: str | os.PathLike, *, seed: int | None = None) -> Design:
    """Read and check a design file.

    Parameters
    ----------
    path : path-like
        The ``.toml`` file.
    seed : int, optional
        Overrides ``verification.seed``.

    Returns
    -------
    Design

    Raises
    ------
    DesignErrors
        Every problem in the file, each naming the file and the dotted key.
    """
    p = Path(path)
    file = str(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise DesignErrors([SpecError("<file>", f"cannot read: {exc.strerror}", file=file)], file)
    try:
        raw = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DesignErrors([SpecError("<toml>", f"not valid TOML: {exc}", file=file)], file)
    design = parse_design(raw, file=file, name=p.stem)
    return with_seed(design, seed) if seed is not None else design


def with_seed(design: Design, seed: int) -> Design:
    """A copy of ``design`` with ``verification.seed`` replaced."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError("verification.seed", f"got {seed!r}; expected an integer >= 0")
    return dataclasses.replace(design, verification=dataclasses.replace(design.verification,
                                                                        seed=seed))


def with_changes(design: Design, changes: dict) -> Design:
    """A copy of ``design`` with values replaced by dotted key, checked like a file.

    Parameters
    ----------
    design : Design
    changes : dict
        Dotted key -> new value, e.g. ``{"verification.initial_states.count": 10}``.

    Raises
    ------
    DesignErrors
        When a key does not exist or a value is invalid.

    Examples
    --------
    >>> d = parse_design({"schema_version": 1, "name": "x", "vehicle": {"preset": "bebop2"},
    ...                   "model": {"kind": "rotor_failure", "failed_rotor": 4},
    ...                   "synthesis": {"method": "loopsyn"},
    ...                   "verification": {"duration": 5.0}}, check_vehicle=False)
    >>> with_changes(d, {"verification.duration": 1.0}).verification.duration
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
    return parse_design(raw, check_vehicle=False)


def design_hash(design: Design) -> str:
    """sha256 (hex) of the resolved design's canonical JSON."""
    blob = json.dumps(design.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(blob.encode()).hexdigest()


# --- a TOML writer for the plain shapes a Design has ------------------------------------------

def _toml_scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(d: dict, prefix: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in d.items()
               if not isinstance(v, dict) and not (isinstance(v, list) and v
                                                   and all(isinstance(x, dict) for x in v))}
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_scalar(v)}")
    for k, v in d.items():
        if k in scalars:
            continue
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{key}]")
            _toml_table(v, key, lines)
        else:
            for item in v:
                lines.append("")
                lines.append(f"[[{key}]]")
                _toml_table(item, key, lines)


def design_to_toml(design: Design) -> str:
    """The resolved design as TOML text; ``load_design`` of it gives ``design`` back."""
    lines = [f"# resolved design {design.name}, sha256 {design.hash}"]
    _toml_table(design.to_dict(), "", lines)
    return "\n".join(lines) + "\n"


def schema_markdown() -> str:
    """A Markdown table of every key: dotted key, type, unit, default, meaning."""
    out = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for key, tname, unit, default, doc in schema_rows(Design):
        cells = [f"`{key}`", tname, unit, default, doc]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    out.append("")
    out.append("Requirement metrics (`verification.requirements[].metric`):")
    out.append("")
    out.append("| metric | unit | meaning |")
    out.append("|---|---|---|")
    for k, (u, m) in METRICS.items():
        out.append(f"| `{k}` | {u} | {m.replace('|', chr(92) + '|')} |")
    return "\n".join(out) + "\n"
