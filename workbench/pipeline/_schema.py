"""A small declarative schema engine for design files.

Each section of a design file is a frozen dataclass whose fields carry their
type, unit, bounds, choices and documentation in ``dataclasses.field``
metadata (built with :func:`option`).  :func:`build` walks a parsed TOML table
against such a class, collects *every* error (unknown key with a did-you-mean,
wrong type, out-of-range value, missing key or section) and either returns the
frozen object or raises :class:`DesignErrors` holding them all.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import MISSING
from typing import Any

from ..errors import SpecError

__all__ = ["option", "build", "to_plain", "DesignErrors", "FrozenTable", "schema_rows", "REQUIRED"]

REQUIRED = MISSING


class DesignErrors(SpecError):
    """Every error found in one design file.

    Attributes
    ----------
    errors : list of SpecError
        One per problem, each naming the file and the dotted key.
    """

    def __init__(self, errors: list[SpecError], file: str | None = None):
        self.errors = list(errors)
        first = self.errors[0] if self.errors else SpecError("", "no errors")
        super().__init__(first.path, first.msg, file=file)
        self.args = ("\n".join(str(e) for e in self.errors),)

    def __str__(self) -> str:
        return "\n".join(str(e) for e in self.errors)


def option(default: Any = REQUIRED, *, kind: Any, unit: str = "", doc: str = "",
           choices: tuple | None = None, ge: float | None = None, gt: float | None = None,
           le: float | None = None, lt: float | None = None, length: int | None = None):
    """A dataclass field with the metadata :func:`build` checks.

    Parameters
    ----------
    default : object, optional
        The default; omitted means the key is required.
    kind : type or str or dataclass type
        ``float``, ``int``, ``bool``, ``str``, ``"floats"`` (list of numbers),
        ``"strs"`` (list of strings), ``"table"`` (free-form table), ``"float|auto"``,
        ``"floats|auto"``, a section dataclass, or ``("list", Section)`` for an array
        of tables.
    """
    meta = dict(kind=kind, unit=unit, doc=doc, choices=choices, ge=ge, gt=gt, le=le, lt=lt,
                length=length)
    if default is REQUIRED:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for list defaults")
    if dataclasses.is_dataclass(default) and isinstance(default, type):
        return dataclasses.field(default_factory=default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _type_name(value: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _describe(meta: dict) -> str:
    kind = meta["kind"]
    if isinstance(kind, tuple):
        return f"an array of [[{kind[1].__name__}]] tables"
    if dataclasses.is_dataclass(kind):
        return "a table"
    base = {float: "a number", int: "an integer", bool: "true or false", str: "a string",
            "floats": "an array of numbers", "strs": "an array of strings",
            "table": "a table", "float|auto": 'a number or "auto"',
            "floats|auto": 'an array of numbers or "auto"'}[kind]
    if meta["length"] is not None:
        base += f" of length {meta['length']}"
    bounds = []
    for key, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if meta[key] is not None:
            bounds.append(f"{sym} {meta[key]:g}")
    if bounds:
        base += (" each " if kind in ("floats", "floats|auto") else " ") + " and ".join(bounds)
    if meta["choices"]:
        base = "one of " + ", ".join(repr(c) for c in meta["choices"])
        if kind == "strs":
            base = "an array of " + base
    if meta["unit"]:
        base += f" ({meta['unit']})"
    return base


def _check_bounds(x: float, meta: dict) -> bool:
    if not math.isfinite(x):
        return False
    return not ((meta["ge"] is not None and x < meta["ge"])
                or (meta["gt"] is not None and x <= meta["gt"])
                or (meta["le"] is not None and x > meta["le"])
                or (meta["lt"] is not None and x >= meta["lt"]))


def _value(raw: Any, meta: dict, path: str, errors: list, file: str | None) -> Any:
    """Convert and check one scalar/list value; on error append and return MISSING."""
    kind = meta["kind"]

    def bad(expected: str | None = None):
        errors.append(SpecError(path, f"got {raw!r} ({_type_name(raw)}); expected "
                                      f"{expected or _describe(meta)}", file=file))
        return MISSING

    if kind in ("float|auto", "floats|auto"):
        if raw == "auto":
            return "auto"
        kind = kind.split("|")[0]
    if kind is bool:
        return raw if isinstance(raw, bool) else bad()
    if kind is int:
        if not isinstance(raw, int) or isinstance(raw, bool):
            return bad()
        if not _check_bounds(raw, meta):
            return bad()
        if meta["choices"] and raw not in meta["choices"]:
            return bad()
        return raw
    if kind is float:
        if not _is_number(raw):
            return bad()
        x = float(raw)
        if not _check_bounds(x, meta):
            return bad()
        return x
    if kind is str:
        if not isinstance(raw, str):
            return bad()
        if meta["choices"] and raw not in meta["choices"]:
            hint = difflib.get_close_matches(raw, meta["choices"], n=1)
            return bad(_describe(meta) + (f"; did you mean {hint[0]!r}?" if hint else ""))
        return raw
    if kind == "floats":
        if not isinstance(raw, list) or not all(_is_number(v) for v in raw):
            return bad()
        if meta["length"] is not None and len(raw) != meta["length"]:
            return bad()
        if not all(_check_bounds(float(v), meta) for v in raw):
            return bad()
        return tuple(float(v) for v in raw)
    if kind == "strs":
        if not isinstance(raw, list) or not all(isinstance(v, str) for v in raw):
            return bad()
        if meta["choices"] and not all(v in meta["choices"] for v in raw):
            return bad()
        return tuple(raw)
    if kind == "table":
        if not isinstance(raw, dict):
            return bad()
        return _freeze_table(raw)
    raise TypeError(f"unknown schema kind {kind!r}")  # pragma: no cover - schema bug


class FrozenTable(tuple):
    """A read-only mapping kept as a sorted tuple of (key, value) pairs."""

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self}

    def get(self, key, default=None):
        for k, v in self:
            if k == key:
                return v
        return default


def _freeze_table(raw: dict) -> FrozenTable:
    items = []
    for k in sorted(raw):
        v = raw[k]
        if isinstance(v, list):
            v = tuple(v)
        items.append((k, v))
    return FrozenTable(items)


def build(cls: type, raw: Any, path: str = "", file: str | None = None,
          errors: list | None = None, context: dict | None = None):
    """Build the frozen dataclass ``cls`` from the table ``raw``.

    Parameters
    ----------
    cls : dataclass type
        The section class.
    raw : dict
        The parsed TOML table.
    path : str
        Dotted key of this table ("" for the top level).
    file : str, optional
        File name used in error messages.
    errors : list, optional
        Collector; when omitted a :class:`DesignErrors` is raised if anything is wrong.
    context : dict, optional
        Defaults computed from elsewhere (e.g. the design name from the file name),
        keyed by dotted path.

    Returns
    -------
    object
        An instance of ``cls``; ``None`` if errors were collected and ``errors`` was given.
    """
    top = errors is None
    errors = [] if errors is None else errors
    context = context or {}
    if not isinstance(raw, dict):
        errors.append(SpecError(path or "<top>", f"got {raw!r} ({_type_name(raw)}); expected a table",
                                file=file))
        if top:
            raise DesignErrors(errors, file)
        return None
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in raw:
        if key not in fields:
            hint = difflib.get_close_matches(key, list(fields), n=1, cutoff=0.6)
            dotted = f"{path}.{key}" if path else key
            errors.append(SpecError(dotted, "unknown key" + (f"; did you mean {hint[0]!r}?" if hint
                                                             else f"; expected one of "
                                                                  f"{', '.join(fields)}"),
                                    file=file))
    values = {}
    n_before = len(errors)
    for name, f in fields.items():
        meta = f.metadata
        dotted = f"{path}.{name}" if path else name
        kind = meta["kind"]
        if name not in raw:
            if dotted in context:
                values[name] = context[dotted]
                continue
            if f.default is MISSING and f.default_factory is MISSING:
                what = "section" if (dataclasses.is_dataclass(kind) or isinstance(kind, tuple)) else "key"
                errors.append(SpecError(dotted, f"missing required {what}; expected {_describe(meta)}",
                                        file=file))
            continue
        item = raw[name]
        if dataclasses.is_dataclass(kind):
            values[name] = build(kind, item, dotted, file, errors, context)
        elif isinstance(kind, tuple):
            if not isinstance(item, list) or not all(isinstance(v, dict) for v in item):
                errors.append(SpecError(dotted, f"got {item!r} ({_type_name(item)}); expected "
                                                f"{_describe(meta)}", file=file))
                continue
            values[name] = tuple(build(kind[1], v, f"{dotted}[{i}]", file, errors, context)
                                 for i, v in enumerate(item))
        else:
            values[name] = _value(item, meta, dotted, errors, file)
    obj = None
    if len(errors) == n_before:
        try:
            obj = cls(**values)
        except SpecError as exc:  # cross-field checks in __post_init__ (one or several)
            for e in getattr(exc, "errors", None) or [exc]:
                errors.append(SpecError(f"{path}.{e.path}" if path and e.path else (e.path or path),
                                        e.msg, file=file))
    if top and errors:
        raise DesignErrors(errors, file)
    return obj


def to_plain(obj: Any) -> Any:
    """The TOML-able plain form of a built section (defaults filled in).

    ``None`` values are dropped (TOML has no null).
    """
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in dataclasses.fields(obj):
            v = to_plain(getattr(obj, f.name))
            if v is not None:
                out[f.name] = v
        return out
    if isinstance(obj, FrozenTable):
        return {k: to_plain(v) for k, v in obj}
    if isinstance(obj, tuple):
        return [to_plain(v) for v in obj]
    return obj


def schema_rows(cls: type, path: str = "") -> list[tuple[str, str, str, str, str]]:
    """(dotted key, type, unit, default, doc) for every key of ``cls``, depth first."""
    rows = []
    for f in dataclasses.fields(cls):
        meta = f.metadata
        kind = meta["kind"]
        dotted = f"{path}.{f.name}" if path else f.name
        if dataclasses.is_dataclass(kind):
            required = f.default is MISSING and f.default_factory is MISSING
            rows.append((f"[{dotted}]", "table", "", "required" if required else "(section defaults)",
                         meta["doc"]))
            rows.extend(schema_rows(kind, dotted))
            continue
        if isinstance(kind, tuple):
            rows.append((f"[[{dotted}]]", "array of tables", "", "()", meta["doc"]))
            rows.extend(schema_rows(kind[1], dotted + "[]"))
            continue
        if f.default is MISSING and f.default_factory is MISSING:
            default = "required"
        else:
            d = f.default
            if d is None:
                default = "(none)"
            elif isinstance(d, FrozenTable):
                default = "{}"
            elif isinstance(d, float):
                default = f"{d:.6g}"
            else:
                default = repr(list(d) if isinstance(d, tuple) else d)
        tname = _describe({**meta, "unit": ""})
        rows.append((dotted, tname, meta["unit"], default, meta["doc"]))
    return rows
