"""The runner: sequence the stages, collect the checks, write the run folder.

The runner knows nothing of what a stage computes, nor of any controller kind.  It
runs the common stages (``vehicle``, ``model``), then each variant's own stages
(``<variant>/<stage>``, from its kind's registration), then ``verification`` over
the variants whose stages succeeded.  A result has ``to_dict()`` (JSON-able),
``arrays()`` (name -> ndarray) and ``checks()``.  The verdict of a run is its exit
code:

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

The runner does not render reports: :func:`run` takes a ``finalize(tmp_dir)``
callback (the CLI passes the report's ``write_reports``) that runs inside the
temporary run folder before it is moved into place, so a report is never
half-written either.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import gc
import importlib.metadata
import os
import platform
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import (
    EXIT_NUMERICAL,
    EXIT_OK,
    EXIT_REQUIREMENT,
    NumericalError,
    SpecError,
    WorkbenchError,
)
from ..results import Check, write_json
from ..runs import ARRAYS, DESIGN, RESULTS, RESULTS_SCHEMA, atomic_folder
from ._kinds import get_kind
from ._spec import Design, design_to_toml

__all__ = [
    "Stage",
    "Check",
    "StageRecord",
    "RunResult",
    "run",
    "run_stages",
    "provenance",
    "design_stages",
    "RESULTS_SCHEMA",
]

_PACKAGES = (
    "workbench",
    "numpy",
    "scipy",
    "control",
    "slycot",
    "cvxpy",
    "clarabel",
    "matplotlib",
    "numba",
    "jinja2",
    "pydantic",
    "weasyprint",
)


@dataclass(frozen=True)
class Stage:
    """A pipeline stage.

    Attributes
    ----------
    name : str
        Stage id: key in results.json and prefix of its arrays.
    func : callable
        ``func(**inputs)``; ``inputs`` are the results of the stages named in ``needs``
        (by the names given in ``args``, default the stage ids).
    needs : tuple of str
        Stage ids this stage needs.
    title : str
        Human name for progress and the report.
    args : tuple of str, optional
        Keyword names under which the ``needs`` results are passed.
    checks_only : bool
        The stage only checks (the certificates): no later stage reads its result, and one
        that sees every earlier result (``"_done"``, the verification) only asks whether it
        succeeded. :func:`run_stages` may then run it beside the stages after it, in a
        forked copy of the process or a thread (``$WORKBENCH_STAGE_THREADS``,
        ``$WORKBENCH_SIDE_STAGE``), with the same results as one after the other; its result
        must then pickle (:func:`workbench.results.pickle_reducers`).

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench.pipeline import Stage, load_design, run_stages
    >>> design = load_design(Path(wb.__file__).parents[1] / "designs" / "flagship.toml")
    >>> stage = Stage("vehicle", lambda: wb.pipeline.build_vehicle(design), (), "vehicle")
    >>> records, checks, code = run_stages(design, [stage])
    >>> records[0].name, records[0].status, records[0].result.preset, code
    ('vehicle', 'ok', 'bebop2', 0)
    """

    name: str
    func: Callable[..., Any]
    needs: tuple = ()
    title: str = ""
    args: tuple = ()
    checks_only: bool = False


@dataclass(frozen=True)
class StageRecord:
    """What happened to one stage: ``status`` is ``"ok"``, ``"failed"`` or ``"skipped"``.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> records, checks, code = pipeline.run_stages(design, pipeline.design_stages(design)[:2])
    >>> [(r.name, r.status) for r in records]
    [('vehicle', 'ok'), ('model', 'ok')]
    """

    name: str
    title: str
    status: str
    seconds: float
    result: Any = None
    error: dict | None = None
    cpu_seconds: float = 0.0

    def to_dict(self) -> dict:
        out = {"title": self.title, "status": self.status, "seconds": round(self.seconds, 3)}
        out["cpu_seconds"] = round(self.cpu_seconds, 3)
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

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> res.exit_code, res.run_dir.name, (res.run_dir / "results.json").exists()
    (1, 'crazyflie_rotor_failure-seed1', True)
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


def _blas_limit():
    """BLAS threads for a stage: ``$WORKBENCH_BLAS_THREADS`` (default 1, ``auto``: the BLAS
    library's own). The stages' dense work is small (tens of states), where a second thread
    costs more than it saves; the simulator's kernels do not use BLAS."""
    value = os.environ.get("WORKBENCH_BLAS_THREADS", "1").strip().lower()
    if value in ("", "auto"):
        return contextlib.nullcontext()
    if not (value.isdigit() and int(value) >= 1):
        raise SpecError(
            "WORKBENCH_BLAS_THREADS", f"expected a thread count >= 1 or 'auto', got {value!r}"
        )
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(value), user_api="blas")


