"""Runs of engine events in one compiled call, for controllers with a compiled update.

:func:`workbench.sim.simulate` walks its events (controller, sensor, log and disturbance
samples) in Python: per event a bounds check, the sensors, ``controller.update``, clipping,
the logs and an RK4 call, each a numba kernel behind a Python call (≈ 70 µs of Python a
event at N = 100 against ≈ 40 µs of arithmetic). When the controller offers
``compiled_update`` (:mod:`workbench.controllers.kernels`), a run of events between two
points that need Python (a fault, the end of the noise or disturbance samples drawn for the
run, a vehicle leaving its bounds) is one call of a runner here, which does the same work
with the same kernels in the same order: the results are the same bits
(``tests/sim/test_fused.py`` flies both paths).

Numba caches a compiled function on disk only when the kernels it calls are module globals
(a kernel passed as an argument is compiled anew in every process), so there is one runner
per controller kernel, each a few lines around the shared event steps below.
"""

from __future__ import annotations

import bisect
import os

import numba
import numpy as np

from ..controllers.kernels import cascaded_pd_kernel, rotor_failure_kernel
from ..dynamics import step_kernel
from ._kernels import add_measurement, check_bounds, clip_compensate, clip_naive, measure

__all__ = ["RUNNERS", "CLIP_NAIVE", "CLIP_COMPENSATE", "NO_CLIP", "plan", "enabled"]

#: most events of one run (bounds the disturbance samples drawn ahead: ≤ 2 MB at N = 100)
BLOCK = 1024

#: ``act[2]``: how commands become applied inputs
NO_CLIP, CLIP_NAIVE, CLIP_COMPENSATE = 0, 1, 2


@numba.njit(cache=True, nogil=True, inline="always")
def _head(e, check, x, y, sched, sens, chk, r):
    """An event's bounds check and sensors. Returns (new divergence, next noise row)."""
    events, kc, decimate, kd, n_steps, dt = sched
    use_y, has_noise, ev_any, ev_groups, std, rows, zeros3 = sens
    alive, dead, park_x, max_tilt_cos, max_rate, lo, hi, codes = chk
    if check and check_bounds(x, alive, max_tilt_cos, max_rate, lo, hi, codes):
        return True, r
    for v in dead:
        x[v, :] = park_x
    if use_y:
        if ev_any[e]:
            groups = ev_groups[e]
            if has_noise:
                n0, r = (rows[r], r + 1) if groups[0] else (zeros3, r)
                n1, r = (rows[r], r + 1) if groups[1] else (zeros3, r)
                n2, r = (rows[r], r + 1) if groups[2] else (zeros3, r)
                n3, r = (rows[r], r + 1) if groups[3] else (zeros3, r)
                measure(x, y, n0, n1, n2, n3, std, groups)
            else:
                measure(x, y, zeros3, zeros3, zeros3, zeros3, std, groups)
        else:
            y[:, 13:] = x[:, 13:]
    else:
        y[:, :] = x
    return False, r


@numba.njit(cache=True, nogil=True, inline="always")
def _measured(y, meas, c):
    """The measurement a controller sample sees: ``y``, or a copy with the measurement
    disturbances' sample ``c`` added (the held samples stay clean). Returns (y_in, c + 1)."""
    firsts, widths, values = meas
    if firsts.shape[0] == 0:
        return y, c
    y_in = y.copy()
    for q in range(firsts.shape[0]):
        add_measurement(y_in, values[q, c, :, : widths[q]], firsts[q])
    return y_in, c + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _apply(out, u_cmd, u_pending, u_app, act, dead):
    """The controller's output ``out`` becomes the command and the applied input (delay,
    clipping, parked vehicles at hover). Returns (u_cmd, u_pending)."""
    delay, clip, u_min, u_max, nr, shift, u_hover = act
    if delay:
        u_cmd, u_pending = u_pending, u_cmd
        u_pending[:, :] = out
    else:
        u_cmd = out
    if clip == CLIP_NAIVE:
        clip_naive(u_cmd, u_app, u_min, u_max, nr, shift)
    elif clip == CLIP_COMPENSATE:
        clip_compensate(u_cmd, u_app, u_min, u_max, nr, shift)
    else:
        u_app[:, :] = u_cmd
    for v in dead:
        u_app[v, :] = u_hover[v]
    return u_cmd, u_pending


