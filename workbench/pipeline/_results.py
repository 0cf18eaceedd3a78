"""Typed results of the common stages (vehicle, model, verification).

One frozen dataclass per stage, read by attribute.  Live objects (the Vehicle,
the linearisation, python-control systems, controllers, SimResults) are
:func:`~workbench.results.live` fields: on the object, never in the run folder.
A kind's own stage results live in its module under ``pipeline/kinds/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..results import Check, Result, live

__all__ = ["VehicleResult", "ModelResult", "FlightResult", "VerificationResult", "Check"]


@dataclass(frozen=True, eq=False)
class VehicleResult(Result):
    """Stage ``vehicle``: the Vehicle as specified and the one simulated.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> veh.preset, veh.n_rotors, veh.mass
    ('crazyflie21', 4, 0.03)
    """

    preset: str
    name: str
    description: str
    overrides: dict
    n_rotors: int
    mass: float
    parameters: tuple  # ({name, value, unit, source, guess}, ...)
    limits_ignored: bool
    vehicle: Any = live()
    sim_vehicle: Any = live()  # without speed limits and thrust cap when model.ignore_limits


@dataclass(frozen=True, eq=False)
class ModelResult(Result):
    """Stage ``model``: trim, feasibility and the plant the variants are designed on.

    ``plant`` is in physical units; ``scaled`` is ``Dy⁻¹ plant Du`` (the rotor-failure
    model's own scaling, or the hover scaling); :meth:`design_plant` adds the actuator
    model of ``model.actuator`` for a controller rate.

    Examples
    --------
    The Crazyflie cannot hold the spinning hover after losing rotor 4: the model stage says so.

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> model = pipeline.build_model(design, pipeline.build_vehicle(design))
    >>> model.kind, model.feasible, "2529" in model.explanation
    ('rotor_failure', False, True)
    """

    kind: str
    description: str
    failed_rotor: int | None
    opposite_rotor: int | None
    feasible: bool
    explanation: str
    limits_ignored: bool
    trim: tuple  # ({name, value, unit}, ...)
    r_bar: float
    states: tuple
    inputs: tuple
    outputs: tuple
    scalings: dict
    actuator: dict | None  # {tau_m, pade_order} when model.actuator
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    trim_speeds: np.ndarray
    trim_state: np.ndarray
    linear: Any = live()  # the linearize room's model object (RotorFailureModel / hover)
    plant: Any = live()
    scaled: Any = live()
    check_list: tuple = live(())

    def design_plant(self, rate_hz: float):
        """The scaled plant, in series with the actuator model when ``model.actuator``.

        The delay is 1.5 samples at ``rate_hz`` (ZOH plus one sample of computation
        delay), approximated by a first-order Padé on each input.
        """
        if self.actuator is None:
            return self.scaled
        from ..linearize import actuator_model

        A = actuator_model(self.scaled.ninputs, self.actuator["tau_m"], 1.5 / rate_hz)
        return self.scaled * A

    def checks(self) -> tuple:
        return self.check_list


@dataclass(frozen=True, eq=False)
class FlightResult(Result):
    """One variant flying one scenario at one fidelity (summary; arrays are in the stage).

    Examples
    --------
    The flights of a run are in its ``verification`` stage, one per variant, scenario and
    fidelity (``tests/pipeline`` runs them; here only the type).

    >>> from workbench.pipeline import FlightResult
    >>> "variant" in FlightResult.__dataclass_fields__ and "fidelity" in FlightResult.__dataclass_fields__
    True
    """

    variant: str
    scenario: str
    fidelity: str
    n: int
    outcomes: dict
    metrics: dict
    worst_run: int
    seconds: float
    messages: tuple
    quantities: dict  # flight-specific numbers, e.g. opposite_rotor_zero_fraction


@dataclass(frozen=True, eq=False)
class VerificationResult(Result):
    """Stage ``verification``: every variant × scenario × fidelity, with the same seeds.

    Examples
    --------
    >>> from workbench.pipeline import VerificationResult
    >>> {"flights", "data"} <= set(VerificationResult.__dataclass_fields__)
    True
    """

    variants: dict
    scenarios: dict
    fidelities: tuple
    fidelity_settings: dict
    metrics: dict
    metric_names: tuple
    flights: tuple  # FlightResult, ...
    data: dict = field(default_factory=dict)  # "<V>/<S>/<F>/<name>" -> ndarray
    results: Any = live()  # (V, S, F) -> SimResult
    controllers: Any = live()  # V -> controller
    check_list: tuple = live(())

    def to_dict(self) -> dict:
        out = super().to_dict()
        out["flights"] = [f.to_dict() for f in self.flights]
        return out

    def arrays(self) -> dict:
        return dict(self.data)

    def flight(self, variant: str, scenario: str, fidelity: str) -> FlightResult:
        for f in self.flights:
            if (f.variant, f.scenario, f.fidelity) == (variant, scenario, fidelity):
                return f
        raise KeyError(f"no flight {variant}/{scenario}/{fidelity}")

    def checks(self) -> tuple:
        return self.check_list
