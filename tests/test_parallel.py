"""workbench.parallel: the thread-count setting and the forked map (its failures included)."""

from __future__ import annotations

import os
import time

import pytest

from workbench.errors import SpecError
from workbench.parallel import can_fork, env_threads, fork_call, forked_map

needs_fork = pytest.mark.skipif(not can_fork(), reason="os.fork is POSIX only")


def test_env_threads_reads_the_count_and_names_a_bad_value(monkeypatch):
    monkeypatch.setenv("WORKBENCH_TEST_THREADS", "3")
    assert env_threads("WORKBENCH_TEST_THREADS", 8) == 3
    assert env_threads("WORKBENCH_TEST_THREADS", 2) == 2  # at most the useful count
    monkeypatch.setenv("WORKBENCH_TEST_THREADS", "auto")
    assert env_threads("WORKBENCH_TEST_THREADS", 1000) == len(os.sched_getaffinity(0))
    monkeypatch.setenv("WORKBENCH_TEST_THREADS", "two")
    with pytest.raises(SpecError, match="WORKBENCH_TEST_THREADS.*'two'"):
        env_threads("WORKBENCH_TEST_THREADS", 2)


@needs_fork
@pytest.mark.parametrize("processes", [1, 2, 3, 7])
def test_forked_map_is_the_plain_map_and_the_shares_run_elsewhere(processes):
    parent = os.getpid()
    out = forked_map(lambda x: (x * x, os.getpid()), range(10), processes)
    assert [v for v, _ in out] == [x * x for x in range(10)]
    pids = {pid for _, pid in out}
    # every processes-th item from the k-th ran in child k, the first share here
    assert (pids == {parent}) == (processes == 1)
    assert len(pids) == min(processes, 10)
    assert all(pid == parent for _, pid in out[0::processes])


@needs_fork
def test_a_child_that_dies_has_its_share_done_here():
    parent = os.getpid()

    def func(x):
        if os.getpid() != parent:
            os._exit(3)  # the child dies without a word
        return x + 1

    assert forked_map(func, range(6), 2) == [1, 2, 3, 4, 5, 6]


@needs_fork
def test_a_child_that_raises_has_its_share_done_here_and_raises_here_too():
    parent = os.getpid()

    def func(x):
        if os.getpid() != parent and x == 3:
            raise RuntimeError("only in the child")
        return -x

    assert forked_map(func, range(6), 2) == [0, -1, -2, -3, -4, -5]

    def always(x):
        if x == 3:
            raise ValueError("bad item 3")
        return x

    with pytest.raises(ValueError, match="bad item 3"):  # item 3 is the child's: redone here
        forked_map(always, range(6), 2)


@needs_fork
def test_a_child_that_hangs_is_killed_after_the_deadline_and_its_share_done_here():
    parent = os.getpid()

    def func(x):
        if os.getpid() != parent:
            time.sleep(60)  # a child stuck on a lock it inherited
        return 2 * x

    t0 = time.perf_counter()
    out = forked_map(func, range(4), 2, patience=1.0, grace=0.5)
    assert out == [0, 2, 4, 6]
    assert time.perf_counter() - t0 < 30  # killed at the deadline, not waited for


@needs_fork
def test_large_results_come_through_the_pipe_whole():
    blob = "x" * 3_000_000  # far more than a pipe holds: the child writes while we read
    out = forked_map(lambda k: f"{k}:{blob}", range(4), 2)
    assert out == [f"{k}:{blob}" for k in range(4)]


@needs_fork
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="lists child processes through /proc")
def test_when_this_share_raises_no_copy_is_left_running():
    parent = os.getpid()

    def func(x):
        if os.getpid() == parent and x == 0:
            raise KeyError("here")
        time.sleep(30 if os.getpid() != parent else 0)  # the copies would run on
        return x

    before = set(_children())
    with pytest.raises(KeyError):
        forked_map(func, range(4), 2)
    pids = set(_children()) - before
    assert not pids  # killed and reaped, not zombies


@needs_fork
def test_fork_call_gives_the_result_or_says_it_failed():
    parent = os.getpid()
    call = fork_call(lambda: ("done", os.getpid()))
    ok, (word, pid) = call.result()
    assert ok and word == "done" and pid != parent
    assert call.result() == (False, None)  # waited for once

    def raises():
        raise RuntimeError("in the copy")

    assert fork_call(raises).result() == (False, None)
    assert fork_call(lambda: os._exit(5)).result() == (False, None)
    assert fork_call(lambda: lambda: 0).result() == (False, None)  # a lambda does not pickle


@needs_fork
def test_fork_call_pickles_with_the_reducers_in_the_copy_only():
    class Box:
        def __init__(self, v):
            self.v = v
            self.f = lambda: v  # what makes it unpicklable as it is

    def reduce_box(b):
        return _unbox, (b.v,)

    assert fork_call(lambda: Box(3)).result() == (False, None)
    ok, value = fork_call(lambda: Box(3), reducers={Box: reduce_box}).result()
    assert ok and value == ("box", 3)


def _unbox(v):
    return ("box", v)


@needs_fork
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="lists child processes through /proc")
def test_fork_call_that_hangs_is_killed_at_its_deadline_and_cancel_reaps():
    before = set(_children())
    call = fork_call(lambda: time.sleep(60))
    t0 = time.perf_counter()
    assert call.result(patience=0.0, grace=0.5) == (False, None)
    assert time.perf_counter() - t0 < 10
    other = fork_call(lambda: time.sleep(60))
    other.cancel()
    assert not set(_children()) - before  # both killed and reaped


@needs_fork
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the child's CPU time in /proc")
def test_with_stall_a_copy_that_computes_is_waited_for_and_one_stuck_is_killed():
    def busy():
        t_end = time.perf_counter() + 2.0
        k = 0
        while time.perf_counter() < t_end:
            k += 1
        return "done"

    # without `stall` a deadline of 0.5 s would end it; with it, it computes: waited for
    t0 = time.perf_counter()
    assert fork_call(busy).result(patience=0.0, grace=0.5, stall=1.0) == (True, "done")
    assert time.perf_counter() - t0 >= 1.5
    t0 = time.perf_counter()
    stuck = fork_call(lambda: time.sleep(60))  # no CPU: as a copy waiting on a lock
    assert stuck.result(patience=100.0, grace=100.0, stall=1.0) == (False, None)
    assert time.perf_counter() - t0 < 10


def _children() -> list[int]:
    """This process's child processes (Linux /proc), zombies included."""
    me = str(os.getpid())
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me:
                out.append(int(d))
    return out
