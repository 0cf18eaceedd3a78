"""Progress of ``workbench run`` and ``workbench report`` on stderr, in real processes.

Off a terminal (a pipe) every stage and report step prints a line when it starts and when it
ends; ``--quiet`` prints none; on a terminal (a pseudo-terminal here) a bar is drawn instead.
"""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "pipeline"))
from pipeline_toys import toy_file  # noqa: E402

WORKBENCH = [sys.executable, "-m", "workbench.cli"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
#: the toy design's stages, in order, as the runner titles them
TOY_STAGES = (
    "vehicle",
    "trim and linearisation",
    "pd: gains and linear predictions",
    "pid: gains and linear predictions",
    "nonlinear verification",
)


def _run(args, **kw):
    return subprocess.run(
        [*WORKBENCH, *args], capture_output=True, text=True, timeout=300, env=ENV, **kw
    )


@pytest.fixture(scope="module")
def piped(tmp_path_factory):
    """``workbench run`` of the toy design with stderr a pipe."""
    tmp = tmp_path_factory.mktemp("progress")
    proc = _run(["run", str(toy_file(tmp)), "--out", str(tmp / "out")])
    assert proc.returncode == 0, proc.stderr
    return proc, tmp / "out" / "toy-seed3"


def test_piped_run_prints_a_line_per_stage_and_report_step(piped):
    proc, _ = piped
    lines = proc.stderr.splitlines()
    steps = (*TOY_STAGES, "report: HTML and figures")
    n = len(steps)
    for i, title in enumerate(steps, 1):
        assert f"workbench: [{i}/{n}] {title} ..." in lines
        ends = [ln for ln in lines if ln.startswith(f"workbench: [{i}/{n}] {title}: ok (")]
        assert len(ends) == 1, lines
        assert re.fullmatch(r".*: ok \(\d+\.\d\d s\)", ends[0])
    # each step starts before it ends, and the steps come in order
    order = [lines.index(f"workbench: [{i}/{n}] {t} ...") for i, t in enumerate(steps, 1)]
    assert order == sorted(order)
    assert "\r" not in proc.stderr  # no bar off a terminal
    assert "run folder:" in proc.stdout and "workbench: [" not in proc.stdout


def test_quiet_prints_no_progress(piped, tmp_path):
    _, run_dir = piped
    proc = _run(["run", str(toy_file(tmp_path)), "--out", str(tmp_path / "out"), "--quiet"])
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert "run folder:" in proc.stdout
    rep = _run(["report", str(run_dir), "--quiet"])
    assert rep.returncode == 0 and rep.stderr == ""
    rep = _run(["report", str(run_dir)])
    assert rep.returncode == 0
    assert "workbench: [1/1] report: HTML and figures ..." in rep.stderr.splitlines()


def test_terminal_shows_a_bar_not_lines(tmp_path):
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [*WORKBENCH, "run", str(toy_file(tmp_path)), "--out", str(tmp_path / "out")],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=slave,
        env=ENV,
    )
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 300)
        if not ready:
            proc.kill()
            pytest.fail("no output on the terminal for 300 s")
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    proc.stdout.read()
    assert proc.wait(timeout=60) == 0
    err = b"".join(chunks).decode("utf-8", "replace")
    assert "\r" in err  # a bar redrawn in place
    assert re.search(r"\| \d/6 \[\d\d:\d\d\]", err), err[-500:]
    for title in ("nonlinear verification", "report: HTML and figures"):
        assert title in err
    assert "workbench: [" not in err  # no per-stage lines on a terminal


def test_the_pdf_rendering_is_a_step_of_its_own(piped):
    _, run_dir = piped
    rep = _run(["report", str(run_dir), "--format", "both"])
    assert rep.returncode == 0, rep.stderr
    lines = rep.stderr.splitlines()
    assert lines[0] == "workbench: [1/2] report: HTML and figures ..."
    assert lines[2] == "workbench: [2/2] report: PDF (laying out the pages) ..."
    assert re.fullmatch(
        r"workbench: \[2/2\] report: PDF \(laying out the pages\): ok \(\d+\.\d\d s\)", lines[3]
    )
    assert (run_dir / "report.pdf").read_bytes()[:5] == b"%PDF-"
    assert f"report: {run_dir / 'report.pdf'}" in rep.stdout


@pytest.mark.skipif(not hasattr(os, "register_at_fork"), reason="os.fork is POSIX only")
def test_a_fork_waits_for_the_bar_ticker_to_finish_its_redraw():
    # the ticker redraws holding the lock; a copy forked meanwhile would inherit the stream's
    # lock held and hang on its first write. The fork waits instead, and the copy's lock is
    # free: without the at-fork hook the copy would see it held.
    import threading
    import time

    from workbench.cli import _TICK_LOCK
    from workbench.parallel import fork_call

    holding, release_at = threading.Event(), time.perf_counter() + 0.3

    def ticker_mid_redraw():
        with _TICK_LOCK:
            holding.set()
            time.sleep(max(0.0, release_at - time.perf_counter()))

    t = threading.Thread(target=ticker_mid_redraw)
    t.start()
    holding.wait()

    def in_the_copy():
        free = _TICK_LOCK.acquire(blocking=False)
        return free, time.perf_counter() >= release_at

    call = fork_call(in_the_copy)
    t.join()
    assert call is not None
    ok, (free, after) = call.result()
    assert ok and free and after  # forked once the redraw was over, the lock free there
    assert _TICK_LOCK.acquire(blocking=False)  # and free here
    _TICK_LOCK.release()
