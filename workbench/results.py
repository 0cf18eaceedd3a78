"""Result objects and their serialisation: one base, one encoding, one verdict vocabulary.

Every room's results are frozen dataclasses built on :class:`Result`:

* ``to_dict()`` — JSON-able scalars and tables (the fields that are neither arrays
  nor live objects), encoded by :func:`jsonable`;
* ``arrays()`` — name -> ndarray for an npz file (ndarray fields, state-space
  fields as ``<name>_A`` … ``<name>_D``, and dicts of arrays as ``<name>/<key>``);
* ``checks()`` — the pass/fail :class:`Check` records the result carries.

Fields holding live objects (a Vehicle, a controller, a python-control system that
later stages use) are declared with :func:`live` and are never serialised.

The verdict vocabulary is the same in every room: a result that decides something
has ``verdict`` (bool) and ``explanation`` (a human sentence with the numbers).

Encoding (one for the whole package)
    * non-finite floats -> the strings ``"inf"``, ``"-inf"``, ``"nan"``;
    * complex numbers -> ``{"re": x, "im": y}`` (arrays of them: ``{"re": [...], "im": [...]}``);
    * numpy scalars and arrays -> Python numbers and (nested) lists;
    * state-space systems -> ``{"A": …, "B": …, "C": …, "D": …, "dt": …}``;
    * enums -> their value; paths -> strings; tuples -> lists.

:func:`decode` turns the encoded complex numbers and non-finite floats back.

Results also cross process boundaries (a stage run in a forked copy of the process sends its
result back pickled): :func:`pickle_reducers` makes python-control's state-space systems
picklable there.

Examples
--------
>>> import numpy as np
>>> from workbench.results import jsonable
>>> jsonable(float("inf")), jsonable(1 + 2j), jsonable(np.arange(3))
('inf', {'re': 1.0, 'im': 2.0}, [0, 1, 2])
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "Result",
    "Check",
    "live",
    "jsonable",
    "decode",
    "dumps",
    "write_json",
    "read_json",
    "pickle_reducers",
    "RELATIONS",
]

#: How a check's value must compare with its limit.
RELATIONS = ("<=", ">=", "<", ">", "==")


def _is_lti(v: Any) -> bool:
    """A python-control state-space system or transfer function."""
    mod = type(v).__module__ or ""
    if not mod.startswith("control"):
        return False
    return (
        all(hasattr(v, k) for k in ("A", "B", "C", "D")) or type(v).__name__ == "TransferFunction"
    )


def _ss(v: Any):
    """``v`` as a state-space system (transfer functions are realised)."""
    if all(hasattr(v, k) for k in ("A", "B", "C", "D")):
        return v
    import control

    return control.ss(v)


def _float(x: float) -> Any:
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def jsonable(v: Any) -> Any:
    """Plain JSON data from ``v`` with the package's one encoding (see the module docstring)."""
    if v is None or isinstance(v, (str, bool)):
        return v
    if isinstance(v, enum.Enum):
        return jsonable(v.value)
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    if isinstance(v, float):
        return _float(v)
    if isinstance(v, complex):
        return {"re": _float(v.real), "im": _float(v.imag)}
    if isinstance(v, np.generic):
        if isinstance(v, np.complexfloating):
            return jsonable(complex(v))
        return jsonable(v.item())
    if isinstance(v, np.ndarray):
        if np.iscomplexobj(v):
            return {"re": jsonable(v.real), "im": jsonable(v.imag)}
        return jsonable(v.tolist())
    if isinstance(v, dict):
        return {str(k): jsonable(w) for k, w in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(w) for w in v]
    if isinstance(v, Path):
        return str(v)
    if _is_lti(v):
        dt = getattr(v, "dt", 0)
        sys = v
        if not hasattr(v, "nstates") or type(v).__name__ != "StateSpace":
            import control

            sys = control.ss(v)
        return {k: jsonable(np.asarray(getattr(sys, k), float)) for k in "ABCD"} | {
            "dt": None if dt is None else (float(dt) if dt is not True else True)
        }
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        if hasattr(v, "to_dict"):
            return jsonable(v.to_dict())
        return {f.name: jsonable(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if hasattr(v, "to_dict"):
        return jsonable(v.to_dict())
    raise TypeError(f"cannot encode {type(v).__name__} as JSON")


def decode(v: Any) -> Any:
    """Inverse of :func:`jsonable` for numbers: ``{"re", "im"}`` -> complex, ``"inf"`` -> inf.

    Strings other than ``"inf"``, ``"-inf"`` and ``"nan"`` are left alone; complex
    arrays come back as complex ndarrays.
    """
    if isinstance(v, str):
        return {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}.get(v, v)
    if isinstance(v, dict):
        if set(v) == {"re", "im"}:
            re, im = decode(v["re"]), decode(v["im"])
            if isinstance(re, list):
                return np.asarray(re, float) + 1j * np.asarray(im, float)
            return complex(re, im)
        return {k: decode(w) for k, w in v.items()}
    if isinstance(v, list):
        return [decode(w) for w in v]
    return v


def dumps(data: Any) -> str:
    """Sorted, indented JSON text of ``data`` (deterministic bytes)."""
    return json.dumps(jsonable(data), indent=1, sort_keys=True, ensure_ascii=False) + "\n"


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` with :func:`dumps`."""
    Path(path).write_text(dumps(data), encoding="utf-8")


def read_json(path: str | Path) -> Any:
    """Read JSON written by :func:`write_json` and :func:`decode` it."""
    return decode(json.loads(Path(path).read_text(encoding="utf-8")))


def pickle_reducers() -> dict:
    """``{type: reduce function}`` (as in :mod:`copyreg`) for the library objects results
    hold that do not pickle as they are.

    python-control's ``StateSpace`` keeps lambdas (its update and output functions): it is
    rebuilt from its matrices, sample time, signal names and name, the same system.

    Examples
    --------
    >>> import copyreg, io, pickle
    >>> import control
    >>> G = control.ss([[-1.0]], [[1.0]], [[2.0]], [[0.0]], inputs=["u"], outputs=["y"])
    >>> buf = io.BytesIO()
    >>> p = pickle.Pickler(buf)
    >>> p.dispatch_table = {**copyreg.dispatch_table, **pickle_reducers()}
    >>> p.dump(G)
    >>> H = pickle.loads(buf.getvalue())
    >>> float(H.C[0, 0]), H.input_labels, H.output_labels
    (2.0, ['u'], ['y'])
    """
    import control

    return {control.StateSpace: _reduce_ss}


def _reduce_ss(s):
    labels = (list(s.input_labels), list(s.output_labels), list(s.state_labels))
    mats = tuple(np.asarray(getattr(s, k)) for k in "ABCD")
    return _rebuild_ss, (*mats, s.dt, *labels, s.name)


def _rebuild_ss(A, B, C, D, dt, inputs, outputs, states, name):
    import control

    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states, name=name)


def live(default: Any = None):
    """A dataclass field for a live object: kept on the result, never serialised."""
    return dataclasses.field(default=default, repr=False, compare=False, metadata={"role": "live"})


class Result:
    """Base of every frozen result dataclass: ``to_dict``, ``arrays``, ``checks``.

    Subclasses are ``@dataclass(frozen=True)``; fields declared with :func:`live`
    are skipped by both serialisers, ndarray fields and dicts of ndarrays go to
    :meth:`arrays`, everything else to :meth:`to_dict`.
    """

    def _fields(self):
        for f in dataclasses.fields(self):
            if f.metadata.get("role") == "live":
                continue
            yield f.name, getattr(self, f.name)

    def to_dict(self) -> dict:
        out = {}
        for name, v in self._fields():
            if isinstance(v, np.ndarray) or _is_lti(v) or _array_dict(v):
                continue
            out[name] = jsonable(v)
        return out

    def arrays(self) -> dict:
        out = {}
        for name, v in self._fields():
            if isinstance(v, np.ndarray):
                out[name] = v
            elif _is_lti(v):
                sys = _ss(v)
                for k in "ABCD":
                    out[f"{name}_{k}"] = np.asarray(getattr(sys, k), float)
            elif _array_dict(v):
                for k, a in v.items():
                    out[f"{name}/{k}"] = np.asarray(a)
        return out

    def checks(self) -> tuple:
        return tuple(getattr(self, "check_list", ()) or ())


def _array_dict(v: Any) -> bool:
    return isinstance(v, dict) and bool(v) and all(isinstance(a, np.ndarray) for a in v.values())


@dataclass(frozen=True)
class Check(Result):
    """One pass/fail verdict with its number.

    Attributes
    ----------
    name : str
        Short label, e.g. ``"max_abs_roll_pitch after 2 s"``.
    kind : str
        ``"feasibility"``, ``"certificate"`` or ``"requirement"``.
    verdict : bool
        True when it holds.
    value : float
        The measured number (NaN when it could not be measured).
    limit : float
        The threshold it is compared with.
    unit : str
    relation : str
        One of :data:`RELATIONS`: how ``value`` must compare with ``limit`` (``"=="``: a
        prediction, equal within the tolerance the explanation states).
    fidelity : str
        ``"ideal"``, ``"realistic"`` or ``""``.
    variant : str
        The controller variant it is about, or ``""``.
    scenario : str
        The scenario it is about, or ``""``.
    explanation : str
        A human sentence (e.g. which rotors need how much speed).
    metric : str
        For a requirement, the metric it measures (``""`` otherwise).
    after : float
        For a requirement, the time from which it is evaluated, s.
    """

    name: str
    kind: str
    verdict: bool
    value: float
    limit: float
    unit: str = ""
    relation: str = "<="
    fidelity: str = ""
    variant: str = ""
    scenario: str = ""
    explanation: str = ""
    metric: str = ""
    after: float = 0.0

    def __post_init__(self):
        if self.relation not in RELATIONS:
            raise ValueError(f"Check.relation: got {self.relation!r}; expected one of {RELATIONS}")
