"""The ``workbench`` command: run, check, report, list.

Exit codes
----------
0    every requirement met (``report``: the report was re-rendered; the run's verdict is printed)
1    a requirement or certificate failed
2    bad input (a design file, an argument, a run folder)
3    numerical failure (a stage could not compute its result)
4    a missing optional dependency (e.g. WeasyPrint for PDF reports)
5    internal error: a bug (the traceback goes to a log file, the message says where)
130  interrupted (Ctrl-C or SIGTERM); nothing half-written is left behind
141  the output's reader stopped reading (``workbench list | head``); the rest was dropped
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

from .errors import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_MISSING_DEPENDENCY,
    EXIT_OK,
    MissingDependency,
    SpecError,
    WorkbenchError,
)

__all__ = ["main", "console", "build_parser"]

EPILOG = """exit codes:
  0    every requirement met (report: the report was re-rendered)
  1    a requirement or certificate failed
  2    bad input (design file, argument, run folder)
  3    numerical failure (a stage could not compute its result)
  4    a missing optional dependency (e.g. weasyprint for --format pdf)
  5    internal error: a bug in the workbench (the traceback is written to a log file)
  130  interrupted (Ctrl-C or SIGTERM); nothing half-written is left behind
  141  the output's reader stopped reading (e.g. | head); the rest was dropped
