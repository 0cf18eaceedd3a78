"""The runner: sequence the stages, collect the checks, write the run folder.

The runner knows nothing of what a stage computes.  A stage is a plain
function ``func(design, **inputs) -> result`` whose result has ``to_dict()``
(JSON-able) and ``arrays()`` (name -> ndarray) and may have ``checks()``
(a sequence of :class:`Check`).  The verdict of a run is its exit code:

====  =======================================================================
code  meaning
====  =======================================================================
0     every check (feasibility, certificate, requirement) passed
1     a requirement or certificate failed (the run folder is written)
2     a stage rejected its input (a ModelError, e.g. a rotor the vehicle lacks)
3     a stage failed numerically, or a room it needs is missing or broken
      (recorded; the stages that need it are skipped)
4     a missing optional dependency (e.g. WeasyPrint for ``--format pdf``)
====  =======================================================================
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import importlib.metadata
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import EXIT_NUMERICAL, EXIT_OK, EXIT_REQUIREMENT, WorkbenchError
from ._runfolder import ARRAYS, DESIGN, RESULTS, atomic_folder, write_json
from ._spec import Design, design_to_toml

__all__ = ["Stage", "Check", "StageRecord", "RunResult", "run", "run_stages", "provenance",
           "RESULTS_SCHEMA"]

RESULTS_SCHEMA = 1

_PACKAGES = ("workbench", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel",
             "matplotlib", "numba", "jinja2", "weasyprint")


@dataclass(frozen=True)
class Check:
    """One pass/fail verdict with its number.

    Attributes
    ----------
    name : str
        Short label, e.g. ``"max_abs_roll_pitch after 2 s"``.
    kind : str
        ``"feasibility"``, ``"certificate"`` or ``"requirement"``.
    passed : bool
    value : float
        The measured number (NaN when it could not be measured).
    limit : float
        The threshold it is compared with.
    unit : str
    relation : str
        ``"<="`` or ``">="``: how value must compare to limit.
    fidelity : str
        ``"ideal"``, ``"realistic"`` or ``""``.
    detail : str
        A human sentence (e.g. which rotors need how much speed).
    """

    name: str
    kind: str
    passed: bool
    value: float
    limit: float
    unit: str = ""
    relation: str = "<="
    fidelity: str = ""
    detail: str = ""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Stage:
    """A pipeline stage.

    Attributes
    ----------
    name : str
        Key in results.json and prefix of its arrays.
    func : callable
        ``func(design, **inputs)``; ``inputs`` are the results of the stages
        named in ``needs``, passed by those names.
    needs : tuple of str
    title : str
        Human name for progress and the report.
    """

    name: str
    func: Callable[..., Any]
    needs: tuple = ()
    title: str = ""


@dataclass(frozen=True)
class StageRecord:
    """What happened to one stage: ``status`` is ``"ok"``, ``"failed"`` or ``"skipped"``."""

    name: str
    title: str
    status: str
    seconds: float
    result: Any = None
    error: dict | None = None

    def to_dict(self) -> dict:
        out = {"title": self.title, "status": self.status, "seconds": round(self.seconds, 3)}
        if self.result is not None:
            out["result"] = self.result.to_dict()
        if self.error is not None:
            out["error"] = self.error
        return out


@dataclass(frozen=True)
class RunResult:
    """The outcome of :func:`run`.

    Attributes
    ----------
    design : Design
    records : tuple of StageRecord
    checks : tuple of Check
    exit_code : int
    run_dir : Path or None
        The run folder (None when nothing was written).
    reports : tuple of Path
        The report files written.
    provenance : dict
    """

    design: Design
    records: tuple
    checks: tuple
    exit_code: int
    run_dir: Path | None = None
    reports: tuple = ()
    provenance: dict = field(default_factory=dict)

    def __getitem__(self, name: str):
        """The result of stage ``name`` (KeyError if it did not succeed)."""
        for r in self.records:
            if r.name == name and r.status == "ok":
                return r.result
        raise KeyError(f"stage {name!r} has no result")

    @property
    def summary(self) -> str:
        return _summary_line(self.exit_code, self.checks, self.records)


def _version(pkg: str) -> str:
    try:
        return importlib.metadata.version(pkg)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def provenance(design: Design) -> dict:
    """Package versions, python, platform, design hash and seed (no timings)."""
    return {
        "design_name": design.name,
        "design_hash": design.hash,
        "seed": design.verification.seed,
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "packages": {p: _version(p) for p in _PACKAGES},
    }


def _error_record(exc: BaseException, stage: Stage) -> dict:
    # a WorkbenchError carries its code; anything else (a missing or broken room, a
    # LinAlgError ...) is a numerical failure of this stage
    code = exc.exit_code if isinstance(exc, WorkbenchError) else EXIT_NUMERICAL
    out = {
        "type": type(exc).__name__,
        "message": f"stage {stage.name} ({stage.title or stage.name}): {exc}",
        "exit_code": int(code),
    }
    details = getattr(exc, "details", None)
    if isinstance(details, dict) and details:
        out["details"] = details
    if not isinstance(exc, WorkbenchError):
        out["traceback"] = traceback.format_exception_only(type(exc), exc)[-1].strip()
    return out


def _summary_line(code: int, checks: Sequence[Check], records: Sequence[StageRecord]) -> str:
    failed = [c for c in checks if not c.passed]
    if code == EXIT_OK:
        return f"every check passed ({len(checks)} checks)"
    if code == EXIT_REQUIREMENT:
        return f"{len(failed)} of {len(checks)} checks failed"
    bad = [r for r in records if r.status == "failed"]
    if bad:
        return bad[0].error["message"]
    return "failed"


def run_stages(design: Design, stages: Sequence[Stage], *, progress: bool = False,
               inputs: dict | None = None) -> tuple[list[StageRecord], list[Check], int]:
    """Run ``stages`` in order on ``design``; no files are written.

    Parameters
    ----------
    design : Design
    stages : sequence of Stage
    progress : bool
        Show a tqdm bar over the stages on stderr.
    inputs : dict, optional
        Results given in advance, by stage name (they are not re-run).

    Returns
    -------
    records : list of StageRecord
    checks : list of Check
    exit_code : int
        0, 1 or the failed stage's code (3 for a numerical failure).
    """
    done: dict[str, Any] = dict(inputs or {})
    records: list[StageRecord] = []
    checks: list[Check] = []
    code = EXIT_OK
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(stages), file=sys.stderr, unit="stage", leave=False,
                   bar_format="{desc:<32}{bar:20}| {n_fmt}/{total_fmt} [{elapsed}]")
    try:
        for stage in stages:
            if bar is not None:
                bar.set_description_str(stage.title or stage.name)
            missing = [n for n in stage.needs if n not in done]
            if missing:
                records.append(StageRecord(stage.name, stage.title, "skipped", 0.0,
                                           error={"message": "not run: needs "
                                                  + ", ".join(missing)}))
                if bar is not None:
                    bar.update()
                continue
            t0 = time.perf_counter()
            try:
                result = stage.func(design, **{n: done[n] for n in stage.needs})
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:  # every failure of a stage is reported, none is hidden
                err = _error_record(exc, stage)
                records.append(StageRecord(stage.name, stage.title, "failed",
                                           time.perf_counter() - t0, error=err))
                if code == EXIT_OK or code == EXIT_REQUIREMENT:
                    code = err["exit_code"] if err["exit_code"] != EXIT_OK else EXIT_NUMERICAL
                if bar is not None:
                    bar.update()
                continue
            seconds = time.perf_counter() - t0
            done[stage.name] = result
            records.append(StageRecord(stage.name, stage.title, "ok", seconds, result=result))
            for c in (result.checks() if hasattr(result, "checks") else ()):
                checks.append(c)
                if not c.passed and code == EXIT_OK:
                    code = EXIT_REQUIREMENT
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    return records, checks, code


def _folder_name(design: Design) -> str:
    return f"{design.name}-seed{design.verification.seed}"


def run(design: Design, *, out: str | Path = "reports", formats: Sequence[str] | None = None,
        stages: Sequence[Stage] | None = None, progress: bool = False) -> RunResult:
    """Run every stage of ``design`` and write its run folder and report.

    :func:`run_stages` runs the stages without writing anything.

    Parameters
    ----------
    design : Design
        From :func:`load_design`.
    out : path-like
        Parent folder; the run folder is ``out/<name>-seed<seed>`` (replaced if it exists).
    formats : sequence of {"html", "pdf"}, optional
        Report formats; default ``design.report.formats``.
    stages : sequence of Stage, optional
        Default :data:`workbench.pipeline.STAGES`.
    progress : bool
        tqdm bars on stderr.

    Returns
    -------
    RunResult

    Raises
    ------
    MissingDependency
        Before any stage runs, when ``"pdf"`` is asked for and WeasyPrint is missing.
    """
    from ..report import check_formats, write_reports

    formats = tuple(formats if formats is not None else design.report.formats)
    check_formats(formats)
    if stages is None:
        from ._stages import STAGES

        stages = STAGES
    created = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    t0, c0 = time.perf_counter(), time.process_time()
    records, checks, code = run_stages(design, stages, progress=progress)
    stage_seconds = time.perf_counter() - t0
    cpu_seconds = time.process_time() - c0
    prov = provenance(design)
    prov["created"] = created
    prov["stage_seconds"] = {r.name: round(r.seconds, 3) for r in records}
    prov["pipeline_seconds"] = round(stage_seconds, 3)
    prov["pipeline_cpu_seconds"] = round(cpu_seconds, 3)
    prov["cpu_count"] = os.cpu_count()
    out = Path(out)
    final = out / _folder_name(design)
    results = {
        "schema": RESULTS_SCHEMA,
        "design": design.to_dict(),
        "stages": {r.name: r.to_dict() for r in records},
        "stage_order": [r.name for r in records],
        "checks": [c.to_dict() for c in checks],
        "exit_code": code,
        "summary": _summary_line(code, checks, records),
        "provenance": prov,
    }
    arrays = {}
    for r in records:
        if r.status == "ok":
            for k, v in r.result.arrays().items():
                arrays[f"{r.name}/{k}"] = np.asarray(v)
    with atomic_folder(final) as tmp:
        (tmp / DESIGN).write_text(design_to_toml(design), encoding="utf-8")
        write_json(tmp / RESULTS, results)
        np.savez_compressed(tmp / ARRAYS, **arrays)
        written = write_reports(tmp, formats)
    reports = tuple(final / p.name for p in written)
    return RunResult(design, tuple(records), tuple(checks), code, run_dir=final,
                     reports=reports, provenance=prov)
