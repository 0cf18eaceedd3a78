"""Controllers that run inside the simulator.

Each implements :class:`workbench.protocols.Controller` (re-exported here as
``Controller``): ``rate_hz``, ``reset(n)`` and ``update(t, y, ref) -> u`` on batched
arrays, y (N, nx) the state layout, u (N, nu) rotor-speed (and flap) commands; plus
``at_rate(hz)`` where its discrete dynamics depend on the sample time.

Examples
--------
Every controller follows the protocol the simulator calls.

>>> import workbench as wb
>>> from workbench import controllers
>>> pd = controllers.CascadedPD(wb.vehicles.load("crazyflie21"))
>>> isinstance(pd, controllers.Controller), pd.rate_hz
(True, 500.0)
"""

from ..protocols import Controller  # the controller protocol every class here implements

from .pd import (
    CascadedPD,
    allocation_matrix,
)  # cascaded PD position/attitude (Crazyflie study eqs 6-9)
from .adaptive_pd import AdaptivePD, axis_loops  # PD + Razinkova adaptive terms (Crazyflie study)
from .rotor_failure import (  # H∞ inner loop after a rotor failure (Lanzon et al.)
    AltitudeGains,
    RotorFailureController,
    tustin_to_continuous,
)
from .hover_loop import (
    HoverLoopController as HoverLoopController,
)  # H∞ loop-shaping altitude/attitude loop at hover

__all__ = [
    "Controller",
    "CascadedPD",
    "allocation_matrix",
    "AdaptivePD",
    "axis_loops",
    "RotorFailureController",
    "AltitudeGains",
    "tustin_to_continuous",
]
