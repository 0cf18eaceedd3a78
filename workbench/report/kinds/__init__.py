"""Report sections of the controller variants, one module per controller kind.

Every module in this package is imported when the package is, and registers the
section function of the kinds it knows::

    from . import register
    from .._blocks import Heading, Para, Table, Figure, StageState

    @register("my_kind")
    def section(run, variant):
        stage = f"{variant}/design"
        out = [StageState(stage)]
        res = run.stage(stage)
        if res:
            out.append(Para(f"Order {res['order']}."))
        return out

A section function takes the :class:`workbench.runs.SavedRun` and the variant's
name and returns a list of blocks (:mod:`workbench.report._blocks`); figures are
:class:`~workbench.report._blocks.Figure` blocks whose ``draw`` reads the run's
arrays (``needs`` lists their keys, so a missing one shows a note naming it).
Adding a kind is adding a module here.

A variant of a kind no module knows gets :func:`generic`: each of its stages'
scalar results in a table.  A section function that raises does not stop the
report; its error is shown in the variant's section.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable

from .._blocks import Note, Para, StageState, Table, fmt, stage_record
from ...runs import SavedRun

__all__ = ["KINDS", "register", "section_for", "variant_blocks", "generic", "variant_stages"]

#: kind name -> section function ``(run, variant) -> list of blocks``.
KINDS: dict[str, Callable] = {}


def register(*kinds: str):
    """Decorator: the function is the report section of variants of these kinds."""
    if not kinds:
        raise TypeError("register: name at least one controller kind")

    def deco(fn: Callable) -> Callable:
        for k in kinds:
            KINDS[k] = fn
        return fn

    return deco


def section_for(kind: str) -> Callable:
    """The section function of ``kind`` (:func:`generic` for a kind no module knows)."""
    return KINDS.get(kind, generic)


def variant_stages(run: SavedRun, variant: str) -> list[str]:
    """The ids of the variant's own stages, in the order they ran."""
    pre = variant + "/"
    order = list(run.results.get("stage_order", []))
    order += sorted(s for s in run.results.get("stages", {}) if s not in order)
    return [s for s in order if s.startswith(pre)]


def _scalar(v) -> bool:
    return v is None or isinstance(v, (str, bool, int, float, complex))


def generic(run: SavedRun, variant: str) -> list:
    """Each stage of the variant with the scalar fields of its result."""
    from .._blocks import variant_info

    kind = variant_info(run, variant)["kind"]
    out: list = [
        Para(
            f"No report section knows controller kind {kind!r}; the scalar results "
            f"of its stages follow."
        )
    ]
    stages = variant_stages(run, variant)
    if not stages:
        out.append(Note(f"The run has no stage of variant {variant!r}."))
    for st in stages:
        rec = stage_record(run, st) or {}
        out += [Para(f"Stage {st} ({rec.get('title', st)})."), StageState(st)]
        res = run.stage(st)
        if res is None:
            continue
        rows = tuple((k, fmt(v)) for k, v in res.items() if _scalar(v))
        rows += tuple(
            (k, fmt(v))
            for k, v in res.items()
            if isinstance(v, list) and v and all(_scalar(x) for x in v) and len(v) <= 12
        )
        if rows:
            out.append(Table(("field", "value"), rows))
        else:
            out.append(Para("Its result has no scalar fields."))
    return out


def variant_blocks(run: SavedRun, variant: str) -> list:
    """The blocks of the variant's section; an error in its section function is shown, not raised."""
    from .._blocks import variant_info

    kind = variant_info(run, variant)["kind"]
    fn = section_for(kind)
    try:
        return list(fn(run, variant))
    except Exception as exc:  # a report shows a broken section rather than no report
        blocks = [
            Note(
                f"The report section of kind {kind!r} could not be built: "
                f"{type(exc).__name__}: {exc}",
                "error",
            )
        ]
        if fn is not generic:
            try:
                blocks += generic(run, variant)
            except Exception:  # noqa: BLE001 - the error above is what matters
                pass
        return blocks


def _discover() -> None:
    for mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not mod.name.startswith("_"):
            importlib.import_module(f"{__name__}.{mod.name}")


_discover()