def _version(pkg: str) -> str:
    try:
        return importlib.metadata.version(pkg)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _git_state(root: Path | None = None) -> dict:
    """The git commit of the workbench's source tree and whether it has local changes.

    ``root`` defaults to the folder holding the ``workbench`` package; it counts as a
    checkout only when it is the top of a git work tree (a package installed into
    another repository's folder is not that repository's code).
    """
    import subprocess

    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]

    def git(*args):
        return subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )

    try:
        top = git("rev-parse", "--show-toplevel")
        if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root.resolve():
            return {"commit": None, "dirty": None, "text": "not a git checkout"}
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None, "text": "a git checkout with no commit"}
        changed = git("status", "--porcelain", "--untracked-files=all", "--", "workbench")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None, "text": "not a git checkout (git not available)"}
    sha = head.stdout.strip()
    files = [ln for ln in changed.stdout.splitlines() if ln.strip()]
    dirty = bool(files) or changed.returncode != 0
    text = sha + (
        f" with uncommitted changes to {len(files)} file(s) of the workbench package"
        if dirty
        else " (clean)"
    )
    return {"commit": sha, "dirty": dirty, "text": text}


def _machine() -> dict:
    """CPU model, logical cores and architecture of this machine."""
    cpu = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu or platform.processor() or "unknown",
        "cores": os.cpu_count(),
        "arch": platform.machine(),
    }