"""


def _formats(value: str | None):
    if value is None:
        return None
    return {"html": ("html",), "pdf": ("pdf",), "both": ("html", "pdf")}[value]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    p = argparse.ArgumentParser(
        prog="workbench",
        description="Design, verify and report multirotor flight controllers.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser(
        "run",
        help="run a design file end to end and write its report",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("design", metavar="DESIGN", help="design file (.toml)")
    r.add_argument(
        "--out",
        default="reports",
        metavar="DIR",
        help="parent folder of the run folder (default: reports)",
    )
    r.add_argument(
        "--format",
        choices=("html", "pdf", "both"),
        default=None,
        help="report format (default: the design's report.formats)",
    )
    r.add_argument(
        "--json", action="store_true", help="print a JSON summary on stdout; no progress bars"
    )
    r.add_argument(
        "--quiet",
        action="store_true",
        help="no progress on stderr (by default a bar on a terminal, a line per stage otherwise)",
    )
    r.add_argument("--seed", type=int, default=None, metavar="S", help="override simulation.seed")
    r.add_argument(
        "--force",
        action="store_true",
        help="run even when the estimated simulation cost is above the budget",
    )
    r.add_argument(
        "--flights",
        type=int,
        default=None,
        metavar="N",
        help="fly a campaign of N flights (overrides campaign.flights; adds a [campaign] of "
        "the first scenario when the design has none)",
    )
    where = r.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="the campaign's chunks on a pool of N processes (default: in this process)",
    )
    where.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="N",
        help="the campaign's chunks on N threads of this process (the compiled kernels release "
        "the GIL; each thread flies its own copy of the controllers)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="the campaign's chunks on a Dask cluster, e.g. tcp://host:8786 (the dask extra)",
    )

    c = sub.add_parser("check", help="validate design files; write nothing")
    c.add_argument("designs", nargs="+", metavar="DESIGN")

    rep = sub.add_parser("report", help="re-render the report of a saved run folder")
    rep.add_argument("run_dir", metavar="RUN_DIR")
    rep.add_argument(
        "--format",
        choices=("html", "pdf", "both"),
        default=None,
        help="default: the formats the run was made with",
    )
    rep.add_argument("--quiet", action="store_true", help="no progress on stderr")

    sub.add_parser("list", help="list design files, controller kinds and vehicle presets")
    return p


#: Held by a progress bar's ticker while it redraws, and by a thread that forks (below): a
#: forked copy (the side stage's, the report's figure processes) never starts while the
#: ticker is half-way through writing to stderr, holding the stream's lock in the copy.
_TICK_LOCK = threading.Lock()
if hasattr(os, "register_at_fork"):  # POSIX
    os.register_at_fork(
        before=_TICK_LOCK.acquire,
        after_in_parent=_TICK_LOCK.release,
        after_in_child=_TICK_LOCK.release,
    )


class _Progress:
    """Progress of a run on stderr: a bar on a terminal, otherwise a line per step.

    The runner calls :meth:`stage` when each stage starts and ends; the report steps
    (HTML, PDF) follow as :meth:`step` blocks, numbered after the stages.  Off a
    terminal every step prints a line when it starts and one when it ends (with its
    status and wall time), so piped output shows a slow step while it runs.
    """

    def __init__(self, stream, *, tty: bool, report_steps: int = 0, enabled: bool = True):
        self.stream, self.tty, self.enabled = stream, tty, enabled
        self.report_steps, self.total, self.index = report_steps, None, 0
        self.bar, self._ticker, self._stop = None, None, None

    def _line(self, text: str) -> None:
        print(f"workbench: {text}", file=self.stream, flush=True)

    def _begin(self, i: int, total: int, title: str) -> None:
        self.index, self.total = i, total
        if not self.enabled:
            return
        if not self.tty:
            self._line(f"[{i}/{total}] {title} ...")
            return
        if self.bar is None:
            from tqdm import tqdm

            try:  # a terminal that reports no size (0 × 0) would hide the bar
                size = os.get_terminal_size(self.stream.fileno())
                cols, rows = size.columns or 80, size.lines or 24
            except (OSError, AttributeError, ValueError):
                cols, rows = 80, 24
            self.bar = tqdm(
                total=total,
                file=self.stream,
                unit="step",
                leave=False,
                ncols=cols,
                nrows=rows,
                bar_format="{desc:<40.40}{bar:20}| {n_fmt}/{total_fmt} [{elapsed}]",
            )
            self._stop = threading.Event()

            def tick(bar=self.bar, stop=self._stop):  # the elapsed time moves in a long step
                while not stop.wait(0.5):
                    with _TICK_LOCK:  # not across a fork (see _TICK_LOCK)
                        bar.refresh()

            self._ticker = threading.Thread(target=tick, daemon=True)
            self._ticker.start()
        self.bar.set_description_str(title)

    def _end(self, i: int, total: int, title: str, status: str, seconds: float) -> None:
        if not self.enabled:
            return
        if not self.tty:
            self._line(f"[{i}/{total}] {title}: {status} ({seconds:.2f} s)")
        elif self.bar is not None:
            self.bar.update()

    def stage(self, i: int, n: int, title: str, record) -> None:
        """The runner's progress hook (``progress(i, n, title, record)``)."""
        total = n + self.report_steps
        if record is None:
            self._begin(i, total, title)
        else:
            self._end(i, total, title, record.status, record.seconds)

    def step(self, title: str):
        """A context manager: one report step after the stages."""
        import contextlib

        @contextlib.contextmanager
        def block():
            i = self.index + 1
            total = self.total if self.total is not None else self.report_steps
            self._begin(i, total, title)
            t0, status = time.perf_counter(), "failed"
            try:
                yield
                status = "ok"
            finally:
                self._end(i, total, title, status, time.perf_counter() - t0)

        return block()

    def close(self) -> None:
        if self._stop is not None:
            self._stop.set()
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _write_with_progress(run_dir, formats, prog: _Progress) -> list:
    """``write_reports(run_dir, formats)``, the HTML and the PDF each a progress step."""
    from .report import write_pdf, write_reports

    with prog.step("report: HTML and figures"):
        paths = list(write_reports(run_dir, ("html",)))
    if "pdf" in formats:
        run_dir = Path(run_dir)
        with prog.step("report: PDF (laying out the pages)"):
            html = (run_dir / "report.html").read_text(encoding="utf-8")
            paths.append(write_pdf(html, run_dir / "report.pdf", base=run_dir))
    return paths


def _err(msg: str) -> None:
    print(f"workbench: error: {msg}", file=sys.stderr)


def _print_errors(exc: SpecError) -> None:
    for e in getattr(exc, "errors", [exc]):
        print(str(e), file=sys.stderr)


