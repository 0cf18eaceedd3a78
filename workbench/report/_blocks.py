"""The pieces a report section is made of, and what every section needs to read a run.

A section is a list of blocks; the template renders each block by its type:

:class:`Heading`
    a sub-heading (``<h3>``);
:class:`Para`
    a paragraph (plain text is escaped; :class:`markupsafe.Markup` is kept);
:class:`Note`
    a highlighted paragraph (``"note"``) or an error (``"error"``);
:class:`Table`
    a table; cells are values (numbers formatted by :func:`fmt`), :class:`Cell`
    or Markup;
:class:`Figure`
    a figure drawn from run arrays (``needs`` names them; when one is missing
    the report shows a note naming it instead of the figure);
:class:`StageState`
    nothing when the stage ran, otherwise its error (failed, skipped, not run);
:class:`Pre`
    preformatted text.

The helpers below (:func:`variants`, :func:`scenarios`, :func:`fidelities`,
:func:`flights`, :func:`stage_record`) give every section the same order of
variants, scenarios and fidelities.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from markupsafe import Markup, escape

from ..runs import SavedRun

__all__ = [
    "Heading",
    "Para",
    "Note",
    "Table",
    "Cell",
    "Figure",
    "StageState",
    "Pre",
    "Section",
    "Markup",
    "escape",
    "fmt",
    "complex_list",
    "slug",
    "stage_record",
    "stage_error",
    "variants",
    "variant_info",
    "scenarios",
    "scenario_info",
    "fidelities",
    "flights",
    "flight_key",
    "verdict_cell",
    "dict_table",
]


# ------------------------------------------------------------------ blocks


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 3


@dataclass(frozen=True)
class Para:
    text: Any
    cls: str = ""


@dataclass(frozen=True)
class Note:
    text: Any
    cls: str = "note"


@dataclass(frozen=True)
class Pre:
    text: str


@dataclass(frozen=True)
class Cell:
    """A table cell with a class (``num``, ``pass``, ``fail``, ``group``, …) or a span."""

    value: Any
    cls: str = ""
    colspan: int = 1
    header: bool = False


@dataclass(frozen=True)
class Table:
    """A table.

    ``numeric`` marks the columns whose plain values are right-aligned numbers;
    ``marked`` lists rows (by index) shown highlighted.
    """

    columns: tuple
    rows: tuple
    cls: str = ""
    numeric: tuple = ()
    marked: tuple = ()
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """A figure drawn from run arrays.

    Attributes
    ----------
    id : str
        Unique in the report; the SVG is written to ``figures/<id>.svg``.
    caption : str
    draw : callable
        ``draw() -> matplotlib Figure``; reads the arrays it needs.
    needs : tuple of str
        The array keys ``draw`` reads; a missing one gives a visible note instead.
    stage : str or None
        The stage that writes those arrays; when it did not run, its error is
        shown instead.
    """

    id: str
    caption: str
    draw: Callable = field(repr=False, compare=False)
    needs: tuple = ()
    stage: str | None = None


@dataclass(frozen=True)
class StageState:
    """Nothing when ``stage`` ran; its error, skip reason or absence otherwise."""

    stage: str


@dataclass(frozen=True)
class Section:
    id: str
    heading: str
    blocks: list


# ------------------------------------------------------------------ formatting


def _sig(v: float, digits: int, spec: str) -> str:
    """``v`` to ``digits`` significant digits; trailing zeros kept when they were rounded to.

    1.9 is "1.9" (and so is 1.9000000000000001), but 1.89996 is "1.900": a rounded number
    never looks less precise than its neighbours.
    """
    short = f"{v:.{digits}{spec}}"
    if abs(float(short) - v) <= 1e-9 * abs(v):  # exact, but for floating-point rounding
        return short
    return f"{v:#.{digits}{spec}}".replace(".e", "e").rstrip(".")


def fmt(v, digits: int = 4) -> str:
    """Numbers for people: ``digits`` significant digits, exact zeros as 0, strings as they are.

    The report's one number formatter: every number a section shows goes through it.

    Parameters
    ----------
    v : number, bool, str, None, complex, array, list, tuple or dict
        The value; containers are formatted element by element.
    digits : int, optional
        Significant digits (4).

    Returns
    -------
    str
        ``"—"`` for None and NaN, ``"∞"`` for infinity, ``"0"`` for an exact zero,
        4 significant digits in [1e-3, 1e5) and scientific notation outside.

    Examples
    --------
    >>> from workbench.report._blocks import fmt
    >>> fmt(1.875), fmt(1.89996), fmt(1.9), fmt(0.0), fmt(2.5e-7), fmt(3)
    ('1.875', '1.900', '1.9', '0', '2.500e-07', '3')
    >>> fmt(complex(2.309e-14, 54.55))
    '0 + 54.55j'
    """
    if v is None:
        return "—"
    if isinstance(v, bool) or isinstance(v, np.bool_):
        return "yes" if v else "no"
    if isinstance(v, str) and v in ("inf", "-inf", "nan"):
        return {"inf": "∞", "-inf": "−∞", "nan": "—"}[v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if v == 0:
            return "0"
        if 1e-3 <= abs(v) < 1e5:
            return _sig(v, digits, "g")
        return f"{v:.{digits - 1}e}"
    if isinstance(v, complex):
        return complex_list([v])[0]
    if isinstance(v, np.ndarray):
        v = v.tolist() if v.ndim else v.item()
        return fmt(v, digits)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x, digits) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{k} = {fmt(x, digits)}" for k, x in v.items())
    return str(v)


#: A part of a complex number smaller than this times its magnitude is shown as 0 (it is
#: rounding: a pole at 2.3e-14 ± 54.55j is on the imaginary axis).
ZERO_PART = 1e-10


def complex_list(a) -> list[str]:
    """Complex numbers as text: a part below :data:`ZERO_PART` of the magnitude is 0.

    Real numbers are shown without their zero imaginary part.
    """
    out = []
    for z in np.asarray(a, complex).ravel():
        tiny = ZERO_PART * abs(z)
        re_, im = (0.0 if abs(x) <= tiny else float(x) for x in (z.real, z.imag))
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)) or im == 0.0:
            out.append(fmt(re_))
        else:
            sign = "+" if im >= 0 else "−"
            out.append(f"{fmt(re_)} {sign} {fmt(abs(im))}j")
    return out


_SLUG = re.compile(r"[^A-Za-z0-9_-]+")


def slug(name: str) -> str:
    """An HTML id and file-name piece for ``name``; distinct names give distinct slugs."""
    s = _SLUG.sub("-", str(name)).strip("-") or "x"
    if s != name:
        s += "-" + hashlib.sha1(str(name).encode()).hexdigest()[:6]
    return s


def verdict_cell(verdict) -> Cell:
    ok = bool(verdict)
    return Cell("pass" if ok else "FAIL", "pass" if ok else "fail")


def dict_table(rows: list, *, cls: str = "") -> Table:
    """A table of a list of dicts: one column per key, in order of first appearance."""
    cols: list = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    body = tuple(tuple(r.get(c) for c in cols) for r in rows)
    numeric = tuple(
        all(
            isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool)
            for r in rows
            if r.get(c) is not None
        )
        for c in cols
    )
    return Table(tuple(cols), body, cls=cls, numeric=numeric)


# ------------------------------------------------------------------ reading a run


def stage_record(run: SavedRun, stage: str) -> dict | None:
    """The stage's record (``title``, ``status``, ``seconds``, ``result``, ``error``) or None."""
    return run.results.get("stages", {}).get(stage)


