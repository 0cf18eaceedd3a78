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
    """

    name: str
    func: Callable[..., Any]
    needs: tuple = ()
    title: str = ""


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
    """Add ``kind`` to the registry (a kind module calls this at import)."""
    if kind.name in _REGISTRY and _REGISTRY[kind.name] is not kind:
        raise ValueError(f"controller kind {kind.name!r} is registered twice")
    _REGISTRY[kind.name] = kind
    return kind


def all_kinds() -> Mapping[str, Kind]:
    """Every registered kind, by name (imports the modules of ``pipeline/kinds/`` once)."""
    global _DISCOVERED
    if not _DISCOVERED:
        pkg = importlib.import_module(f"{__package__}.kinds")

        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
            if not info.name.startswith("_"):
                importlib.import_module(f"{pkg.__name__}.{info.name}")
        _DISCOVERED = True
    return dict(_REGISTRY)


def get_kind(name: str) -> Kind:
    """The kind ``name`` (KeyError naming the known kinds otherwise)."""
    reg = all_kinds()
    if name not in reg:
        raise KeyError(f"unknown controller kind {name!r}; known: {', '.join(sorted(reg))}")
    return reg[name]