def _cmd_check(args) -> int:
    from .pipeline import load_design

    code = EXIT_OK
    for path in args.designs:
        try:
            d = load_design(path)
        except SpecError as exc:
            _print_errors(exc)
            code = EXIT_BAD_INPUT
            continue
        from .pipeline import estimate_cost

        c = estimate_cost(d)
        print(
            f"{path}: ok (design {d.name!r}, sha256 {d.hash[:12]}); {c['flights']} flights, "
            + (
                f"a campaign of {c['campaign_flights']} single-vehicle flights, "
                if c.get("campaign_flights")
                else ""
            )
            + f"{c['vehicle_steps']:.3g} vehicle-steps (at least {c['seconds']:.1f} s of simulation; Python controllers and tuning stages take longer)"
            + (" — above the budget: `run` needs --force" if c["over_budget"] else "")
        )
    return code


def _with_flights(design, flights):
    """``design`` with a campaign of ``flights`` flights (``--flights``)."""
    if flights is None:
        return design
    from .pipeline import with_changes

    if flights < 1:
        raise SpecError("--flights", f"got {flights}; expected a whole number >= 1")
    if design.campaign is not None:
        return with_changes(design, {"campaign.flights": flights})
    fid = (
        "realistic" if "realistic" in design.simulation.fidelity else design.simulation.fidelity[0]
    )
    return with_changes(design, {"campaign": {"flights": flights, "fidelity": [fid]}})


def _campaign_executor(args, design):
    """(executor, workers, close) for ``--workers`` / ``--threads`` / ``--scheduler``."""
    workers, scheduler = getattr(args, "workers", None), getattr(args, "scheduler", None)
    threads = getattr(args, "threads", None)
    given = [
        (flag, v)
        for flag, v in (("--workers", workers), ("--threads", threads), ("--scheduler", scheduler))
        if v is not None
    ]
    if given and design.campaign is None:
        raise SpecError(
            given[0][0], f"{args.design} has no [campaign]; add one or pass --flights N"
        )
    for flag, v in given:
        if flag != "--scheduler" and v < 1:
            raise SpecError(flag, f"got {v}; expected a whole number >= 1")
    if threads is not None:
        import concurrent.futures as cf

        pool = cf.ThreadPoolExecutor(max_workers=threads, thread_name_prefix="campaign")
        return pool, None, pool.shutdown
    if scheduler is None:
        return None, workers, lambda: None
    try:
        from distributed import Client
    except ImportError:
        raise MissingDependency(
            "--scheduler needs dask.distributed: pip install 'workbench[dask]'"
        ) from None
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise SpecError("--scheduler", f"got {scheduler!r}: cannot connect ({exc})") from None
    return client.get_executor(retries=2), None, client.close


