"""Linearisation: trims with actuator feasibility, Jacobians, hover models, the rotor-failure model.

Trim (hover of any preset; a quadrotor's spinning hover after a rotor loss)
    :func:`trim` -> :class:`Trim` (with its :class:`Feasibility`); raises
    :class:`~workbench.errors.InfeasibleTrim` with the numbers unless ``ignore_limits=True``.
    Rotor numbers are 1-based ("rotor 4"), as in the papers and the vehicle files.
Jacobians of the simulator model
    :func:`linearize` (named python-control ``StateSpace``; inputs rotor speeds, thrusts,
    wrench through the mixer, or the rotor-failure inputs), :func:`jacobian` (central
    differences with per-variable steps and one-sided stencils at bounds, or complex step).
Hover models
    :func:`hover_model` (12 states [x y z vx vy vz φ θ ψ p q r], analytic or numerical,
    rotor or wrench inputs, flaps for the spherical UAV), :func:`flap_jacobian`.
Rotor-failure model (Lanzon, Freddi and Longhi; docs/studies/crazyflie_wind_and_rotor_failure.md)
    :func:`rotor_failure_model` -> :class:`RotorFailureModel` (A_r, B_r, C as a StateSpace,
    r̄, σ, force/speed maps, the α(x)/β(x) laws, :class:`Scaling`).
Actuators
    :func:`actuator_model` (motor lag and a first-order Padé delay per input, for design
    plants that include the actuators).
Structural checks
    :func:`check_minimal` (ModelError naming any uncontrollable/unobservable mode),
    :func:`pbh_check`.

Examples
--------
>>> import workbench as wb
>>> from workbench import linearize
>>> rf = linearize.rotor_failure_model("bebop2", failed_rotor=4)
>>> round(rf.r_bar, 2), rf.trim.feasibility.verdict
(-54.55, True)
"""

from ._actuators import actuator_model  # motor lag and sampling delay for design plants
from ._checks import check_minimal, pbh_check  # controllability / observability
from ._hover import flap_jacobian, hover_model  # analytic hover models
from ._jacobian import FULL_STATES, REDUCED_STATES, jacobian, linearize  # numerical Jacobians
from ._rotor_failure import RotorFailureModel, Scaling, rotor_failure_model  # Lanzon model
from ._trim import Feasibility, Trim, opposite_rotor, trim  # trims and feasibility

__all__ = [
    "trim",
    "Trim",
    "Feasibility",
    "opposite_rotor",
    "linearize",
    "jacobian",
    "FULL_STATES",
    "REDUCED_STATES",
    "hover_model",
    "flap_jacobian",
    "rotor_failure_model",
    "RotorFailureModel",
    "Scaling",
    "actuator_model",
    "check_minimal",
    "pbh_check",
]