@numba.njit(cache=True, nogil=True, inline="always")
def _tail(e, x, u_app, u_cmd, sched, chk, logs, dist, d, step_args):
    """An event's logs, disturbance sample and physics steps up to the next event.
    Returns (state, next disturbance sample, done)."""
    events, kc, decimate, kd, n_steps, dt = sched
    dead = chk[1]
    x_log, u_log, ucmd_log, valid, frozen, has_ref, ref_log, r_now = logs
    i = events[e]
    if i % decimate == 0:
        j = i // decimate
        x_log[j] = x
        u_log[j] = u_app
        ucmd_log[j] = u_cmd
        if has_ref:
            ref_log[:, j] = r_now
        for v in dead:
            x_log[j, v] = frozen[v]
            valid[j, v] = False
    if i == n_steps:
        return x, d, True
    if i % kd == 0:
        fields, values, views = dist
        for f in range(fields.shape[0]):
            views[fields[f]][:, :] = values[f, d]
        d += 1
    k = events[e + 1] - i
    x = step_kernel(x, u_app, dt, k, *step_args)
    return x, d, False


@numba.njit(cache=True, nogil=True)
def run_rotor_failure(
    e0, e1, check_first, x, x_ok, y, u_cmd, u_pending, u_app, r, d, c, n_upd,
    sched, sens, chk, act, logs, dist, meas, step_args, state, const,
):  # fmt: skip
    """Events ``e0 .. e1 - 1`` with :func:`~workbench.controllers.kernels.rotor_failure_kernel`
    as the controller; the bounds check of event ``e0`` is skipped when ``check_first`` is
    False (done already). ``x_ok`` is the state of the last event whose check passed.

    Returns (event reached, state, x_ok, u_cmd, u_pending, noise rows used, disturbance
    samples used, measurement samples used, controller updates, finished): the event reached is ``e1``, or an event
    whose bounds check found a vehicle newly out of bounds (nothing else of that event done),
    or the last event when the flight ended."""
    events, kc = sched[0], sched[1]
    n_steps = sched[4]
    nu = u_app.shape[1]
    r3, zr, xk, zint, F_prev, has_prev = state
    for e in range(e0, e1):
        bad, r = _head(e, check_first or e > e0, x, y, sched, sens, chk, r)
        if bad:
            return e, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, False
        x_ok = x
        i = events[e]
        if i % kc == 0 and i < n_steps:
            y_in, c = _measured(y, meas, c)
            out = np.empty((x.shape[0], nu))
            rotor_failure_kernel(y_in, r3, zr, xk, zint, F_prev, has_prev, out, *const)
            n_upd += 1
            u_cmd, u_pending = _apply(out, u_cmd, u_pending, u_app, act, chk[1])
        x, d, done = _tail(e, x, u_app, u_cmd, sched, chk, logs, dist, d, step_args)
        if done:
            return e, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, True
    return e1, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, False


@numba.njit(cache=True, nogil=True)
def run_cascaded_pd(
    e0, e1, check_first, x, x_ok, y, u_cmd, u_pending, u_app, r, d, c, n_upd,
    sched, sens, chk, act, logs, dist, meas, step_args, state, const,
):  # fmt: skip
    """As :func:`run_rotor_failure`, with
    :func:`~workbench.controllers.kernels.cascaded_pd_kernel` as the controller."""
    events, kc = sched[0], sched[1]
    n_steps = sched[4]
    ref, nref, out = state
    for e in range(e0, e1):
        bad, r = _head(e, check_first or e > e0, x, y, sched, sens, chk, r)
        if bad:
            return e, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, False
        x_ok = x
        i = events[e]
        if i % kc == 0 and i < n_steps:
            y_in, c = _measured(y, meas, c)
            cascaded_pd_kernel(y_in, ref, nref, out, *const)
            n_upd += 1
            u_cmd, u_pending = _apply(out, u_cmd, u_pending, u_app, act, chk[1])
        x, d, done = _tail(e, x, u_app, u_cmd, sched, chk, logs, dist, d, step_args)
        if done:
            return e, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, True
    return e1, x, x_ok, u_cmd, u_pending, r, d, c, n_upd, False


#: runner of each :data:`workbench.controllers.kernels.KERNELS` name
RUNNERS = {"rotor_failure": run_rotor_failure, "cascaded_pd": run_cascaded_pd}


def enabled() -> bool:
    """Whether :func:`~workbench.sim.simulate` runs events compiled where it can:
    ``$WORKBENCH_SIM_FUSED`` (default ``1``; ``0`` walks every event in Python, the
    reference the tests and benchmarks compare with). Both give the same bits."""
    return os.environ.get("WORKBENCH_SIM_FUSED", "1").strip() != "0"