def _cmd_run(args) -> int:
    from .pipeline import estimate_cost, load_design, run
    from .report import check_formats

    t0 = time.perf_counter()
    design = _with_flights(load_design(args.design, seed=args.seed), args.flights)
    formats = _formats(args.format) or tuple(design.report.formats)
    check_formats(formats)  # before any stage runs: a missing WeasyPrint is exit 4 at once
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SpecError("--out", f"got {args.out!r}: a file, not a folder")
    cost = estimate_cost(design)
    if cost["over_budget"] and not args.force:
        raise SpecError(
            "<design>",
            f"{args.design}: {cost['vehicle_steps']:.3g} vehicle-steps ({cost['flights']} "
            f"flights, about {cost['seconds'] / 60:.0f} min at "
            f"{cost['vehicle_steps'] / max(cost['seconds'], 1e-9):.0e} steps/s) is above the "
            f"budget of {cost['budget']:.3g}; lower counts, durations or physics_hz, or pass "
            f"--force",
        )
    prog = _Progress(
        sys.stderr,
        tty=sys.stderr.isatty(),
        report_steps=1 + ("pdf" in formats),
        enabled=not (args.json or args.quiet),
    )
    executor, workers, close = _campaign_executor(args, design)
    try:
        res = run(
            design,
            out=args.out,
            progress=prog.stage,
            finalize=lambda tmp: _write_with_progress(tmp, formats, prog),
            executor=executor,
            workers=workers,
        )
    finally:
        prog.close()
        close()
    total = time.perf_counter() - t0
    if args.json:
        print(
            json.dumps(
                {
                    "design": design.name,
                    "exit_code": res.exit_code,
                    "summary": res.summary,
                    "run_dir": str(res.run_dir),
                    "reports": [str(p) for p in res.reports],
                    "checks": [c.to_dict() for c in res.checks],
                    "failed_stages": [r.error for r in res.records if r.status == "failed"],
                    "seconds": round(total, 2),
                    "pipeline_seconds": res.provenance["pipeline_seconds"],
                },
                indent=1,
                default=str,
            )
        )
        return res.exit_code
    for r in res.records:
        if r.status == "failed":
            print(f"FAILED {r.error['message']}")
            for k, v in (r.error.get("details") or {}).items():
                print(f"    {k}: {v}")
    for c in res.checks:
        mark = "pass" if c.verdict else "FAIL"
        where = "/".join(x for x in (c.variant, c.scenario, c.fidelity) if x)
        where = f" [{where}]" if where else ""
        expl = " — " + c.explanation if c.explanation and not c.verdict else ""
        unit = f" {c.unit}" if c.unit and c.unit != "-" else ""
        print(
            f"{mark} {c.kind}: {c.name}{where}: {c.value:.4g}{unit} "
            f"({c.relation} {c.limit:.4g}{unit}){expl}"
        )
    print(
        f"{design.name}: {res.summary} (exit code {res.exit_code}); "
        f"pipeline {res.provenance['pipeline_seconds']:.1f} s, total {total:.1f} s"
    )
    print(f"run folder: {res.run_dir}")
    for p in res.reports:
        print(f"report: {p}")
    return res.exit_code


def _cmd_report(args) -> int:
    from .runs import load_run

    run = load_run(args.run_dir)
    formats = _formats(args.format)
    if formats is None:
        formats = tuple(run.results.get("design", {}).get("report", {}).get("formats", ["html"]))
        if (Path(args.run_dir) / "report.pdf").exists() and "pdf" not in formats:
            formats = formats + ("pdf",)
    prog = _Progress(
        sys.stderr,
        tty=sys.stderr.isatty(),
        report_steps=1 + ("pdf" in formats),
        enabled=not args.quiet,
    )
    try:
        written = _write_with_progress(args.run_dir, formats, prog)
    finally:
        prog.close()
    for p in written:
        print(f"report: {p}")
    print(f"the run's verdict: {run.results['summary']} (exit code {run.results['exit_code']})")
    return EXIT_OK


def _cmd_list(args) -> int:
    print("designs:")
    ddir = Path("designs")
    found = sorted(ddir.glob("*.toml")) if ddir.is_dir() else []
    from .pipeline import load_design

    for p in found:
        try:
            d = load_design(p)
            print(f"  {p}  {d.description}")
        except SpecError as exc:
            print(
                f"  {p}  (invalid: {len(getattr(exc, 'errors', [exc]))} errors; "
                f"run `workbench check {p}`)"
            )
    if not found:
        print("  (no designs/ folder here)")
    from .pipeline import all_kinds

    print("controller kinds:")
    for k in all_kinds().values():
        print(f"  {k.name:14s} {k.summary}")
        print(f"  {'':14s} plant models: {', '.join(k.plants)}; needs: {k.needs}")
        stages = ", ".join(s.name for s in k.stages)
        print(f"  {'':14s} stages per variant: {stages or '(none)'}")
    print("vehicles:")
    try:
        from .vehicles import list_presets
    except ImportError as exc:
        print(f"  (workbench.vehicles unavailable: {exc})")
        return EXIT_OK
    for name in list_presets():
        print(f"  {name}")
    return EXIT_OK


def _on_sigterm(signum, frame):  # a polite kill cleans up like Ctrl-C
    raise KeyboardInterrupt