def provenance(design: Design) -> dict:
    """Package versions, python, platform, machine, git commit, design hash and seed.

    Parameters
    ----------
    design : Design
        The design run.

    Returns
    -------
    dict
        ``design_name``, ``design_hash``, ``seed``, ``python``, ``platform``,
        ``packages`` (package name -> version), ``machine`` (``cpu`` model, ``cores``,
        ``arch``) and ``git`` (``commit``, ``dirty``, and ``text``: the commit and
        whether the package has uncommitted changes, or "not a git checkout").

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> p = pipeline.provenance(design)
    >>> p["design_name"], p["design_hash"] == design.hash, p["seed"]
    ('crazyflie_rotor_failure', True, 1)
    """
    return {
        "design_name": design.name,
        "design_hash": design.hash,
        "seed": design.simulation.seed,
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "packages": {p: _version(p) for p in _PACKAGES},
        "machine": _machine(),
        "git": _git_state(),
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
    failed = [c for c in checks if not c.verdict]
    if code == EXIT_OK:
        return f"every check passed ({len(checks)} checks)"
    if code == EXIT_REQUIREMENT:
        return f"{len(failed)} of {len(checks)} checks failed"
    bad = [r for r in records if r.status == "failed"]
    if bad:
        return bad[0].error["message"]
    return "failed"


def design_stages(
    design: Design, *, executor=None, workers: int | None = None, chunk_dir: Path | None = None
) -> list[Stage]:
    """The stages of ``design`` in order: vehicle, model, each variant's own, verification
    (and ``campaign`` when the design has a ``[campaign]``).

    Parameters
    ----------
    design : Design
        The design; each variant's kind gives its stages, named ``"<variant>/<stage>"``.
    executor : concurrent.futures.Executor, optional
        Where the campaign's chunks run (default: in this process), e.g. a Dask
        ``Client(address).get_executor()``.
    workers : int, optional
        The campaign's chunks on a process pool of this many workers instead.
    chunk_dir : Path, optional
        Where the campaign saves its chunks as they finish (and resumes from).

    Returns
    -------
    list of Stage
        The stages, each after the stages it needs.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> [s.name for s in pipeline.design_stages(design)]
    ['vehicle', 'model', 'hinf/synthesis', 'hinf/reduction', 'hinf/certificates', 'verification']
    """
    from ._stages import build_model, build_vehicle, variant_context, verify

    stages = [
        Stage("vehicle", lambda: build_vehicle(design), (), "vehicle"),
        Stage(
            "model",
            lambda vehicle: build_model(design, vehicle),
            ("vehicle",),
            "trim and linearisation",
        ),
    ]
    variant_ids = {}
    for vname, vspec in design.controllers.items():
        kind = get_kind(vspec.kind)
        ids = []
        for st in kind.stages:

            def func(vehicle, model, _st=st, _v=vname, **inputs):
                return _st.func(variant_context(design, _v, vehicle, model), **inputs)

            sid = f"{vname}/{st.name}"
            stages.append(
                Stage(
                    sid,
                    func,
                    ("vehicle", "model") + tuple(f"{vname}/{n}" for n in st.needs),
                    f"{vname}: {st.title or st.name}",
                    ("vehicle", "model") + tuple(st.needs),
                    st.checks_only,
                )
            )
            ids.append((st.name, sid))
        variant_ids[vname] = ids

    def verification(vehicle, model, _done):
        variants = {}
        for vname, ids in variant_ids.items():
            if all(sid in _done for _, sid in ids):
                variants[vname] = (
                    variant_context(design, vname, vehicle, model),
                    {n: _done[sid] for n, sid in ids},
                )
        if not variants:
            raise NumericalError("no controller variant has a result to fly")
        return verify(design, vehicle, model, variants)

    stages.append(
        Stage(
            "verification",
            verification,
            ("vehicle", "model"),
            "nonlinear verification",
            ("vehicle", "model", "_done"),
        )
    )
    if design.campaign is not None:
        from ._campaign import run_design_campaign

        def campaign(vehicle, model, _done):
            variants = {
                vname: (
                    variant_context(design, vname, vehicle, model),
                    {n: _done[sid] for n, sid in ids},
                )
                for vname, ids in variant_ids.items()
                if all(sid in _done for _, sid in ids)
            }
            if not variants:
                raise NumericalError("no controller variant has a result to fly")
            return run_design_campaign(
                design,
                vehicle,
                model,
                variants,
                executor=executor,
                workers=workers,
                chunk_dir=chunk_dir,
            )

        stages.append(
            Stage(
                "campaign",
                campaign,
                ("vehicle", "model"),
                f"campaign of {design.campaign.flights} flights",
                ("vehicle", "model", "_done"),
            )
        )
    return stages


def run_stages(
    design: Design,
    stages: Sequence[Stage] | None = None,
    *,
    progress: bool = False,
    inputs: dict | None = None,
) -> tuple[list[StageRecord], list[Check], int]:
    """Run ``stages`` (default :func:`design_stages`) in order on ``design``; no files.

    Parameters
    ----------
    design : Design
    stages : sequence of Stage, optional
    progress : bool or callable
        ``True``: a tqdm bar over the stages on stderr.  A callable is called as
        ``progress(i, n, title, None)`` when stage ``i`` of ``n`` (from 1) starts and
        ``progress(i, n, title, record)`` with its :class:`StageRecord` when it ends (always
        from the calling thread).
    inputs : dict, optional
        Results given in advance, by stage id (they are not re-run).

    Returns
    -------
    records : list of StageRecord
        In the stages' order.
    checks : list of Check
    exit_code : int
        0, 1 or the failed stage's code (3 for a numerical failure).

    Notes
    -----
    A :attr:`~Stage.checks_only` stage that no later stage needs runs beside the stages after
    it (``$WORKBENCH_STAGE_THREADS``, default ``auto``: with two cores or more; ``1``: one
    after the other), one such stage at a time, under one BLAS-thread limit: in a forked copy
    of the process, its result sent back pickled (``$WORKBENCH_SIDE_STAGE``, default ``fork``;
    ``thread``, or a platform without ``os.fork``: in a thread). A copy that fails is killed
    and the stage runs in the process when it is joined. A stage
    that sees every earlier result (``"_done"``, the verification) runs meanwhile as if the
    side stage succeeds, and runs again after it when it failed, so the records, checks and
    exit code are those of the stages one after the other; the side stage's end is reported
    when it is joined. Each
    record's CPU seconds are its own (the side stage: its copy's, or its thread's) or the
    process's less the side stage's thread over the same time.

    While the stages run, the garbage collector sees only the objects the running stage made:
    those made before it (imports, earlier results) are frozen (``gc.freeze``) until the
    stages end, unless the caller froze objects itself.

    Examples
    --------
    The Crazyflie rotor-failure design stops at its model: the trim needs 2529 rad/s, the
    rotors give 2500 (exit code 1, a failed check).

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> designs = Path(wb.__file__).parents[1] / "designs"
    >>> design = pipeline.load_design(designs / "crazyflie_rotor_failure.toml")
    >>> records, checks, code = pipeline.run_stages(design, pipeline.design_stages(design)[:2])
    >>> code, [c.name for c in checks if not c.verdict][:1]
    (1, ['trim within the rotor-speed limits'])
    """
    if stages is None:
        stages = design_stages(design)
    stages = list(stages)
    done: dict[str, Any] = dict(inputs or {})
    records: list[StageRecord | None] = []
    bar = None
    hook = progress if callable(progress) else None
    if progress and hook is None:
        from tqdm import tqdm

        bar = tqdm(
            total=len(stages),
            file=sys.stderr,
            unit="stage",
            leave=False,
            bar_format="{desc:<32}{bar:20}| {n_fmt}/{total_fmt} [{elapsed}]",
        )

    def ended(i, stage, record):
        records[i - 1] = record
        if record.status == "ok":
            done[stage.name] = record.result
        if bar is not None:
            bar.update()
        if hook is not None:
            hook(i, len(stages), stage.title or stage.name, record)

    overlap = _stage_threads() > 1
    side: _SideStage | None = None  # a checks-only stage running in its thread
    freeze = _OldObjects()
    blas = contextlib.ExitStack()  # one BLAS limit for as long as a stage runs beside others
    limited = False

    def join():
        nonlocal side
        if side is not None:
            s_, side = side, None
            ended(s_.index, s_.stage, s_.join())

    try:
        for i, stage in enumerate(stages, 1):
            freeze.now()
            if bar is not None:
                bar.set_description_str(stage.title or stage.name)
            if hook is not None:
                hook(i, len(stages), stage.title or stage.name, None)
            records.append(None)
            if side is not None and side.stage.name in stage.needs:
                join()
            missing = [n for n in stage.needs if n not in done]
            if missing:
                ended(
                    i,
                    stage,
                    StageRecord(
                        stage.name,
                        stage.title,
                        "skipped",
                        0.0,
                        error={"message": "not run: needs " + ", ".join(missing)},
                    ),
                )
                continue
            # "_done" in args: the stage also sees every earlier result (verification
            # flies whichever variants succeeded); a checks-only stage still running counts
            # as succeeded, and the stage runs again without it if it did not
            kwargs = {a: done[n] for a, n in zip(stage.args or stage.needs, stage.needs)}
            ahead = "_done" in stage.args and side is not None
            if "_done" in stage.args:
                kwargs["_done"] = {**done, side.stage.name: None} if ahead else done
            later = {n for st in stages[i:] for n in st.needs}
            if overlap and stage.checks_only and stage.name not in later:
                join()  # one at a time beside the others
                if not limited:
                    blas.enter_context(_blas_limit())
                    limited = True
                side = _SideStage(i, stage, kwargs)
                continue
            record = _run_one(stage, kwargs, side)
            if ahead:
                failed = side.stage.name
                join()
                if failed not in done:  # it failed: the stage as it would have run after it
                    kwargs["_done"] = done
                    record = _run_one(stage, kwargs, None)
            ended(i, stage, record)
        join()
    finally:
        if side is not None:
            side.cancel()
        freeze.end()
        blas.close()
        if bar is not None:
            bar.close()
    checks: list[Check] = []
    code = EXIT_OK
    for rec in records:
        if rec.status == "failed":
            if code == EXIT_OK or code == EXIT_REQUIREMENT:
                e = rec.error["exit_code"]
                code = e if e != EXIT_OK else EXIT_NUMERICAL
        elif rec.status == "ok":
            for c in rec.result.checks():
                checks.append(c)
                if not c.verdict and code == EXIT_OK:
                    code = EXIT_REQUIREMENT
    return records, checks, code


#: Whether :func:`run_stages` keeps the collector off the objects made before each stage
#: (``benchmarks/bench_gc.py`` turns it off for its baseline).
FREEZE_OLD_OBJECTS = True


class _OldObjects:
    """The garbage collector's view during the stages: only the objects the running stage
    made (``gc.freeze`` before each stage, ``gc.unfreeze`` at the end).

    A stage's imports (python-control, scipy, matplotlib: about a million objects) and the
    results of the stages before it are not garbage, but every full collection would walk
    them again, with the interpreter lock held: on the flagship about 0.2 s of the stages'
    wall time (``benchmarks/bench_gc.py``). The young generations are collected before each
    freeze, so what a stage left as cyclic garbage is not kept; what became garbage in the
    oldest generation is collected after the stages. A caller that froze objects itself keeps
    its own arrangement: nothing is done then.
    """

    def __init__(self):
        self.owned = FREEZE_OLD_OBJECTS and gc.isenabled() and gc.get_freeze_count() == 0

    def now(self) -> None:
        if self.owned:
            gc.collect(1)
            gc.freeze()

    def end(self) -> None:
        if self.owned:
            gc.unfreeze()
            self.owned = False


def _stage_threads() -> int:
    """``$WORKBENCH_STAGE_THREADS``: ``1`` runs the stages one after the other; the default
    ``auto`` lets a checks-only stage (:attr:`Stage.checks_only`) run in a thread beside the
    stages after it when this process may use two cores or more (and the platform can time a
    thread's CPU). The results are the same either way."""
    from ..parallel import env_threads

    if not hasattr(time, "pthread_getcpuclockid"):
        return 1
    return env_threads("WORKBENCH_STAGE_THREADS", 2)


def _attempt(stage: Stage, kwargs: dict) -> tuple[str, Any, dict | None]:
    """(status, result, error record) of ``stage.func(**kwargs)``; KeyboardInterrupt and
    SystemExit go on."""
    try:
        return "ok", stage.func(**kwargs), None
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # every failure of a stage is reported, none is hidden
        return "failed", None, _error_record(exc, stage)


def _run_one(stage: Stage, kwargs: dict, side: _SideStage | None) -> StageRecord:
    """Run ``stage`` here; its record (CPU seconds without those of ``side``'s thread)."""
    t0, c0 = time.perf_counter(), _cpu()
    s0 = side.cpu() if side is not None else 0.0
    with _blas_limit():
        status, result, err = _attempt(stage, kwargs)
    seconds, cpu = time.perf_counter() - t0, _cpu() - c0
    if side is not None:
        cpu -= side.cpu() - s0
    return StageRecord(
        stage.name, stage.title, status, seconds, result=result, error=err, cpu_seconds=cpu
    )


class _SideStage:
    """A checks-only stage running beside the stages after it; :meth:`join` gives its record.

    It runs in a forked copy of the process (:func:`workbench.parallel.fork_call`), whose
    result comes back pickled, where the platform can fork and ``$WORKBENCH_SIDE_STAGE`` is
    ``fork`` (the default), else in a thread. A copy has its own interpreter lock: the LMI
    solver holds the lock while it factorises, and in a thread it stalled the flights' own
    Python between their compiled runs. A copy that fails (dies, raises outside the stage,
    sends what does not pickle, or uses no CPU for 10 s: stuck) is killed and the stage runs
    here at :meth:`join`, so the record is that of the stage either way.
    """

    def __init__(self, index: int, stage: Stage, kwargs: dict):
        self.index, self.stage = index, stage
        self._kwargs = kwargs
        self._record: StageRecord | None = None
        self._raise: BaseException | None = None
        self._cpu_end: float | None = None
        self.thread: threading.Thread | None = None
        self._forked = None
        if _side_stage_mode() == "fork":
            from ..parallel import fork_call
            from ..results import pickle_reducers

            self._forked = fork_call(
                lambda: _timed_attempt(stage, kwargs), reducers=pickle_reducers()
            )
        if self._forked is None:
            self.thread = threading.Thread(
                target=self._run, args=(kwargs,), name=f"stage {stage.name}", daemon=True
            )
            self.thread.start()

    def _run(self, kwargs):
        status, result, err = "failed", None, None
        try:
            status, result, err, seconds, cpu = _timed_attempt(self.stage, kwargs, thread=True)
        except BaseException as exc:  # KeyboardInterrupt, SystemExit: raised again by join
            self._raise = exc
            seconds = cpu = 0.0
        self._cpu_end = time.thread_time()
        st = self.stage
        self._record = StageRecord(
            st.name, st.title, status, seconds, result=result, error=err, cpu_seconds=cpu
        )

    def cpu(self) -> float:
        """CPU seconds of the stage's thread so far (its clock read from another thread); 0
        when it runs in a copy of the process (whose CPU is not this process's)."""
        if self.thread is None:
            return 0.0
        if self._cpu_end is not None:
            return self._cpu_end
        try:
            return time.clock_gettime(time.pthread_getcpuclockid(self.thread.ident))
        except (OSError, ProcessLookupError):  # it has just ended
            self.thread.join()
            return self._cpu_end or 0.0

    def join(self) -> StageRecord:
        if self._forked is not None:
            forked, self._forked = self._forked, None
            # a copy that computes is waited for; one that used no CPU for 10 s is stuck
            # (on a lock it inherited) and is killed
            ok, value = forked.result(stall=10.0)
            if ok:
                status, result, err, seconds, cpu = value
                st = self.stage
                return StageRecord(
                    st.name, st.title, status, seconds, result=result, error=err, cpu_seconds=cpu
                )
            self._run(self._kwargs)  # the copy failed: the stage runs here
        elif self.thread is not None:
            self.thread.join()
        if self._raise is not None:
            raise self._raise
        return self._record

    def cancel(self) -> None:
        """Stop waiting: a copy is killed and reaped, a thread is waited for."""
        if self._forked is not None:
            self._forked.cancel()
            self._forked = None
        elif self.thread is not None:
            self.thread.join()


def _timed_attempt(stage: Stage, kwargs: dict, thread: bool = False):
    """(status, result, error record, seconds, CPU seconds) of :func:`_attempt`: the CPU of
    this thread (``thread``) or of this process (a forked copy)."""
    clock = time.thread_time if thread else time.process_time
    t0, c0 = time.perf_counter(), clock()
    status, result, err = _attempt(stage, kwargs)
    return status, result, err, time.perf_counter() - t0, clock() - c0


def _side_stage_mode() -> str:
    """``$WORKBENCH_SIDE_STAGE``: ``fork`` (the default; a thread where the platform cannot
    fork) or ``thread``."""
    from ..parallel import can_fork

    value = os.environ.get("WORKBENCH_SIDE_STAGE", "fork").strip().lower() or "fork"
    if value not in ("fork", "thread"):
        raise SpecError("WORKBENCH_SIDE_STAGE", f"expected 'fork' or 'thread', got {value!r}")
    return "fork" if value == "fork" and can_fork() else "thread"


def _cpu() -> float:
    """CPU seconds of this process and of its finished child processes (worker pools)."""
    t = os.times()
    return time.process_time() + t.children_user + t.children_system


def _folder_name(design: Design) -> str:
    return f"{design.name}-seed{design.simulation.seed}"


def run(
    design: Design,
    *,
    out: str | Path = "reports",
    stages: Sequence[Stage] | None = None,
    progress: bool = False,
    finalize: Callable[[Path], Sequence[Path]] | None = None,
    executor=None,
    workers: int | None = None,
) -> RunResult:
    """Run every stage of ``design`` and write its run folder.

    :func:`run_stages` runs the stages without writing anything.

    Parameters
    ----------
    design : Design
        From :func:`load_design`.
    out : path-like
        Parent folder; the run folder is ``out/<name>-seed<seed>`` (replaced if it exists).
    stages : sequence of Stage, optional
        Default :func:`design_stages`.
    progress : bool or callable
        tqdm bars on stderr, or a callable told of each stage (see :func:`run_stages`).
    finalize : callable, optional
        ``finalize(tmp_run_dir) -> [paths]``, called once the folder's results are
        written and before it is moved into place (the CLI renders the report here);
        the returned paths are reported relative to the final folder.
    executor, workers : optional
        Where a ``[campaign]``'s chunks run (see :func:`design_stages`).  Its chunks are
        saved as they finish beside the run folder (``out/.<name>-seed<seed>.chunks``); a
        run interrupted half-way resumes from them when run again, and they are removed
        once the run folder is in place.

    Returns
    -------
    RunResult

    Examples
    --------
    >>> import tempfile
    >>> import workbench as wb
    >>> from workbench import pipeline, report
    >>> from pathlib import Path
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_rotor_failure.toml")
    >>> res = pipeline.run(design, out=tempfile.mkdtemp(), stages=pipeline.design_stages(design)[:2])
    >>> res.exit_code, sorted(p.name for p in res.run_dir.iterdir())
    (1, ['arrays.npz', 'design.toml', 'results.json'])
    """
    created = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    t0, c0 = time.perf_counter(), _cpu()
    chunk_dir = None
    if stages is None and design.campaign is not None:
        chunk_dir = Path(out) / f".{_folder_name(design)}.chunks"
        stages = design_stages(design, executor=executor, workers=workers, chunk_dir=chunk_dir)
    records, checks, code = run_stages(design, stages, progress=progress)
    stage_seconds = time.perf_counter() - t0
    cpu_seconds = _cpu() - c0  # a stage's forked copy and worker processes included
    prov = provenance(design)
    prov["created"] = created
    prov["stage_seconds"] = {r.name: round(r.seconds, 3) for r in records}
    prov["stage_cpu_seconds"] = {r.name: round(r.cpu_seconds, 3) for r in records}
    prov["pipeline_seconds"] = round(stage_seconds, 3)
    prov["pipeline_cpu_seconds"] = round(cpu_seconds, 3)
    prov["cpu_count"] = os.cpu_count()
    out = Path(out)
    final = out / _folder_name(design)
    if final.resolve().parent != out.resolve():  # the name is one safe path component
        raise SpecError(
            "name", f"got {design.name!r}: the run folder {final} would not be inside --out {out}"
        )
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
        # uncompressed: the histories compress by 1.3x only, and zlib would take 0.3 s
        np.savez(tmp / ARRAYS, **arrays)
        written = list(finalize(tmp)) if finalize is not None else []
    if chunk_dir is not None:  # the campaign is in the run folder now
        import shutil

        shutil.rmtree(chunk_dir, ignore_errors=True)
    reports = tuple(final / Path(p).relative_to(tmp) for p in written)
    return RunResult(
        design, tuple(records), tuple(checks), code, run_dir=final, reports=reports, provenance=prov
    )