def plan(ctrl, model, n, ref_callable, dist, noise):
    """A :class:`Plan` when this flight's events can run compiled, else None: the
    controller offers ``compiled_update``, the reference is held (not a function of time),
    and the model's steps are the serial kernel."""
    if not enabled() or ref_callable:
        return None
    if not callable(getattr(ctrl, "compiled_update", None)):
        return None
    if not hasattr(model, "kernel_arguments") or model.steps_in_threads(n):
        return None
    if noise is not None and not hasattr(noise, "take_block"):
        return None
    return Plan(ctrl, n)


class Plan:
    """How one flight's runs of events are cut and what each is handed."""

    def __init__(self, ctrl, n):
        self.ctrl = ctrl
        self.n = n
        self.update = None
        self.run = None
        self.no_rows = np.zeros((0, n, 3))
        self.no_meas = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 0, n, 1)))

    def ready(self, r_now) -> bool:
        """Read the controller's compiled update (after its first update); False if it has
        none for this flight."""
        if self.update is None:
            cu = self.ctrl.compiled_update(r_now)
            if cu is None or cu.kernel not in RUNNERS:
                return False
            self.update, self.run = cu, RUNNERS[cu.kernel]
        return True

    def block(self, e, events, fault_events, rows_cum, dist, noise, kc, kd, dt, n_steps, nx):
        """(end, noise rows, disturbance samples, measurement samples) of the run from event
        ``e``: at most
        :data:`BLOCK` events, none with a fault, and no more noise rows than the stream
        hands out at once; the rows and samples are drawn here, in the order the events
        would draw them one by one. None if event ``e`` alone needs more rows than that."""
        e_end = min(len(events) - 1, e + BLOCK)
        k = bisect.bisect_right(fault_events, e)
        if k < len(fault_events):
            e_end = min(e_end, fault_events[k])
        if noise is not None:
            e_end = min(
                e_end, int(np.searchsorted(rows_cum, rows_cum[e] + noise.block, "right")) - 1
            )
            if e_end <= e:
                return None
            m = int(rows_cum[e_end] - rows_cum[e])
            rows = noise.take_block(m) if m else self.no_rows
        else:
            rows = self.no_rows
        times = [i * dt for i in events[e:e_end] if i % kd == 0 and i < n_steps]
        samples = dist.presample(times, kd * dt) if (dist.env_items and times) else []
        if samples:
            fields = np.array([i for i, _ in samples], dtype=np.int64)
            values = np.stack([v for _, v in samples])
        else:
            fields = np.zeros(0, dtype=np.int64)
            values = np.zeros((0, 0, self.n, 3))
        meas = self.no_meas
        if dist.meas_items:
            times = [i * dt for i in events[e:e_end] if i % kc == 0 and i < n_steps]
            drawn = dist.presample_measurement(times, kc * dt, nx)
            if drawn:
                widths = np.array([v.shape[2] for _, v in drawn], dtype=np.int64)
                vals = np.zeros((len(drawn), len(times), self.n, int(widths.max())))
                for q, (_, v) in enumerate(drawn):
                    vals[q, :, :, : v.shape[2]] = v
                firsts = np.array([a for a, _ in drawn], dtype=np.int64)
                meas = (firsts, widths, vals)
        return e_end, rows, (fields, values, tuple(dist.fields)), meas


def _touch_if_older(target, deps) -> bool:
    """Give ``target`` the current time as its modification time if a file of ``deps`` was
    modified after it; True if it did. numba's disk cache of a function is keyed on its own
    file's time and size, not on the files of the kernels it calls (which it compiles in):
    without this, a runner cached before a kernel was edited would keep the former kernel
    while the per-event loop calls the new one. A file that cannot be touched (a read-only
    install, whose kernels do not change either) is left alone."""
    try:
        t = os.stat(target).st_mtime
        if max(os.stat(d).st_mtime for d in deps) <= t:
            return False
        os.utime(target)
        return True
    except OSError:
        return False


def _kernel_files():
    """The source files of every kernel the runners call."""
    kernels = (rotor_failure_kernel, cascaded_pd_kernel, step_kernel, check_bounds, measure,
               add_measurement, clip_naive, clip_compensate)  # fmt: skip
    return sorted({k.py_func.__code__.co_filename for k in kernels})


# before numba reads the runners' cache index (at their first call)
_touch_if_older(__file__, _kernel_files())