def _internal_error(exc: BaseException, args) -> int:
    """A bug: say so, write the traceback to a log file (not the screen), exit 5."""
    import datetime
    import tempfile
    import traceback

    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    stamp = datetime.datetime.now().strftime("%Y%m%dT%H%M%S")
    folder = Path(getattr(args, "out", None) or tempfile.gettempdir())
    try:
        if not folder.is_dir():
            folder = Path(tempfile.gettempdir())
        log = folder / f"workbench-internal-error-{stamp}-{os.getpid()}.log"
        log.write_text(f"workbench {' '.join(sys.argv[1:])}\n\n{text}", encoding="utf-8")
        where = f"the traceback is in {log}"
    except OSError:
        where = "the traceback could not be written"
    _err(
        f"internal error ({type(exc).__name__}: {exc}); this is a bug in the workbench, not in "
        f"your input: {where}; please report it with that file and the design"
    )
    return EXIT_INTERNAL


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``workbench`` console script; returns the exit code."""
    import signal

    parser = build_parser()
    args = parser.parse_args(argv)
    handler = {"run": _cmd_run, "check": _cmd_check, "report": _cmd_report, "list": _cmd_list}[
        args.command
    ]
    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (e.g. called from a worker): leave it alone
        previous = None
    pages = _ordinary_pages()
    try:
        return handler(args)
    except SpecError as exc:
        _print_errors(exc)
        return EXIT_BAD_INPUT
    except MissingDependency as exc:
        _err(str(exc))
        return EXIT_MISSING_DEPENDENCY
    except WorkbenchError as exc:
        _err(str(exc))
        return exc.exit_code
    except KeyboardInterrupt:
        _err("interrupted; no run folder was written or replaced")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `workbench list | head`: the reader has what it wanted
        _drop_stdout()
        return EXIT_BROKEN_PIPE
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError) as exc:
        _err(f"{exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # anything else is a bug: no raw traceback on screen
        return _internal_error(exc, args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if pages is not None:
            pages(True)


def _drop_stdout() -> None:
    """Point standard output at the null device: what is still buffered for a closed pipe is
    dropped instead of raising again when Python flushes it at exit."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # no file descriptor (captured in a test)
        pass


def _ordinary_pages():
    """Stop numpy asking for transparent huge pages while a command runs; returns the
    function that asks again (None when nothing was changed).

    numpy advises the kernel to back every array of 4 MB or more with 2 MB pages. Where the
    kernel then compacts memory when such a page is first written (transparent huge pages
    and their defrag in ``madvise`` mode, a common Linux default), a run's fresh histories
    stall on it. On the 2-core reference machine ``workbench run designs/flagship.toml
    --format html`` took 9.75 s against 10.18 s wall and 1.26 s against 1.73 s of system
    time without the advice and with it (medians of five interleaved pairs; the
    verification stage 3.1 s against 3.4–3.9 s in three pairs at another time).
    ``NUMPY_MADVISE_HUGEPAGE`` set in the environment (0 or 1) decides instead, as numpy
    documents."""
    if os.environ.get("NUMPY_MADVISE_HUGEPAGE") is not None:
        return None
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # a numpy without the switch (not Linux builds, very old releases)
        return None
    if not _set_madvise_hugepage(False):
        return None  # it was off already
    return _set_madvise_hugepage


def console() -> None:
    """The ``workbench`` command: :func:`main`, then the process ends at once.

    When a command returns, what it wrote is closed and in place. The exit handlers still
    run (``atexit``: a process pool's or a Dask cluster's shutdown, temporary folders) and
    the standard streams are flushed; then the process ends with :func:`os._exit` instead of
    taking down every module and object one by one, which takes 0.6–0.7 s after a flagship
    run (its compiled kernels and 700 MB of arrays). A thread still running (none of the
    workbench's own) gets the ordinary exit, which waits for it.
    """
    import atexit

    code = main()
    me = threading.current_thread()
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's, since 3.0
    if run_exit_handlers is None or any(
        t is not me and t.is_alive() and not t.daemon for t in threading.enumerate()
    ):
        sys.exit(code)
    try:
        run_exit_handlers()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe: nothing more can be said
                pass
        os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
