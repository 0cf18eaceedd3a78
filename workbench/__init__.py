"""workbench — control design for multirotor flight control with robust synthesis.

The table of contents, by pipeline stage (docs/architecture.md). Subpackages are
imported on first use, so ``import workbench`` stays cheap and ``workbench
check`` does not pay for the simulator's JIT or the LMI solvers.

Stage by stage
--------------
============  ==========================================================================
vehicles      ``load``, ``list_presets``, ``Vehicle``, ``Rotor`` — presets with units and sources
dynamics      ``Model``, ``Env``, ``Mixer`` — the batched nonlinear model, allocation,
              disturbances (wind, gusts, Dryden, sensor noise) and faults
linearize     ``trim``, ``linearize``, ``hover_model``, ``rotor_failure_model``
synthesis     ``ncfsyn``, ``loopsyn``, ``target_loop``, ``hinfsyn``, ``margins``,
              ``ncfmargin``, ``nugap``, ``hsvd``, ``balred``, ``ncfmr``, ``reduce_controller``
adaptive      projection operator, IT2 fuzzy-neural network, RBF-NN disturbance observer,
              Razinkova's adaptive terms with the analysed gain
certify       LMI certificates (cvxpy + Clarabel) and trajectory checks
controllers   what runs in the simulator: cascaded PD and PID, adaptive PD, the rotor-failure
              and hover H∞ inner loops (all follow ``protocols.Controller``)
sim           ``simulate``, ``Fidelity``, ``SimResult`` — the multirate engine
pipeline      design files (variants, scenarios), controller kinds, stages and the runner
              behind ``workbench run``
report        figures, HTML and PDF reports from a saved run folder
neutral       ``errors``, ``results``, ``protocols``, ``runs``: exceptions and exit codes,
              the one result base and encoding, the controller protocol, the run-folder layout
============  ==========================================================================

Examples
--------
>>> import workbench as wb
>>> round(float(wb.vehicles.load("crazyflie21").mass), 3)
0.03
"""

from __future__ import annotations

import importlib

from . import errors as errors  # the exception family and CLI exit codes
from . import results as results  # the one result base and JSON encoding

__version__ = "0.1.0"

_SUBPACKAGES = (
    "vehicles",  # vehicle data
    "dynamics",  # nonlinear model
    "linearize",  # trim + linearise
    "synthesis",  # H∞ loop shaping, margins, reduction
    "adaptive",  # adaptive laws
    "certify",  # certificates
    "controllers",  # controllers for the simulator
    "sim",  # simulation engine
    "pipeline",  # design pipeline
    "report",  # reports
)

# Public names re-exported at the top level, grouped by stage: name -> subpackage.
_NAMES = {
    # vehicles
    "load_vehicle": ("vehicles", "load"),
    "Vehicle": ("vehicles", "Vehicle"),
    "Rotor": ("vehicles", "Rotor"),
    # dynamics
    "Model": ("dynamics", "Model"),
    "Env": ("dynamics", "Env"),
    "Mixer": ("dynamics", "Mixer"),
    # linearize
    "trim": ("linearize", "trim"),
    "linearize": ("linearize", "linearize"),
    "hover_model": ("linearize", "hover_model"),
    "rotor_failure_model": ("linearize", "rotor_failure_model"),
    # synthesis
    "ncfsyn": ("synthesis", "ncfsyn"),
    "loopsyn": ("synthesis", "loopsyn"),
    "target_loop": ("synthesis", "target_loop"),
    "margins": ("synthesis", "margins"),
    "ncfmargin": ("synthesis", "ncfmargin"),
    "nugap": ("synthesis", "nugap"),
    "hsvd": ("synthesis", "hsvd"),
    "balred": ("synthesis", "balred"),
    "ncfmr": ("synthesis", "ncfmr"),
    "reduce_controller": ("synthesis", "reduce_controller"),
    # sim
    "simulate": ("sim", "simulate"),
    "Fidelity": ("sim", "Fidelity"),
    "SimResult": ("sim", "SimResult"),
    # pipeline
    "load_design": ("pipeline", "load_design"),
    "run": ("pipeline", "run"),
}

__all__ = ["errors", "results", "__version__", *_SUBPACKAGES, *_NAMES]


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    if name in _NAMES:
        sub, attr = _NAMES[name]
        value = getattr(importlib.import_module(f".{sub}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'workbench' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
