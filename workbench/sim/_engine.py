"""The multirate simulation engine: ``simulate(...) -> SimResult``."""

from __future__ import annotations

import math
import numbers
import sys
import threading

import numpy as np

from ..errors import ModelError, SpecError
from ..protocols import Controller
from . import _fused, _plant
from ._fidelity import Bounds, Fidelity, Sensors, _period_steps
from ._kernels import check_bounds, clip_compensate, clip_naive, measure
from ._noise import NoiseStream, keys_from_seeds
from ._plant import child_seed
from ._result import Outcome, SimResult, _Handover

__all__ = ["simulate", "vehicle_seed", "release_history_buffers", "MAX_LOG_BYTES"]

#: Largest size of the logged histories (x, u, u_cmd) of one call, bytes.
MAX_LOG_BYTES = 4e9

#: History buffers kept for reuse, per thread: at most this many of one size …
_POOL_PER_SIZE = 2
#: … and this many bytes in all (a larger buffer is not kept)
_POOL_BYTES = 1 << 30
#: per thread, ``.entries``: the kept buffers, least recently used first
_POOL = threading.local()


def _pool_entries():
    try:
        return _POOL.entries
    except AttributeError:
        _POOL.entries = []
        return _POOL.entries


def _refs_at(entries, k):
    """``sys.getrefcount`` of ``entries[k]``, counted the same way for every entry."""
    return sys.getrefcount(entries[k])


#: the count :func:`_refs_at` sees for an array only its list holds (no result, no view)
_FREE_REFS = _refs_at([np.empty(0)], 0)


def _history_buffer(size):
    """A 1-d float64 array of ``size`` values for the histories of one call.

    The first write into freshly mapped pages is several times slower than into pages
    already touched, so the buffer of an earlier call of this thread is handed back when
    nothing references it any more but this thread's pool: the result built on it, and
    every view of its histories (``r.x``, ``r.x[0]``, ``r.u.T`` …), hold the buffer
    itself (numpy views keep their base), so a buffer any of them still reaches is never
    handed out again. Otherwise a new buffer is allocated and kept: at most
    ``_POOL_PER_SIZE`` of one size and ``_POOL_BYTES`` in all per thread, the least
    recently used dropped first (a dropped buffer still held by a result lives on with it).
    The contents are whatever an earlier call left: the caller writes every value it
    hands over.
    """
    entries = _pool_entries()
    for k in range(len(entries) - 1, -1, -1):
        if entries[k].size == size and _refs_at(entries, k) <= _FREE_REFS:
            buf = entries.pop(k)
            entries.append(buf)
            return buf
    buf = np.empty(size)
    if buf.nbytes > _POOL_BYTES:
        return buf
    entries.append(buf)
    same = [k for k, b in enumerate(entries) if b.size == size]
    for k in reversed(same[: max(0, len(same) - _POOL_PER_SIZE)]):
        del entries[k]
    while sum(b.nbytes for b in entries) > _POOL_BYTES:
        del entries[0]
    return buf


def release_history_buffers():
    """Drop the history buffers this thread keeps for reuse between :func:`simulate`
    calls (results still held keep their own arrays). The next call allocates anew.

    Examples
    --------
    A result flown before the release keeps its histories, whatever flies after it:

    >>> from workbench.controllers.pd import CascadedPD
    >>> from workbench.dynamics import Model
    >>> from workbench.vehicles import load
    >>> cf = load("crazyflie21")
    >>> x0 = Model(cf).hover_state(1)
    >>> r = simulate(cf, CascadedPD(cf), x0, 0.1, decimate=10)
    >>> kept = r.x.copy()
    >>> release_history_buffers()
    >>> _ = simulate(cf, CascadedPD(cf), x0, 0.1, decimate=10, ref=[0.5, 0.0, 0.0])
    >>> r.x.shape, bool((r.x == kept).all())
    ((1, 11, 17), True)
    """
    _pool_entries().clear()


