"""How much of the machine a step may use, and a forked map (neutral: any room may use it).

=====================  ===========================================================
``env_threads``        a thread or process count from an environment variable
                       (``auto``: one per core this process may use)
``forked_map``         ``[func(x) for x in items]`` with shares in forked child
                       processes, each share done here when its child fails
``fork_call``          ``func()`` in a forked child process, its result waited for
                       later (:class:`Forked`)
=====================  ===========================================================

The settings that read them: ``WORKBENCH_SIM_THREADS`` (verification flights),
``WORKBENCH_STAGE_THREADS`` (a certificate stage beside the flights; ``WORKBENCH_SIDE_STAGE``
says whether in a forked copy or a thread),
``WORKBENCH_REPORT_PROCESSES`` (the report's figures) and ``WORKBENCH_LMI_THREADS`` (Clarabel's
threads in an LMI certificate; default 1, not ``auto``).
"""

from __future__ import annotations

import math
import os
import pickle
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from .errors import SpecError

__all__ = ["env_threads", "forked_map", "fork_call", "Forked", "can_fork"]


def env_threads(name: str, most: int) -> int:
    """The thread (or process) count in environment variable ``name``, at most ``most``.

    Parameters
    ----------
    name : str
        The variable; ``auto`` (or unset) gives one per core this process may use,
        otherwise a whole count >= 1.
    most : int
        The largest useful count (e.g. the number of tasks); the result is at least 1.

    Returns
    -------
    int

    Raises
    ------
    SpecError
        When the value is neither ``auto`` nor a count >= 1 (naming the variable and value).

    Examples
    --------
    >>> import os
    >>> os.environ["WORKBENCH_EXAMPLE_THREADS"] = "3"
    >>> env_threads("WORKBENCH_EXAMPLE_THREADS", 8), env_threads("WORKBENCH_EXAMPLE_THREADS", 2)
    (3, 2)
    >>> del os.environ["WORKBENCH_EXAMPLE_THREADS"]
    """
    value = os.environ.get(name, "auto").strip().lower()
    if value in ("", "auto"):
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # not on Linux
            cores = os.cpu_count() or 1
        return max(1, min(cores, most))
    if not (value.isdigit() and int(value) >= 1):
        raise SpecError(name, f"expected a thread count >= 1 or 'auto', got {value!r}")
    return max(1, min(int(value), most))


def can_fork() -> bool:
    """Whether this platform can fork a copy of this process (POSIX ``os.fork``)."""
    return hasattr(os, "fork") and hasattr(os, "waitpid")


def forked_map(
    func: Callable[[Any], Any],
    items: Sequence,
    processes: int,
    *,
    patience: float = 4.0,
    grace: float = 10.0,
) -> list:
    """``[func(x) for x in items]``, every ``processes``-th item from the k-th in a forked child.

    The children are copies of this process made with :func:`os.fork`, so they need no imports
    and see every object the items refer to; each sends back its results (pickled) and ends
    with :func:`os._exit`. This process does the first share meanwhile. A child that dies,
    raises, sends something unreadable or takes longer than ``patience`` × this process's
    own share plus ``grace`` seconds is killed and its share is done here, so the result is
    always the list of ``func(x)``, in order, as one process would make it (``func`` must be
    deterministic and its results picklable).

    A forked copy has only the thread that forked it: ``func`` must not need a thread pool
    this process started (a solver's worker threads, for one, which a copy waits on for
    ever; the deadline then ends it). Drawing figures and plain numpy are safe.

    Parameters
    ----------
    func : callable
        Called on each item; an exception it raises in this process propagates.
    items : sequence
    processes : int
        The number of processes, this one included; 1 (or no ``os.fork``, or fewer than two
        items) maps here, in order.
    patience, grace : float
        How long to wait for a child after this process's share: ``patience`` times that
        share's seconds plus ``grace``.

    Returns
    -------
    list
        ``func(x)`` for every item, in order.

    Examples
    --------
    >>> forked_map(lambda x: x * x, range(7), 2)
    [0, 1, 4, 9, 16, 25, 36]
    """
    items = list(items)
    processes = max(1, min(int(processes), len(items)))
    if processes == 1 or not can_fork():
        return [func(x) for x in items]
    children = []
    for k in range(1, processes):
        child = _fork(func, items[k::processes])
        if child is None:  # could not fork: the rest is done here
            break
        children.append((k, child))
    t0 = time.perf_counter()
    out: list = [None] * len(items)
    try:
        out[0::processes] = [func(x) for x in items[0::processes]]
    except BaseException:  # this share raised (or Ctrl-C): no copy is left behind
        for _, child in children:
            _collect(child, deadline=0.0, n=0)  # out of time at once: killed and reaped
        raise
    deadline = time.perf_counter() + patience * (time.perf_counter() - t0) + grace
    done = {0}
    for k, child in children:
        share = _collect(child, deadline, len(items[k::processes]))
        if share is not None:
            out[k::processes] = share
            done.add(k)
    for k in range(1, processes):
        if k not in done:
            out[k::processes] = [func(x) for x in items[k::processes]]
    return out


