"""Run folders: what a run writes, and how to read it back (neutral: pipeline writes, report reads).

A run folder holds everything a report is rendered from::

    <run>/design.toml     the resolved design (defaults filled in)
    <run>/results.json    per-stage results, checks, verdict, provenance
    <run>/arrays.npz      per-stage arrays, keys "<stage>/<name>"
    <run>/figures/*.svg   the report's figures
    <run>/report.html     the self-contained report
    <run>/report.pdf      (when asked for)

``results.json`` (``"schema": 2``) has ``design``, ``stages`` (stage id ->
``{"title", "status", "seconds", "result", "error"}``; stage ids are ``vehicle``,
``model``, ``<variant>/<stage>`` for a controller variant's own stages and
``verification``), ``stage_order``, ``checks``, ``exit_code``, ``summary`` and
``provenance``.  Numbers are encoded by :func:`workbench.results.jsonable`.

A run is written to a hidden temporary folder in the same parent and moved
into place with :func:`os.replace`, so an interrupted run leaves no partial
folder behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SpecError
from .results import decode

__all__ = ["SavedRun", "load_run", "atomic_folder", "RESULTS", "ARRAYS", "DESIGN", "RESULTS_SCHEMA"]

RESULTS = "results.json"
ARRAYS = "arrays.npz"
DESIGN = "design.toml"
#: Version of the results.json layout.
RESULTS_SCHEMA = 2


@dataclass(frozen=True)
class SavedRun:
    """A run folder read back.

    Attributes
    ----------
    path : Path
        The folder.
    results : dict
        ``results.json``, decoded (complex numbers and non-finite floats restored).
    arrays : dict of str -> ndarray
        ``arrays.npz``, keys ``"<stage>/<name>"``.
    design_toml : str
        The resolved design as written.
    """

    path: Path
    results: dict
    arrays: dict
    design_toml: str

    def stage(self, name: str) -> dict | None:
        """The result of stage ``name``, or None if it did not run or failed."""
        rec = self.results.get("stages", {}).get(name)
        if not rec or rec.get("status") != "ok":
            return None
        return rec.get("result")

    def stage_arrays(self, name: str) -> dict:
        """The arrays of stage ``name`` without the ``"<stage>/"`` prefix."""
        pre = name + "/"
        return {k[len(pre) :]: v for k, v in self.arrays.items() if k.startswith(pre)}

    def array(self, key: str) -> np.ndarray:
        """The array ``key``; a clear error when the run folder lacks it."""
        try:
            return self.arrays[key]
        except KeyError:
            raise SpecError(
                "RUN_DIR",
                f"{self.path / ARRAYS} has no array {key!r}; the run "
                f"that wrote it is incomplete or of another version",
            ) from None


def load_run(path: str | os.PathLike) -> SavedRun:
    """Read a run folder.

    Raises
    ------
    SpecError
        When the folder or one of its files is missing or unreadable, or it was
        written by an older layout (exit code 2).
    """
    p = Path(path)
    if not p.is_dir():
        raise SpecError("RUN_DIR", f"got {str(path)!r}; expected an existing run folder")
    try:
        results = decode(json.loads((p / RESULTS).read_text(encoding="utf-8")))
    except (OSError, ValueError) as exc:
        raise SpecError(
            "RUN_DIR",
            f"{p / RESULTS}: cannot read ({exc}); expected a run folder written by `workbench run`",
        ) from exc
    if not isinstance(results, dict) or results.get("schema") != RESULTS_SCHEMA:
        got = results.get("schema") if isinstance(results, dict) else None
        raise SpecError(
            "RUN_DIR",
            f"{p / RESULTS}: results layout {got!r}; expected "
            f"{RESULTS_SCHEMA} (re-run the design with this version)",
        )
    arrays = {}
    if (p / ARRAYS).exists():
        try:
            with np.load(p / ARRAYS, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise SpecError("RUN_DIR", f"{p / ARRAYS}: cannot read ({exc})") from exc
    design = (p / DESIGN).read_text(encoding="utf-8") if (p / DESIGN).exists() else ""
    return SavedRun(path=p, results=results, arrays=arrays, design_toml=design)


@contextlib.contextmanager
def atomic_folder(final: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``final``; on success move it to ``final``.

    An existing ``final`` is replaced.  On any exception (including
    ``KeyboardInterrupt``) the temporary folder is removed and ``final`` is left
    as it was.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
    old = None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a run folder is not
        yield tmp
        if final.exists():
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            os.replace(final, old)
        os.replace(tmp, final)
    except BaseException:
        if old is not None and old.exists() and not final.exists():
            os.replace(old, final)  # interrupted between the two moves: put the old run back
        old = None
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