def stage_error(run: SavedRun, stage: str) -> str | None:
    """None when ``stage`` ran; otherwise a sentence saying why it has no result."""
    rec = stage_record(run, stage)
    if rec is None:
        return f"Stage {stage} is not part of this run."
    status = rec.get("status", "?")
    if status == "ok":
        return None
    err = rec.get("error") or {}
    what = ": ".join(x for x in (err.get("type", ""), err.get("message", "")) if x)
    return f"Stage {stage} {status}" + (f": {what}" if what else ".")


def _design(run: SavedRun) -> dict:
    return run.results.get("design", {}) or {}


def _verification(run: SavedRun) -> dict:
    return run.stage("verification") or {}


def _ordered(*sources) -> list:
    out: list = []
    for src in sources:
        for x in src:
            if x not in out:
                out.append(x)
    return out


def variants(run: SavedRun) -> list[str]:
    """Controller variant names, in the order the run's stages ran them."""
    stage_prefixes = [s.split("/", 1)[0] for s in run.results.get("stage_order", []) if "/" in s]
    return _ordered(
        stage_prefixes,
        (_design(run).get("controllers") or {}),
        (_verification(run).get("variants") or {}),
        (f.get("variant") for f in _verification(run).get("flights", [])),
    )


def variant_info(run: SavedRun, variant: str) -> dict:
    """``kind``, ``label``, ``description``, ``rate_hz`` of a variant (from whatever ran)."""
    table = dict((_design(run).get("controllers") or {}).get(variant) or {})
    ver = (_verification(run).get("variants") or {}).get(variant) or {}
    info = {
        "kind": table.get("kind", "?"),
        "label": table.get("label") or variant,
        "description": table.get("description", ""),
        "rate_hz": table.get("rate_hz"),
    }
    for k in ("kind", "label", "description", "rate_hz"):
        if ver.get(k) not in (None, ""):
            info[k] = ver[k]
    return info


def scenarios(run: SavedRun) -> list[str]:
    """Scenario names, in the order the verification flew them."""
    v = _verification(run)
    return _ordered(
        (f.get("scenario") for f in v.get("flights", [])),
        (v.get("scenarios") or {}),
        (_design(run).get("scenarios") or {}),
    )


def scenario_info(run: SavedRun, scenario: str) -> dict:
    """``label``, ``description``, ``setup``, ``duration``, ``count`` of a scenario."""
    table = dict((_design(run).get("scenarios") or {}).get(scenario) or {})
    ver = (_verification(run).get("scenarios") or {}).get(scenario) or {}
    info = {
        "label": table.get("label") or scenario,
        "description": table.get("description", ""),
        "setup": "",
        "duration": table.get("duration"),
        "count": table.get("count"),
    }
    if info["count"] is None:
        info["count"] = (table.get("initial_states") or {}).get("count")
    for k in info:
        if ver.get(k) not in (None, ""):
            info[k] = ver[k]
    if not info["setup"] and table:
        from ._prose import scenario_setup

        info["setup"] = scenario_setup(_design(run), scenario, run.stage("model"))
    return info


def fidelities(run: SavedRun) -> list[str]:
    """Fidelities flown, in the verification's order."""
    v = _verification(run)
    return _ordered(v.get("fidelities") or [], (f.get("fidelity") for f in v.get("flights", [])))


def flights(run: SavedRun) -> dict:
    """(variant, scenario, fidelity) -> the verification's flight record."""
    return {
        (f.get("variant"), f.get("scenario"), f.get("fidelity")): f
        for f in _verification(run).get("flights", [])
    }


def flight_key(variant: str, scenario: str, fidelity: str, name: str) -> str:
    """The arrays.npz key of one flight's array ``name``."""
    return f"verification/{variant}/{scenario}/{fidelity}/{name}"
