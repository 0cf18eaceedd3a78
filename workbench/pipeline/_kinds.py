"""The registry of controller kinds: adding a kind is adding a module to ``pipeline/kinds/``.

A kind is one module in :mod:`workbench.pipeline.kinds` that calls :func:`register`
with a :class:`Kind`: the pydantic model of its design-file table (with a
``kind: Literal["<name>"]`` field, the discriminator), the plant models it can
be designed on, its own stages (synthesis, tuning, gains …, run once per
variant), and the function that builds the controller the simulator flies.  The
runner and the verification stage never name a kind; the report has a matching
section registry of its own (``workbench/report/kinds/``).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Kind", "VariantStage", "VariantContext", "register", "all_kinds", "get_kind"]


@dataclass(frozen=True)
class VariantStage:
    """One stage a kind runs per variant.

    Attributes
    ----------
    name : str
        Short name; the stage id in the run folder is ``"<variant>/<name>"``.
    func : callable
        ``func(ctx: VariantContext, **inputs) -> Result``; ``inputs`` are the results
        of this variant's earlier stages named in ``needs``.
    needs : tuple of str
    title : str
        Human name for progress bars and the report.
    checks_only : bool
        The stage only checks what the earlier ones made (the certificates): no later stage
        reads its result and the controller flies without it, so the pipeline may run it
        beside the stages after it (:attr:`workbench.pipeline.Stage.checks_only`).

    Examples
    --------
    >>> from workbench.pipeline import get_kind
    >>> [(st.name, st.needs) for st in get_kind("hinf_loopsyn").stages]
    [('synthesis', ()), ('reduction', ('synthesis',)), ('certificates', ('synthesis', 'reduction'))]
    """

    name: str
    func: Callable[..., Any]
    needs: tuple = ()
    title: str = ""
    checks_only: bool = False


@dataclass(frozen=True)
class VariantContext:
    """What a kind's stages and controller factory see of the design.

    Attributes
    ----------
    design : Design
        The whole resolved design.
    name : str
        The variant's name (its key under ``[controllers]``).
    spec : Spec
        The variant's table, as the kind's config model.
    vehicle : VehicleResult
    model : ModelResult

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> ctx = pipeline.variant_context(design, "hinf", veh, pipeline.build_model(design, veh))
    >>> ctx.name, ctx.spec.kind, ctx.vehicle.preset
    ('hinf', 'hinf_loopsyn', 'crazyflie21')
    """

    design: Any
    name: str
    spec: Any
    vehicle: Any
    model: Any


@dataclass(frozen=True)
class Kind:
    """A controller kind.

    Attributes
    ----------
    name : str
        The value of ``kind`` in a design file.
    config : type
        The pydantic model of the variant's table.
    summary : str
        One line for ``workbench list``.
    plants : tuple of str
        ``model.kind`` values it can be designed on / flown with.
    needs : str
        What it needs, for ``workbench list`` (vehicle, plant, references).
    stages : tuple of VariantStage
        Run in order once per variant, after the vehicle and model stages.
    controller : callable
        ``controller(ctx, results) -> Controller``: the controller flown in the
        simulator; ``results`` maps this variant's stage names to their results.
    describe : callable, optional
        ``describe(ctx, results) -> str``: one sentence on the controller as flown.
    analyse : callable, optional
        ``analyse(ctx, results, scenario, fidelity, sim, p_ref) -> [Check]``: checks of
        a flight against the kind's own linear predictions (kind ``"prediction"``).
    check : callable, optional
        ``check(design, variant_name, spec) -> list[(dotted key, message)]``:
        cross-field checks against the rest of the design (run by ``check``).

    Examples
    --------
    >>> from workbench.pipeline import get_kind
    >>> k = get_kind("cascaded_pd")
    >>> k.name, k.plants, [st.name for st in k.stages]
    ('cascaded_pd', ('hover',), ['gains'])
    """

    name: str
    config: type
    summary: str
    plants: tuple
    needs: str
    stages: tuple = ()
    controller: Callable[..., Any] | None = None
    describe: Callable[..., str] | None = field(default=None, compare=False)
    analyse: Callable[..., list] | None = field(default=None, compare=False)
    check: Callable[..., list] | None = field(default=None, compare=False)


_REGISTRY: dict[str, Kind] = {}
_DISCOVERED = False


def register(kind: Kind) -> Kind:
    """Add ``kind`` to the registry (a kind module calls this at import).

    Parameters
    ----------
    kind : Kind
        The kind; another kind of the same name already registered raises ValueError
        (registering the same object again is allowed).

    Returns
    -------
    Kind
        ``kind`` itself.

    Examples
    --------
    Registering a name twice is refused, so a kind cannot be replaced by accident.

    >>> import dataclasses
    >>> from workbench.pipeline import get_kind, register
    >>> try:
    ...     register(dataclasses.replace(get_kind("pid")))
    ... except ValueError as err:
    ...     print("refused")
    refused
    """
    if kind.name in _REGISTRY and _REGISTRY[kind.name] is not kind:
        raise ValueError(f"controller kind {kind.name!r} is registered twice")
    _REGISTRY[kind.name] = kind
    return kind


def all_kinds() -> Mapping[str, Kind]:
    """Every registered kind, by name (imports the modules of ``pipeline/kinds/`` once).

    Returns
    -------
    dict of str -> Kind
        A copy of the registry: kind name -> kind.

    Examples
    --------
    >>> from workbench.pipeline import all_kinds
    >>> {"cascaded_pd", "pid", "hinf_loopsyn"} <= set(all_kinds())
    True
    """
    global _DISCOVERED
    if not _DISCOVERED:
        pkg = importlib.import_module(f"{__package__}.kinds")

        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
            if not info.name.startswith("_"):
                importlib.import_module(f"{pkg.__name__}.{info.name}")
        _DISCOVERED = True
    return dict(_REGISTRY)


def get_kind(name: str) -> Kind:
    """The kind ``name`` (KeyError naming the known kinds otherwise).

    Parameters
    ----------
    name : str
        A registered kind's name (``controllers.<variant>.kind``).

    Returns
    -------
    Kind
        The registered kind.

    Examples
    --------
    >>> from workbench.pipeline import get_kind
    >>> get_kind("hinf_loopsyn").plants
    ('rotor_failure', 'hover')
    """
    reg = all_kinds()
    if name not in reg:
        raise KeyError(f"unknown controller kind {name!r}; known: {', '.join(sorted(reg))}")
    return reg[name]
