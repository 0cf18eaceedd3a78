"""The workbench's exception family.

Every error a user can meet derives from :class:`WorkbenchError` and carries the
CLI exit code it maps to (see ``workbench --help``):

====  ==========================================================
code  meaning
====  ==========================================================
0     every requirement met
1     a requirement or certificate failed (:class:`CertificateFailed`,
      :class:`RequirementFailed`)
2     bad input (:class:`SpecError`, :class:`ModelError`, ``ValueError``)
3     numerical failure (:class:`InfeasibleTrim`, :class:`SynthesisError`,
      :class:`SimulationDiverged`, :class:`NumericalError`)
4     a missing optional dependency (:class:`MissingDependency`)
5     an internal error: a bug in the workbench (the message says where the
      traceback was written and where to report it)
130   interrupted (Ctrl-C / SIGINT); nothing half-written is left behind
141   the output's reader stopped reading (``| head``); the rest of the output was dropped
====  ==========================================================

Messages say *what* and *where*: a design-file error names the file, the dotted
key, the value and what was expected; a numerical failure names the stage and
the quantity.

Examples
--------
>>> from workbench import errors
>>> issubclass(errors.InfeasibleTrim, errors.WorkbenchError), errors.EXIT_BAD_INPUT
(True, 2)
"""

from __future__ import annotations

__all__ = [
    "WorkbenchError",
    "SpecError",
    "ModelError",
    "InfeasibleTrim",
    "SynthesisError",
    "CertificateFailed",
    "RequirementFailed",
    "SimulationDiverged",
    "NumericalError",
    "MissingDependency",
    "EXIT_OK",
    "EXIT_REQUIREMENT",
    "EXIT_BAD_INPUT",
    "EXIT_NUMERICAL",
    "EXIT_MISSING_DEPENDENCY",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
]

EXIT_OK = 0
EXIT_REQUIREMENT = 1
EXIT_BAD_INPUT = 2
EXIT_NUMERICAL = 3
EXIT_MISSING_DEPENDENCY = 4
EXIT_INTERNAL = 5
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, as a shell reports a command its pipe ended


class WorkbenchError(Exception):
    """Base class of every error the workbench raises on purpose."""

    exit_code: int = EXIT_NUMERICAL


class SpecError(WorkbenchError, ValueError):
    """A design file (or a dict given in its place) is wrong.

    Parameters
    ----------
    path : str
        The dotted key, e.g. ``"synthesis.target.crossover"``.
    msg : str
        What is wrong, including the value found and what was expected.
    file : str, optional
        The file the key was read from.
    """

    exit_code = EXIT_BAD_INPUT

    def __init__(self, path: str, msg: str, file: str | None = None):
        self.path = path
        self.msg = msg
        self.file = file
        where = f"{file}: " if file else ""
        super().__init__(f"{where}{path}: {msg}")


class ModelError(WorkbenchError, ValueError):
    """A model handed to the workbench is unusable (wrong shapes, an
    uncontrollable or unobservable mode, an unknown vehicle ...)."""

    exit_code = EXIT_BAD_INPUT


class InfeasibleTrim(WorkbenchError):
    """A trim point needs more than the actuators can give.

    Attributes
    ----------
    details : dict
        Machine-readable numbers: which rotors, needed vs available speed and
        thrust, and the largest feasible mass.
    """

    exit_code = EXIT_NUMERICAL

    def __init__(self, msg: str, details: dict | None = None):
        self.details = dict(details or {})
        super().__init__(msg)


class SynthesisError(WorkbenchError):
    """A synthesis routine cannot return a controller (no stabilising Riccati
    solution, an unstabilisable shaped plant, γ below γ_min ...)."""

    exit_code = EXIT_NUMERICAL


class CertificateFailed(WorkbenchError):
    """A certificate that was required to hold does not."""

    exit_code = EXIT_REQUIREMENT


class RequirementFailed(WorkbenchError):
    """A verification requirement of a design is not met."""

    exit_code = EXIT_REQUIREMENT


class SimulationDiverged(WorkbenchError):
    """A simulation left its validity bounds where that is an error."""

    exit_code = EXIT_NUMERICAL


class NumericalError(WorkbenchError):
    """A numerical routine failed or returned an answer that did not check."""

    exit_code = EXIT_NUMERICAL


class MissingDependency(WorkbenchError, ImportError):
    """An optional dependency is needed for this feature but not installed."""

    exit_code = EXIT_MISSING_DEPENDENCY

    def __init__(self, package: str, feature: str, extra: str | None = None):
        self.package = package
        hint = f' (pip install "workbench[{extra}]")' if extra else ""
        super().__init__(f"{feature} needs the optional package '{package}'{hint}")
