"""The design's reasoning: the ``rationale`` strings of its sections, as report blocks.

A design-file section (``[model]``, ``[controllers.<v>.synthesis]``, a requirement ...)
may carry ``rationale = "..."``; the report prints it beside the numbers it explains,
and the design section lists every one by its dotted key.
"""

from __future__ import annotations

from ..runs import SavedRun
from ._blocks import Markup, Para

__all__ = ["rationale_at", "rationale_para", "all_rationales"]


def _design(run: SavedRun) -> dict:
    return run.results.get("design", {}) or {}


def rationale_at(run: SavedRun, *path) -> str:
    """The rationale of the design section at ``path`` (keys and list indices); "" if none.

    Parameters
    ----------
    run : SavedRun
        The run folder; its resolved design is read.
    *path : str or int
        The section's place in the design, e.g. ``"controllers", "hinf", "synthesis"``.

    Returns
    -------
    str
        The section's ``rationale``, or "" when it has none (or the section is absent).

    Examples
    --------
    >>> from workbench.runs import SavedRun
    >>> run = SavedRun(path=None, results={"design": {"model": {"rationale": "why"}}},
    ...                arrays={}, design_toml="")
    >>> rationale_at(run, "model"), rationale_at(run, "vehicle")
    ('why', '')
    """
    node = _design(run)
    for key in path:
        if isinstance(node, dict):
            node = node.get(key)
        elif isinstance(node, list) and isinstance(key, int) and 0 <= key < len(node):
            node = node[key]
        else:
            return ""
        if node is None:
            return ""
    text = node.get("rationale") if isinstance(node, dict) else None
    return text.strip() if isinstance(text, str) else ""


def rationale_para(run: SavedRun, *path, label: str = "Rationale") -> list:
    """``[Para]`` with the rationale at ``path`` (``[]`` when it has none).

    Parameters
    ----------
    run : SavedRun
        The run folder.
    *path : str or int
        The section's place in the design (see :func:`rationale_at`).
    label : str, optional
        The bold lead-in of the paragraph.

    Returns
    -------
    list of Para
        One paragraph of class ``rationale``, or none.

    Examples
    --------
    >>> from workbench.runs import SavedRun
    >>> run = SavedRun(path=None, results={"design": {"model": {"rationale": "why"}}},
    ...                arrays={}, design_toml="")
    >>> [p.cls for p in rationale_para(run, "model")], rationale_para(run, "vehicle")
    (['rationale'], [])
    """
    text = rationale_at(run, *path)
    if not text:
        return []
    return [Para(Markup("<b>{}.</b> {}").format(label, text), cls="rationale")]


def all_rationales(run: SavedRun) -> list[tuple[str, str]]:
    """Every rationale of the design as ``(dotted key, text)``, in the design's order.

    Parameters
    ----------
    run : SavedRun
        The run folder.

    Returns
    -------
    list of (str, str)
        The dotted key of each section with a rationale (``""`` for the design itself)
        and its text.

    Examples
    --------
    >>> from workbench.runs import SavedRun
    >>> design = {"rationale": "a", "model": {"rationale": "b"},
    ...           "requirements": [{"metric": "m"}, {"metric": "n", "rationale": "c"}]}
    >>> run = SavedRun(path=None, results={"design": design}, arrays={}, design_toml="")
    >>> all_rationales(run)
    [('', 'a'), ('model', 'b'), ('requirements[2]', 'c')]
    """
    out: list[tuple[str, str]] = []

    def walk(node, key):
        if isinstance(node, dict):
            text = node.get("rationale")
            if isinstance(text, str) and text.strip():
                out.append((key, text.strip()))
            for k, v in node.items():
                if k != "rationale":
                    walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, f"{key}[{i + 1}]")

    walk(_design(run), "")
    return out