class Forked:
    """A call running in a forked copy of this process (:func:`fork_call`).

    :meth:`result` waits for it and reaps the child; :meth:`cancel` kills and reaps it.
    """

    def __init__(self, child: tuple[int, int]):
        self._child: tuple[int, int] | None = child
        self._t0 = time.perf_counter()

    def result(
        self, *, patience: float = 4.0, grace: float = 10.0, stall: float | None = None
    ) -> tuple[bool, Any]:
        """``(True, func())`` once the child has sent it, else ``(False, None)``.

        False when the child died, raised, sent something unreadable (or unpicklable) or ran
        out of time (then it is killed). Out of time: with ``stall``, where the child's CPU
        time can be read (Linux ``/proc``), when it used no CPU for ``stall`` seconds (a child
        stuck on a lock it inherited; a slow one that computes is waited for); otherwise when
        it is still running ``patience`` × its time so far plus ``grace`` seconds from now.
        Either way the child is reaped; a second call gives ``(False, None)``.
        """
        if self._child is None:
            return False, None
        now = time.perf_counter()
        watch = _CpuWatch(self._child[0], stall) if stall is not None else None
        if watch is not None and watch.available:
            deadline = math.inf
        else:
            watch, deadline = None, now + patience * (now - self._t0) + grace
        share = _collect(self._child, deadline, 1, watch)
        self._child = None
        return (True, share[0]) if share is not None else (False, None)

    def cancel(self) -> None:
        """Kill and reap the child (nothing when it was already waited for)."""
        if self._child is not None:
            _collect(self._child, deadline=0.0, n=0)
            self._child = None


def fork_call(func: Callable[[], Any], *, reducers: dict | None = None) -> Forked | None:
    """``func()`` in a forked copy of this process, its result to be waited for later.

    As for :func:`forked_map`, the copy needs no imports and has only the thread that forked
    it; fork where no other thread of this process holds a lock the call needs (an import
    in progress, a solver's worker pool). The result comes back pickled, ``reducers``
    (``{type: reduce function}``, as in :mod:`copyreg`) added to the pickler's table in the
    child only.

    Returns
    -------
    Forked or None
        None when this platform cannot fork or the fork failed: the caller calls ``func``
        itself.

    Examples
    --------
    >>> import os
    >>> call = fork_call(lambda: os.getpid())
    >>> ok, pid = call.result()
    >>> ok, pid != os.getpid()
    (True, True)
    """
    if not can_fork():
        return None
    child = _fork(lambda _: func(), [None], reducers)
    return None if child is None else Forked(child)


def _dumps(obj, reducers: dict | None) -> bytes:
    """``pickle.dumps(obj)``, with ``reducers`` in the pickler's dispatch table."""
    if not reducers:
        return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    import copyreg
    import io

    buf = io.BytesIO()
    p = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    p.dispatch_table = {**copyreg.dispatch_table, **reducers}
    p.dump(obj)
    return buf.getvalue()


def _fork(func, share, reducers=None):
    """A child process doing ``[func(x) for x in share]``: (pid, read end) or None."""
    r, w = os.pipe()
    try:
        with warnings.catch_warnings():
            # Python 3.12+ warns on fork in a process with threads (BLAS pools, a progress
            # bar's monitor): the child only runs ``func`` and exits, and one that hangs on a
            # lock it inherited is killed after the deadline and its share done here
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        return None
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(r)
            data = _dumps([func(x) for x in share], reducers)
            with os.fdopen(w, "wb") as fh:
                fh.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


class _CpuWatch:
    """Whether a child process has used no CPU for ``stall`` seconds (``/proc/<pid>/stat``)."""

    def __init__(self, pid: int, stall: float):
        self.pid, self.stall = pid, float(stall)
        self.last = self._cpu()
        self.available = self.last is not None
        self.since = time.perf_counter()

    def _cpu(self):
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as fh:
                fields = fh.read().rsplit(b")", 1)[1].split()
            return int(fields[11]) + int(fields[12])  # utime + stime, clock ticks
        except (OSError, IndexError, ValueError):
            return None

    def stalled(self) -> bool:
        cpu, now = self._cpu(), time.perf_counter()
        if cpu is None or cpu != self.last:
            self.last, self.since = cpu, now
            return False
        return now - self.since >= self.stall


def _collect(child, deadline: float, n: int, watch: _CpuWatch | None = None):
    """The child's results (a list of ``n``), or None when it failed or ran out of time
    (past ``deadline``, or stalled by ``watch``)."""
    import selectors

    pid, r = child
    chunks = []
    ok = False
    try:
        with selectors.DefaultSelector() as sel:
            sel.register(r, selectors.EVENT_READ)
            while True:
                left = deadline - time.perf_counter()
                if left <= 0:
                    break  # out of time
                if not sel.select(left if watch is None else min(left, 0.5)):
                    if watch is None or watch.stalled():
                        break  # out of time, or no progress
                    continue
                data = os.read(r, 1 << 20)
                if not data:  # the child closed its end
                    ok = True
                    break
                chunks.append(data)
    finally:
        os.close(r)
    if not ok:
        _kill(pid)
    _, status = os.waitpid(pid, 0)
    if not ok or status != 0:
        return None
    try:
        share = pickle.loads(b"".join(chunks))
    except Exception:  # noqa: BLE001 - a truncated or garbled share is done again here
        return None
    return share if isinstance(share, list) and len(share) == n else None


def _kill(pid: int) -> None:
    import signal

    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
