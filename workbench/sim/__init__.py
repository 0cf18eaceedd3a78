"""Simulation: the multirate engine, fidelity levels, results and campaigns.

Engine
    :func:`simulate` — N vehicles in closed loop, fixed-step RK4 physics, controllers
    and sensors at their own rates with zero-order hold, per-vehicle divergence detection;
    :func:`vehicle_seed` (the seed of one vehicle of a batch, to rerun it alone);
    :func:`release_history_buffers` (drop this thread's reusable history buffers);
    :class:`Controller` (``workbench.protocols.Controller``, what it calls).
Settings
    :class:`Fidelity` (presets :meth:`Fidelity.ideal`, :meth:`Fidelity.realistic`),
    :class:`Sensors` (rates and noise), :class:`Bounds` (divergence bounds),
    :data:`CLIPPING_STRATEGIES`.
Results
    :class:`SimResult` (frozen; histories, outcomes, metric helpers, ``to_dict``/``arrays``),
    :class:`Outcome` (``"ok"``, ``"diverged"``, ``"left_box"`` with human messages).
Campaigns
    :func:`run_campaign` — independent tasks over any ``concurrent.futures.Executor``
    (in-process, process pool, Dask), one ``SeedSequence`` child per task; :class:`Campaign`.
Helpers
    :func:`tilt_angle` (Euler angles: ``workbench.dynamics.quat_to_euler``);
    :func:`batched_values` (a disturbance's ``values`` when it stands for its ``sample``);
    :func:`child_seed` (a SeedSequence's descendant from its spawn key, not counted against
    it: the streams of a batch's vehicles, a campaign's chunks and flights).

Examples
--------
>>> from workbench import sim
>>> sim.Fidelity.ideal().saturation, sim.Fidelity.realistic().saturation
(False, True)
"""

from ..protocols import Controller  # what simulate() calls
from ._campaign import Campaign, run_campaign  # campaigns over an Executor
from ._engine import release_history_buffers, simulate, vehicle_seed  # the engine
from ._fidelity import CLIPPING_STRATEGIES, Bounds, Fidelity, Sensors  # settings
from ._geometry import tilt_angle  # attitude helper
from ._plant import batched_values, child_seed  # disturbance samples; seed descendants
from ._result import Outcome, SimResult  # results

__all__ = [
    "simulate",
    "vehicle_seed",
    "release_history_buffers",
    "Controller",
    "Fidelity",
    "Sensors",
    "Bounds",
    "CLIPPING_STRATEGIES",
    "SimResult",
    "Outcome",
    "tilt_angle",
    "batched_values",
    "child_seed",
    "run_campaign",
    "Campaign",
]
