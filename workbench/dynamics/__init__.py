"""Dynamics: the batched nonlinear multirotor model and what acts on it.

Model (one numba kernel for the RK4 step and the right-hand side)
    :class:`Model` (``rhs``, ``step``, ``hover_state``, ``hover_input``), :class:`Env`
    (per-vehicle wind, external torque, faults, fidelity flags), state slices
    :data:`POS`, :data:`VEL`, :data:`QUAT`, :data:`RATE` (``Model.ROTOR``, ``Model.FLAP``).
Attitude helpers (quaternion scalar first, body -> world; ZYX Euler [roll, pitch, yaw])
    :func:`rotation_matrix`, :func:`quat_to_euler`, :func:`quat_to_roll_pitch`, :func:`euler_to_quat`,
    :func:`quat_multiply`.
Allocation (``workbench.dynamics.allocation``)
    :class:`Mixer` (``wrench``, ``allocate(W, strategy="naive" | "compensate")``),
    :func:`effectiveness`.
Disturbances (``workbench.dynamics.disturbances``) and faults (``workbench.dynamics.faults``)
    wind forces, gusts, Dryden turbulence, sensor noise; timed rotor loss, partial
    effectiveness, inertia change.

Examples
--------
The hover state is an equilibrium of the nonlinear model.

>>> import numpy as np
>>> import workbench as wb
>>> from workbench import dynamics
>>> model = dynamics.Model(wb.vehicles.load("crazyflie21"))
>>> x = model.hover_state(1)
>>> bool(np.abs(model.rhs(0.0, x, model.hover_input(1))[:, :13]).max() < 1e-9)
True
"""

from ._model import POS, QUAT, RATE, VEL, Env, Model  # the batched model
from ._kernel import step_serial as step_kernel  # RK4 steps, callable from compiled loops
from ._rotation import (  # attitude
    euler_to_quat,
    quat_multiply,
    quat_to_euler,
    quat_to_roll_pitch,
    rotation_matrix,
)
from .allocation import STRATEGIES, Mixer, effectiveness  # mixers and clipping strategies
from . import allocation, disturbances, faults  # submodules: mixers, wind/noise, timed faults

__all__ = [
    "Model",
    "Env",
    "step_kernel",
    "POS",
    "VEL",
    "QUAT",
    "RATE",
    "rotation_matrix",
    "quat_to_euler",
    "quat_to_roll_pitch",
    "euler_to_quat",
    "quat_multiply",
    "Mixer",
    "effectiveness",
    "STRATEGIES",
    "allocation",
    "disturbances",
    "faults",
]
