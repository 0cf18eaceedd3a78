"""The base of every design-file section: a frozen pydantic model with units in its fields.

:class:`Spec` forbids unknown keys, is frozen, and takes TOML's types as they are:
a float field takes an integer but not a boolean, an integer field does not take
a float, a string field does not take a number (:data:`Num`, :data:`Int`,
:data:`Str`, :data:`Bool`). :func:`field` puts the unit into the field's JSON
Schema (``"unit"``) so the generated reference and editors can show it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict

__all__ = ["Spec", "VariantBase", "field", "Num", "Int", "Str", "Bool", "NAME_PATTERN", "Name"]

Num = Annotated[float, Strict(), Field(allow_inf_nan=False)]
"""A finite number; an integer is taken as a float, a boolean is refused."""
Int = Annotated[int, Strict()]
Str = Annotated[str, Strict()]
Bool = Annotated[bool, Strict()]

#: Names that become folder names and array keys: no path separators, no dots first.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"
Name = Annotated[str, Strict(), Field(pattern=NAME_PATTERN)]


class Spec(BaseModel):
    """A section of a design file (frozen; unknown keys are errors)."""

    model_config = ConfigDict(
        frozen=True,
        extra="forbid",
        validate_default=True,
        use_attribute_docstrings=False,
        ser_json_inf_nan="strings",
    )

    def to_plain(self) -> dict:
        """The section as plain TOML-able data (tuples as lists, None omitted)."""
        return _plain(self.model_dump(mode="python"))


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _plain(w) for k, w in v.items() if w is not None}
    if isinstance(v, (list, tuple)):
        return [_plain(w) for w in v]
    return v


def field(default: Any = ..., *, unit: str = "", doc: str = "", **kw: Any) -> Any:
    """A pydantic ``Field`` whose JSON Schema carries ``unit`` and ``description``."""
    extra = {"unit": unit} if unit else None
    if isinstance(default, type) and issubclass(default, BaseModel):
        return Field(default_factory=default, description=doc, json_schema_extra=extra, **kw)
    return Field(default, description=doc, json_schema_extra=extra, **kw)


#: The ``rationale`` key every design-file section may carry.
RATIONALE_DOC = (
    "why the section is set as it is, in prose; the report prints it beside the numbers it explains"
)


def rationale_field() -> Any:
    """The optional ``rationale`` string of a design-file section (omitted: none)."""
    return field(None, doc=RATIONALE_DOC)


class VariantBase(Spec):
    """What every controller variant's table has: a label, the controller rate, a rationale.

    A kind's config subclasses it and adds ``kind: Literal["<kind>"]`` and its own keys.
    """

    label: Str = field("", doc="human name; default: the variant's key")
    rationale: Str | None = rationale_field()
    rate_hz: Num = field(
        500.0,
        ge=1,
        le=100000,
        unit="Hz",
        doc="controller rate (realistic fidelity; ideal runs at the physics rate)",
    )
