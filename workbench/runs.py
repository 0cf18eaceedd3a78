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


def _bad(p: Path, what: str) -> SpecError:
    return SpecError("RUN_DIR", f"{p}: {what}")


def _check_results(p: Path, results) -> None:
    """The layout of a results.json: every key the report reads, with its type."""
    f = p / RESULTS
    if not isinstance(results, dict):
        raise _bad(f, f"expected a JSON object, got {type(results).__name__}")
    if results.get("schema") != RESULTS_SCHEMA:
        raise _bad(
            f,
            f"results layout {results.get('schema')!r}; expected {RESULTS_SCHEMA} "
            f"(re-run the design with this version)",
        )
    for key, typ in (
        ("design", dict),
        ("stages", dict),
        ("stage_order", list),
        ("checks", list),
        ("exit_code", int),
        ("summary", str),
        ("provenance", dict),
    ):
        if key not in results:
            raise _bad(f, f"has no {key!r}; expected a run folder written by `workbench run`")
        if not isinstance(results[key], typ) or (typ is int and isinstance(results[key], bool)):
            raise _bad(f, f"{key!r} is a {type(results[key]).__name__}; expected a {typ.__name__}")
    for name, rec in results["stages"].items():
        if not isinstance(rec, dict) or rec.get("status") not in ("ok", "failed", "skipped"):
            raise _bad(f, f"stage {name!r} has no status ok/failed/skipped")
        if rec["status"] == "ok" and not isinstance(rec.get("result"), dict):
            raise _bad(f, f"stage {name!r} is ok but has no result")
    need = {"name": str, "kind": str, "verdict": bool, "unit": str, "relation": str}
    for i, c in enumerate(results["checks"]):
        if not isinstance(c, dict):
            raise _bad(f, f"checks[{i}] is not an object")
        for key, typ in need.items():
            if not isinstance(c.get(key), typ):
                raise _bad(f, f"checks[{i}] has no {key} ({typ.__name__})")
        for key in ("value", "limit"):
            if not isinstance(c.get(key), (int, float)) or isinstance(c.get(key), bool):
                raise _bad(f, f"checks[{i}] has no number {key}")
    failed = [c["name"] for c in results["checks"] if not c["verdict"]]
    if results["exit_code"] == 0 and failed:
        raise _bad(f, f"exit code 0 with failed checks {failed[:3]}: the folder is inconsistent")


def _check_arrays(p: Path, results: dict, arrays: dict) -> None:
    """Every flight the results list has its time axis and envelopes in arrays.npz."""
    ver = results["stages"].get("verification") or {}
    if ver.get("status") != "ok":
        return
    for fl in ver["result"].get("flights") or []:
        pre = f"verification/{fl.get('variant')}/{fl.get('scenario')}/{fl.get('fidelity')}"
        t = arrays.get(f"{pre}/t")
        if t is None or t.ndim != 1 or t.size < 2:
            raise _bad(p / ARRAYS, f"has no time axis {pre}/t for a flight results.json lists")
        for key in ("env/tilt",):  # what the summary needs; a missing figure array is a note
            a = arrays.get(f"{pre}/{key}")
            if a is None:
                raise _bad(p / ARRAYS, f"has no {pre}/{key} for a flight results.json lists")
            if a.shape[0 if key != "env/tilt" else 1] != t.size:
                raise _bad(
                    p / ARRAYS,
                    f"{pre}/{key} has shape {a.shape}; expected {t.size} samples like {pre}/t",
                )


def load_run(path: str | os.PathLike) -> SavedRun:
    """Read and check a run folder.

    The folder must hold ``results.json`` of the current layout with every key the
    report reads, and ``arrays.npz`` with the histories of every flight it lists.

    Raises
    ------
    SpecError
        Naming the file and what is missing or corrupt (exit code 2).
    """
    import zipfile

    p = Path(path)
    if not p.is_dir():
        raise SpecError("RUN_DIR", f"got {str(path)!r}; expected an existing run folder")
    try:
        results = decode(json.loads((p / RESULTS).read_text(encoding="utf-8")))
    except (OSError, ValueError, RecursionError) as exc:
        raise _bad(
            p / RESULTS, f"cannot read ({exc}); expected a run folder written by `workbench run`"
        ) from None
    _check_results(p, results)
    if not (p / ARRAYS).is_file():
        raise _bad(p / ARRAYS, "missing; a run folder has its arrays beside results.json")
    try:
        with np.load(p / ARRAYS, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise _bad(
            p / ARRAYS,
            f"cannot read ({type(exc).__name__}: {exc}); the file is "
            f"truncated or not an npz archive",
        ) from None
    _check_arrays(p, results, arrays)
    design = (p / DESIGN).read_text(encoding="utf-8") if (p / DESIGN).exists() else ""
    return SavedRun(path=p, results=results, arrays=arrays, design_toml=design)


def _recover(final: Path) -> list[Path]:
    """Tidy what killed runs of ``final`` left behind (called holding its lock).

    A temporary folder (``.<name>.<pid>.<random>.tmp``) is removed; an old run set aside
    for replacement (``.<name>.old-<pid>``) is put back when ``final`` is missing, else
    removed.  Returns what was removed or restored.
    """
    done = []
    for q in final.parent.glob(f".{final.name}.*.tmp"):
        shutil.rmtree(q, ignore_errors=True)
        done.append(q)
    for q in final.parent.glob(f".{final.name}.old-*"):
        if not final.exists():
            os.replace(q, final)
        else:
            shutil.rmtree(q, ignore_errors=True)
        done.append(q)
    return done


@contextlib.contextmanager
def atomic_folder(final: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``final``; on success move it to ``final``.

    An existing ``final`` is replaced.  On any exception (including
    ``KeyboardInterrupt`` and ``SystemExit``) the temporary folder is removed and
    ``final`` is left as it was.  An exclusive lock on the parent folder is held
    while the run folder is written and moved, so a second run into the same
    ``--out`` waits for the first to finish writing and then replaces or adds its
    own folder: no result is lost half-way.  What a killed run left behind is
    tidied first (see :func:`_recover`).
    """
    import fcntl

    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    lock = os.open(final.parent, os.O_RDONLY)  # the parent folder itself is the lock
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            _recover(final)
            tmp = Path(
                tempfile.mkdtemp(
                    prefix=f".{final.name}.{os.getpid()}.", suffix=".tmp", dir=final.parent
                )
            )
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
                    os.replace(old, final)  # interrupted between the two moves: put it back
                old = None
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            finally:
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    finally:
        os.close(lock)