def _positive(value, name):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(name, f"expected a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise SpecError(name, f"expected a positive finite number, got {value!r}")
    return v


#: placeholders for the compiled runs' reference and its log when the flight has none
_NO_REF = np.zeros((1, 1))
_NO_REF_LOG = np.zeros((1, 1, 1))

#: draw the sensor noise from one numpy Generator per vehicle into an (N, 1024, 3) buffer
#: (the former implementation, kept as the benchmarks' baseline) instead of the
#: counter-based :class:`~workbench.sim._noise.NoiseStream`
_LEGACY_NOISE = False


class _NoiseBuffer:
    """Per-vehicle standard normals drawn in blocks: row k of vehicle i is the
    same whatever N is (one generator per vehicle). Its memory grows as N × 1024 × 3."""

    def __init__(self, rngs, width, block):
        self.rngs = rngs
        self.width = width
        self.block = block
        # vehicle-major, so each generator fills its own contiguous block in place
        self.buf = np.empty((len(rngs), block, width))
        self.k = block

    def take(self, m):
        """The next ``m`` rows (views; a refill in between would overwrite the earlier
        ones, as the former engine's successive calls did)."""
        return [self.next() for _ in range(m)]

    def next(self):
        """The next (N, width) row (a view, valid until the next refill)."""
        if self.k == self.block:
            for i, rng in enumerate(self.rngs):
                rng.standard_normal(out=self.buf[i])
            self.k = 0
        row = self.buf[:, self.k, :]
        self.k += 1
        return row


def _initial_state(x0, nx):
    x = np.array(x0, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != nx or x.shape[0] < 1:
        raise SpecError("x0", f"expected shape (nx,) or (N, nx) with nx = {nx}, got {np.shape(x0)}")
    if not np.all(np.isfinite(x)):
        raise SpecError("x0", "initial state has non-finite entries")
    q = x[:, 6:10]
    nq = np.linalg.norm(q, axis=1)
    if np.any(np.abs(nq - 1.0) > 1e-6):
        raise SpecError(
            "x0",
            f"the quaternion x0[..., 6:10] must have unit norm, got norms {nq[np.abs(nq - 1) > 1e-6][:3]}",
        )
    x[:, 6:10] /= nq[:, None]
    return np.ascontiguousarray(x)


def _ref_source(ref, n):
    """A function t -> (n, nref) array or None."""
    if ref is None:
        return lambda t: None, False
    if callable(ref):

        def f(t, _ref=ref):
            r = np.asarray(_ref(t), dtype=float)
            return np.broadcast_to(r, (n, r.shape[-1])) if r.ndim == 1 else r

        return f, True
    r = np.array(ref, dtype=float)
    if r.ndim == 1:
        r = np.repeat(r[None, :], n, axis=0)
    if r.ndim != 2 or r.shape[0] != n:
        raise SpecError(
            "ref",
            f"expected shape (nref,), (N, nref) with N = {n}, or a callable; got {np.shape(ref)}",
        )
    r.setflags(write=False)
    return (lambda t, _r=r: _r), False


def simulate(
    vehicle_or_model,
    controller: Controller,
    x0,
    duration,
    *,
    dt=1e-3,
    fidelity="ideal",
    ref=None,
    disturbances=(),
    faults=(),
    sensors=None,
    seed=0,
    decimate=1,
    bounds=None,
    disturbance_hz=None,
) -> SimResult:
    """Simulate N vehicles in closed loop with a multirate controller.

    Fixed-step RK4 physics at ``1/dt``. Between two *events* (a controller
    sample, a sensor sample, a log sample, a fault) all physics steps are
    advanced in one kernel call with the input held (zero-order hold).

    Parameters
    ----------
    vehicle_or_model : Vehicle or workbench.dynamics.Model
        The plant. A Vehicle is turned into a ``Model``; at
        ``asymmetric_geometry=True`` a vehicle with ``sil_rotors`` is simulated
        with those rotors (the controller keeps its own copy of the nominal one).
    controller : workbench.protocols.Controller
        ``rate_hz``, ``reset(n)``, ``update(t, y, ref) -> u`` with y (N, nx),
        u (N, nu); optionally ``at_rate(hz)``.
    x0 : (nx,) or (N, nx) array
        Initial states (layout of docs/interfaces.md); a single state means N = 1.
    duration : float
        Simulated time, s (a whole number of physics steps).
    dt : float, default 1e-3
        Physics step, s.
    fidelity : {"ideal", "realistic"} or Fidelity
        See :class:`Fidelity`.
    ref : None, (nref,) or (N, nref) array, or callable t -> array
        Reference handed to ``controller.update`` at each controller sample.
    disturbances : sequence
        Disturbance objects with ``reset(n, rng)``, ``sample(t, dt)`` and a
        ``target`` (``workbench.dynamics.disturbances``). The rng is a batch
        generator whose row i comes from vehicle i's stream. Each is sampled
        at ``disturbance_hz`` and held; ``"measurement"`` targets are added to
        y[:, first:first + dim] at each controller sample (``first`` 0 unless the
        disturbance has one, as ``SensorNoise(first=10)`` on the body rates).
    faults : sequence or FaultSchedule
        Timed fault events with ``t`` and ``apply(env)``
        (``workbench.dynamics.faults``), applied at the first physics step at
        or after their time (an event of their own).
    sensors : Sensors, optional
        Sensor rates and noise used at ``sensor_rates`` / ``sensor_noise``
        fidelity (default :class:`Sensors()`).
    seed : int, numpy.random.SeedSequence, or sequence of N SeedSequences
        Root seed; vehicle i uses child i of the root (the child
        ``SeedSequence(seed).spawn(N)[i]`` would give), so vehicle i sees the same
        noise whatever N is; :func:`vehicle_seed` gives it for a rerun alone.
    decimate : int, default 1
        Log every ``decimate`` physics steps.
    bounds : Bounds, optional
        Divergence bounds (default :class:`Bounds()`); checked at every event.
    disturbance_hz : float, optional
        Rate at which the Env disturbances are sampled and held (ZOH). Default:
        the controller's nominal ``rate_hz`` (the physics rate if that does not
        divide it), at both fidelities, so that ideal and realistic runs with
        the same seed see the same disturbance realisation, and the logging
        rate changes nothing.

    Returns
    -------
    SimResult

    Examples
    --------
    The cascaded PD holds the Crazyflie at its hover speed, 1788.6 rad/s
    (docs/studies/crazyflie_wind_and_rotor_failure.md, vehicle data):

    >>> from workbench.controllers.pd import CascadedPD
    >>> from workbench.dynamics import Model
    >>> from workbench.vehicles import load
    >>> cf = load("crazyflie21")
    >>> r = simulate(cf, CascadedPD(cf), Model(cf).hover_state(1), 1.0, decimate=100)
    >>> r.outcome[0].value, round(float(r.u[0, -1, 0]), 1), r.x.shape
    ('ok', 1788.6, (1, 11, 17))

    Notes
    -----
    Divergence is detected at event times (at least every controller
    sample): the vehicle is stopped, its outcome, reason and time are
    recorded, and the rest of its logged history repeats its last valid state
    with ``valid`` False. The other vehicles go on.

    The histories ``x``, ``u`` and ``u_cmd`` are views of one buffer per call. A later call
    in the same thread with histories of the same size reuses that buffer once nothing
    references the earlier result or any view of its histories (filling fresh pages is
    several times slower than rewriting touched ones): each thread keeps at most two such
    buffers per size and 1 GiB in all, least recently used dropped first;
    :func:`workbench.sim.release_history_buffers` drops this thread's at once.
    """
    fid = Fidelity.resolve(fidelity)
    disturbances = tuple(disturbances)
    dt = _positive(dt, "dt")
    duration = _positive(duration, "duration")
    n_steps = int(round(duration / dt))
    if abs(n_steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise SpecError(
            "duration", f"{duration:g} s is not a whole number of physics steps dt = {dt:g} s"
        )
    if not isinstance(decimate, numbers.Integral) or decimate < 1:
        raise SpecError("decimate", f"expected an integer >= 1, got {decimate!r}")
    decimate = int(decimate)
    if bounds is None:
        bounds = Bounds()
    elif not isinstance(bounds, Bounds):
        raise SpecError("bounds", f"expected a Bounds(...) or None, got {bounds!r}")
    if sensors is None:
        sensors = Sensors()
    elif not isinstance(sensors, Sensors):
        raise SpecError("sensors", f"expected a Sensors(...) or None, got {sensors!r}")
    for name in ("rate_hz", "reset", "update"):
        if not hasattr(controller, name):
            raise SpecError(
                "controller", f"{type(controller).__name__} has no {name!r} (controller protocol)"
            )

    model, vehicle = _plant.build_model(vehicle_or_model, fid)
    nx, nu, nr = model.nx, model.nu, model.n_rotors
    x = _initial_state(x0, nx)
    n = x.shape[0]

    # -- controller schedule
    ctrl = controller
    if fid.controller_rates:
        kc = _period_steps(ctrl.rate_hz, dt, "controller.rate_hz")
    else:
        if hasattr(ctrl, "at_rate"):
            ctrl = ctrl.at_rate(1.0 / dt)
        kc = 1
    ctrl.reset(n)

    # -- sensors
    use_y = fid.sensor_noise or fid.sensor_rates
    sensor_rates = (sensors.position_hz, sensors.velocity_hz, sensors.attitude_hz, sensors.rate_hz)
    if fid.sensor_rates:
        ks = tuple(
            _period_steps(r, dt, f"sensors.{nm}_hz")
            for r, nm in zip(sensor_rates, ("position", "velocity", "attitude", "rate"))
        )
    else:
        ks = (1, 1, 1, 1)
    std = np.array(
        [sensors.position_std, sensors.velocity_std, sensors.attitude_std, sensors.rate_std]
        if fid.sensor_noise
        else [0.0] * 4
    )

    # -- seeds: child i of the root belongs to vehicle i
    root, per_vehicle = _vehicle_seeds(seed, n)
    # per vehicle: child 0 feeds the sensors, child 1 + j disturbance j
    dist_seeds = [[child_seed(s, 1 + j) for s in per_vehicle] for j in range(len(disturbances))]
    noise = None
    if fid.sensor_noise:
        sensor_seeds = [child_seed(s, 0) for s in per_vehicle]
        if _LEGACY_NOISE:
            noise = _NoiseBuffer([np.random.default_rng(s) for s in sensor_seeds], 3, 1024)
        else:
            noise = NoiseStream(keys_from_seeds(sensor_seeds), 3)
    zeros3 = np.zeros((n, 3))

    # -- disturbance grid (independent of the fidelity and of the logging)
    if disturbance_hz is not None:
        kd = _period_steps(disturbance_hz, dt, "disturbance_hz")
    else:
        try:
            kd = _period_steps(controller.rate_hz, dt, "controller.rate_hz")
        except SpecError:
            kd = 1

    # -- plant environment, disturbances, faults
    env = _plant.make_env(model, n, fid)
    dist = _plant.Disturbances(disturbances, n, dist_seeds, env)
    fault_list = _plant.schedule_faults(faults, dt, n_steps)

    # -- events
    ctrl_steps = np.arange(0, n_steps, kc)
    marks = [ctrl_steps, np.arange(0, n_steps + 1, decimate), [n_steps]]
    # a sensor sample matters only if a controller sample reads it before the
    # next one overwrites it: sample group g at the latest multiple of ks[g]
    # at or before each controller sample
    need = np.zeros((4, n_steps + 1), dtype=bool)
    if use_y:
        for g in range(4):
            need[g, (ctrl_steps // ks[g]) * ks[g]] = True
            marks.append(np.nonzero(need[g])[0])
    marks += [[k] for k, _ in fault_list]
    if dist.env_items:
        marks.append(np.arange(0, n_steps, kd))
    events = np.unique(np.concatenate([np.asarray(m, dtype=np.int64) for m in marks]))
    events = events[events <= n_steps]
    ev_groups = np.ascontiguousarray(
        need[:, events].T
    )  # (E, 4) sensor groups sampled at each event
    ev_any = ev_groups.any(axis=1).tolist()
    events = events.tolist()
    events.append(n_steps + 1)

    # -- limits and clipping
    u_min, u_max = _plant.input_limits(model)
    if fid.reversible_rotors:  # rotors that can pull: speeds in [-omega_max, omega_max]
        u_min[:nr] = -u_max[:nr]
    clip = clip_compensate if fid.clipping == "compensate" else clip_naive
    shift = (
        _plant.shift_direction(model, vehicle, nr) if fid.clipping == "compensate" else np.ones(nr)
    )

    # -- logs
    n_log = n_steps // decimate + 1
    log_bytes = 8 * n * n_log * (nx + 2 * nu)
    if log_bytes > MAX_LOG_BYTES:
        raise SpecError(
            "decimate",
            f"the histories of {n} vehicles x {n_log} samples would take {log_bytes / 1e9:.1f} GB "
            f"(limit {MAX_LOG_BYTES / 1e9:.0f} GB); use decimate >= "
            f"{math.ceil(decimate * log_bytes / MAX_LOG_BYTES)}",
        )
    t_log = np.arange(n_log) * (decimate * dt)
    # time-major: each log sample writes one contiguous (N, nx) block (a vehicle-major
    # buffer strides n_log * nx values between vehicles: several times slower to fill);
    # the result sees them as (N, T, nx) views, without a copy
    # one buffer per call (reused between calls, see _history_buffer), each history at a
    # 64-byte offset; every sample of every row is written below before it is handed over
    sizes = (n_log * n * nx, n_log * n * nu, n_log * n * nu)
    starts = np.cumsum((0,) + tuple(-(-s // 8) * 8 for s in sizes)).tolist()
    hist = _history_buffer(starts[-1])
    x_log, u_log, ucmd_log = (
        hist[a : a + s].reshape(n_log, n, w) for a, s, w in zip(starts, sizes, (nx, nu, nu))
    )
    del hist
    valid = np.ones((n_log, n), dtype=bool)
    ref_fn, ref_callable = _ref_source(ref, n)
    ref_log = None

    # -- divergence bookkeeping
    alive = np.ones(n, dtype=np.bool_)
    codes = np.zeros(n, dtype=np.int8)
    outcome = [Outcome.OK] * n
    reason = [""] * n
    t_end = np.full(n, n_steps * dt)
    frozen = np.zeros_like(x)
    x_last_ok = x
    dead_idx = np.zeros(0, dtype=np.int64)
    max_tilt_cos = math.cos(bounds.max_tilt)
    max_rate = float(bounds.max_rate)
    box_lo = np.array(bounds.box_lo, dtype=float)
    box_hi = np.array(bounds.box_hi, dtype=float)
    park_x = model.hover_state(1)[0]
    u_hover = np.ascontiguousarray(model.hover_input(n), dtype=float)
    u_pending = u_hover.copy()
    u_cmd = u_hover.copy()
    u_app = np.empty_like(u_hover)
    y = x.copy()
    r_now = None
    first_update = True
    n_updates = 0

    # the checked step: x and u_app are C-contiguous (N, nx), (N, nu) float arrays, env is
    # the model's own, dt and the step counts were validated above
    advance = model.advance if hasattr(model, "advance") else _checked_step(model)

    def diverged(t):
        """The bookkeeping of vehicles the last bounds check (``codes``) found out of bounds."""
        nonlocal dead_idx
        for v in np.nonzero(codes)[0].tolist():
            code = int(codes[v])
            outcome[v] = Outcome.LEFT_BOX if code == 4 else Outcome.DIVERGED
            reason[v] = _reason(code, x[v], bounds)
            t_end[v] = t
            frozen[v] = x_last_ok[v]
            alive[v] = False
        dead_idx = np.nonzero(~alive)[0]

    # runs of events in one compiled call (workbench.sim._fused) once the controller's first
    # update is done, when it offers a compiled update and nothing per event needs Python
    fused = _fused.plan(ctrl, model, n, ref_callable, dist, noise)
    if fused is not None:
        events_arr = np.asarray(events, dtype=np.int64)
        ev_any_arr = np.asarray(ev_any, dtype=np.bool_)
        fault_steps = {k for k, _ in fault_list}
        fault_events = [j for j, i in enumerate(events) if i in fault_steps]
        rows_cum = np.concatenate(([0], np.cumsum(ev_groups.sum(axis=1) * ev_any_arr)))
        if not fid.saturation:
            clip_mode = _fused.NO_CLIP
        else:
            clip_mode = (
                _fused.CLIP_COMPENSATE if fid.clipping == "compensate" else _fused.CLIP_NAIVE
            )
    e_last = len(events) - 1
    e = compiled_events = 0
    while e < e_last:
        if fused is not None and n_updates and e not in fault_events and fused.ready(r_now):
            block = fused.block(
                e, events, fault_events, rows_cum, dist, noise, kc, kd, dt, n_steps, nx
            )
            if block is None:
                fused = None
                continue
            e_end, rows, dvals, meas = block
            r_held = _NO_REF if r_now is None else np.array(r_now, dtype=float)
            r = d = c = 0
            check = True
            while True:
                args = (
                    (events_arr, kc, decimate, kd, n_steps, dt),
                    (use_y, noise is not None, ev_any_arr, ev_groups, std, rows, zeros3),
                    (alive, dead_idx, park_x, max_tilt_cos, max_rate, box_lo, box_hi, codes),
                    (fid.controller_delay, clip_mode, u_min, u_max, nr, shift, u_hover),
                    (x_log, u_log, ucmd_log, valid, frozen, r_now is not None,
                     _NO_REF_LOG if ref_log is None else ref_log, r_held),
                    dvals,
                    meas,
                    model.kernel_arguments(env),
                    fused.update.state,
                    fused.update.const,
                )  # fmt: skip
                e0 = e
                e, x, x_last_ok, u_cmd, u_pending, r, d, c, n_updates, done = fused.run(
                    e, e_end, check, x, x_last_ok, y, u_cmd, u_pending, u_app, r, d, c,
                    n_updates, *args,
                )  # fmt: skip
                compiled_events += e - e0 + done
                if done or e == e_end:
                    break
                # a vehicle left its bounds at event e: its bookkeeping, then on from there
                # (the check is done; the rest of the event runs compiled)
                diverged(events[e] * dt)
                check = False
            if done:
                break
            continue
        i = events[e]
        t = i * dt
        while fault_list and fault_list[0][0] == i:
            _plant.apply_fault(fault_list.pop(0)[1], env, t)

        # divergence check on the state at t
        if check_bounds(x, alive, max_tilt_cos, max_rate, box_lo, box_hi, codes):
            diverged(t)
        if dead_idx.size:
            x[dead_idx] = park_x
        # nothing writes into x before Model.advance returns the next state as a new array, so
        # the state of this check can be kept without a copy
        x_last_ok = x

        # sensors
        if use_y:
            if ev_any[e]:
                groups = ev_groups[e]
                if noise is None:
                    measure(x, y, zeros3, zeros3, zeros3, zeros3, std, groups)
                else:
                    # one (N, 3) row of each vehicle's stream per sampled group, in group order
                    drawn = iter(noise.take(int(groups.sum())))
                    nz = [next(drawn) if groups[g] else zeros3 for g in range(4)]
                    measure(x, y, nz[0], nz[1], nz[2], nz[3], std, groups)
            else:
                y[:, 13:] = x[:, 13:]
        else:
            np.copyto(y, x)

        # controller
        if i % kc == 0 and i < n_steps:
            r_now = ref_fn(t)
            y_in = y
            if dist.meas_items:
                y_in = y.copy()  # the held samples stay clean
                dist.measurement(t, kc * dt, y_in)
            out = ctrl.update(t, y_in, r_now)
            n_updates += 1
            if first_update:
                out = np.asarray(out, dtype=float)
                if out.shape != (n, nu):
                    raise ModelError(
                        f"controller.update returned shape {out.shape}; expected (N, nu) = {(n, nu)}"
                    )
                first_update = False
            if fid.controller_delay:
                # swap the two held buffers: the previous sample is applied, this one waits
                u_cmd, u_pending = u_pending, u_cmd
                np.copyto(u_pending, out)
            else:
                u_cmd = out
            if fid.saturation:
                clip(np.ascontiguousarray(u_cmd, dtype=float), u_app, u_min, u_max, nr, shift)
            else:
                np.copyto(u_app, u_cmd)
            if dead_idx.size:
                u_app[dead_idx] = u_hover[dead_idx]
        elif ref_callable and i % decimate == 0:
            r_now = ref_fn(t)

        # log
        if i % decimate == 0:
            j = i // decimate
            x_log[j] = x
            u_log[j] = u_app
            ucmd_log[j] = u_cmd
            if r_now is not None:
                if ref_log is None:
                    ref_log = np.zeros((n, n_log, np.shape(r_now)[-1]))
                ref_log[:, j] = r_now
            if dead_idx.size:
                x_log[j, dead_idx] = frozen[dead_idx]
                valid[j, dead_idx] = False

        if i == n_steps:
            break
        k = events[e + 1] - i
        if i % kd == 0:
            dist.apply(t, kd * dt)
        x = advance(x, u_app, dt, env, k)
        e += 1

    info = {
        "vehicle": getattr(vehicle, "name", type(model).__name__),
        "geometry": getattr(model, "geometry", None),
        "controller": type(controller).__name__,
        "controller_rate_hz": 1.0 / (kc * dt),
        "controller_updates": n_updates,
        "physics_rate_hz": 1.0 / dt,
        "physics_steps": n_steps,
        "events": len(events) - 1,
        "compiled_events": compiled_events,
        "seed": None
        if root is None
        else (int(root.entropy) if isinstance(root.entropy, int) else repr(root.entropy)),
        "sensors": sensors.to_dict() if use_y else None,
        "bounds": bounds.to_dict(),
        "disturbances": [type(d).__name__ for d in disturbances],
        "disturbance_hz": 1.0 / (kd * dt),
        "faults": [repr(f) for f in getattr(faults, "events", faults)],
    }
    return SimResult(
        t=t_log,
        x=_Handover(x_log.transpose(1, 0, 2)),
        u=_Handover(u_log.transpose(1, 0, 2)),
        u_cmd=_Handover(ucmd_log.transpose(1, 0, 2)),
        valid=_Handover(valid.T),
        outcome=outcome,
        reason=reason,
        t_end=t_end,
        ref=ref_log,
        u_min=u_min,
        u_max=u_max,
        dt=dt,
        decimate=decimate,
        fidelity=fid.to_dict(),
        info=info,
    )


def _checked_step(model):
    return lambda x, u, dt, env, k: model.step(x, u, dt, env, nsteps=k)


def _vehicle_seeds(seed, n):
    """(root, [SeedSequence per vehicle]). Vehicle i gets child i of the root,
    built from the spawn key (so a user's SeedSequence is not consumed); a
    sequence of N SeedSequences is used as given."""
    if isinstance(seed, (list, tuple)):
        if len(seed) != n or not all(isinstance(s, np.random.SeedSequence) for s in seed):
            raise SpecError(
                "seed", f"expected an int, a SeedSequence or {n} SeedSequences, got {seed!r}"
            )
        return None, list(seed)
    if isinstance(seed, np.random.SeedSequence):
        root = seed
    elif isinstance(seed, numbers.Integral) and seed >= 0:
        root = np.random.SeedSequence(int(seed))
    else:
        raise SpecError(
            "seed", f"expected a non-negative int, a SeedSequence or a list of them, got {seed!r}"
        )
    return root, [child_seed(root, i) for i in range(n)]


def vehicle_seed(seed, i):
    """The SeedSequence vehicle ``i`` of a batch run with ``seed`` uses; pass
    ``seed=[vehicle_seed(seed, i)]`` to rerun that vehicle alone.

    Parameters
    ----------
    seed : int or SeedSequence
        The batch run's seed (an int ≥ 0, or the root SeedSequence, not consumed).
    i : int
        The vehicle's index in the batch, from 0.

    Returns
    -------
    numpy.random.SeedSequence
        Child ``i`` of the root: its entropy and pool size, spawn key extended by ``i``.

    Examples
    --------
    >>> import numpy as np
    >>> a = vehicle_seed(11, 517)
    >>> a.spawn_key == np.random.SeedSequence(11).spawn(518)[517].spawn_key
    True
    """
    root, _ = _vehicle_seeds(seed, 0)
    return child_seed(root, int(i))


def _reason(code, xv, bounds):
    if code == 1:
        return "non-finite state"
    if code == 2:
        q = xv[6:10]
        c = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) / float(q @ q)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, c))))
        return f"attitude exceeded {math.degrees(bounds.max_tilt):.0f}° (tilt {tilt:.1f}°)"
    if code == 3:
        w = float(np.linalg.norm(xv[10:13]))
        return f"body rate exceeded {bounds.max_rate:g} rad/s (|ω| = {w:.1f} rad/s)"
    p = xv[0:3]
    return (
        f"position left the box [{', '.join(f'{v:g}' for v in bounds.box_lo)}] – "
        f"[{', '.join(f'{v:g}' for v in bounds.box_hi)}] m (at [{', '.join(f'{v:.2f}' for v in p)}] m)"
    )
