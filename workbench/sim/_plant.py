"""The engine's side of the plant: model construction, environment,
disturbances and faults (the boundary with ``workbench.dynamics``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ModelError, SpecError
from ._kernels import add_measurement

__all__ = [
    "build_model",
    "make_env",
    "Disturbances",
    "schedule_faults",
    "apply_fault",
    "input_limits",
    "shift_direction",
]


def _is_model(obj) -> bool:
    return all(
        hasattr(obj, a) for a in ("nx", "nu", "n_rotors", "step", "hover_state", "hover_input")
    )


def build_model(vehicle_or_model, fid):
    """(plant model, nominal vehicle). The plant is ``Model(vehicle, geometry)``
    with geometry ``"sil"`` at ``asymmetric_geometry=True`` (``vehicle.sil_rotors``
    when the vehicle has them) and ``"nominal"`` otherwise. Any other object
    with the model protocol is used as it is."""
    from ..dynamics import Model

    geometry = "sil" if fid.asymmetric_geometry else "nominal"
    if isinstance(vehicle_or_model, Model):
        vehicle = vehicle_or_model.vehicle
        if vehicle_or_model.geometry == geometry:
            return vehicle_or_model, vehicle
        return Model(vehicle, geometry=geometry), vehicle
    if _is_model(vehicle_or_model):
        return vehicle_or_model, getattr(vehicle_or_model, "vehicle", None)
    if not hasattr(vehicle_or_model, "rotors"):
        raise SpecError(
            "vehicle_or_model",
            f"expected a workbench Vehicle or a dynamics Model, got {type(vehicle_or_model).__name__}",
        )
    return Model(vehicle_or_model, geometry=geometry), vehicle_or_model


def make_env(model, n, fid):
    """A per-vehicle environment for n vehicles with the fidelity's actuator flags
    (``Env.saturate`` covers the speed limits and the motor rate limit)."""
    if fid.reversible_rotors:
        return model.env(
            n, instant_motors=not fid.motor_lag, saturate=fid.saturation, reversible=True
        )
    return model.env(n, instant_motors=not fid.motor_lag, saturate=fid.saturation)


def child_seed(ss, *keys):
    """The descendant of a SeedSequence at ``keys`` below it, made from its spawn key.

    ``child_seed(ss, k)`` is the child ``ss.spawn`` would give as its k-th, without
    counting it against ``ss`` (``ss.spawn`` would), so the same call always gives the same
    stream; ``child_seed(ss, k, j)`` is that child's j-th.

    Parameters
    ----------
    ss : numpy.random.SeedSequence
        The parent; it is not changed.
    *keys : int
        The spawn-key entries appended to ``ss``'s, outermost first.

    Returns
    -------
    numpy.random.SeedSequence
        The descendant (same entropy and pool size, spawn key ``ss.spawn_key + keys``).

    Examples
    --------
    >>> import numpy as np
    >>> ss = np.random.SeedSequence(1)
    >>> child_seed(ss, 0).generate_state(1) == ss.spawn(1)[0].generate_state(1)
    array([ True])
    >>> child_seed(ss, 2, 1).spawn_key, ss.n_children_spawned
    ((2, 1), 1)
    """
    return np.random.SeedSequence(
        ss.entropy, spawn_key=tuple(ss.spawn_key) + keys, pool_size=ss.pool_size
    )


class BatchGenerator(np.random.Generator):
    """A ``numpy.random.Generator`` for a batch whose row i comes from vehicle
    i's own generator.

    ``standard_normal``, ``normal``, ``random`` and ``uniform`` with a size
    (N, ...) draw row i from vehicle i's stream, buffered in blocks whose
    size does not depend on N, so a disturbance reset with this generator
    gives vehicle i the same history in a batch of 1 or of 1000. Other
    methods and sizes draw from a stream seeded by vehicle 0's seed.

    Parameters
    ----------
    seeds : sequence of N SeedSequence
    """

    BLOCK = 512

    def __init__(self, seeds):
        seeds = list(seeds)
        # the stream of the other draws: the child seeds[0].spawn(1) would give, without
        # counting it against the caller's SeedSequence
        first = child_seed(seeds[0], seeds[0].n_children_spawned) if seeds else None
        super().__init__(np.random.PCG64(first))
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._n = len(seeds)
        self._bufs = {}

    def _block(self, kind, size):
        """(row shape, buffer) for draws of ``size``, or None when ``size`` is not (N, ...)."""
        if size is None:
            return None
        shape = (size,) if isinstance(size, (int, np.integer)) else tuple(size)
        if not shape or shape[0] != self._n:
            return None
        k = math.prod(shape[1:])
        key = (kind, k)
        b = self._bufs.get(key)
        if b is None:
            # [time-major block, rows handed out, vehicle-major scratch], both reused
            b = [np.empty((self.BLOCK, self._n, k)), self.BLOCK, np.empty((self._n, self.BLOCK, k))]
            self._bufs[key] = b
        return shape, b

    def _refill(self, kind, b):
        # each generator fills its own contiguous block of the vehicle-major scratch in
        # place; the block is then stored time-major, so that each (N, k) row is
        # contiguous (a vehicle-major row strides BLOCK * k values between vehicles,
        # which the consumers' loops pay for in cache and TLB misses)
        scratch = b[2]
        for i, g in enumerate(self._rngs):
            if kind == "n":
                g.standard_normal(out=scratch[i])
            else:
                g.random(out=scratch[i])
        np.copyto(b[0], scratch.transpose(1, 0, 2))
        b[1] = 0

    def _take(self, kind, size):
        sb = self._block(kind, size)
        if sb is None:
            return None
        shape, b = sb
        if b[1] == self.BLOCK:
            self._refill(kind, b)
        row = b[0][b[1]].copy()  # the block is refilled in place: rows handed out are copies
        b[1] += 1
        return row if len(shape) == 2 else row.reshape(shape)

    def _take_rows(self, kind, m, size):
        """m successive :meth:`_take` rows as one (m, *size) array (a block refilled where
        the m single takes would refill it), or None when ``size`` is not (N, ...)."""
        sb = self._block(kind, size)
        if sb is None:
            return None
        shape, b = sb
        out = np.empty((m,) + b[0].shape[1:])
        j = 0
        while j < m:
            if b[1] == self.BLOCK:
                self._refill(kind, b)
            c = min(m - j, self.BLOCK - b[1])
            out[j : j + c] = b[0][b[1] : b[1] + c]
            b[1] += c
            j += c
        return out if len(shape) == 2 else out.reshape((m,) + shape)

    def standard_normal_rows(self, m, size):
        """m successive ``standard_normal(size)`` draws as one (m, *size) float64 array, bit
        for bit, leaving the streams where the m calls would leave them."""
        m = int(m)
        v = self._take_rows("n", m, size)
        if v is None:
            shape = (size,) if isinstance(size, (int, np.integer)) else tuple(size or ())
            v = np.empty((m,) + shape)
            for j in range(m):
                v[j] = super().standard_normal(size)
        return v

    def standard_normal(self, size=None, dtype=np.float64, out=None):
        v = self._take("n", size) if out is None and dtype is np.float64 else None
        return super().standard_normal(size, dtype=dtype, out=out) if v is None else v

    def normal(self, loc=0.0, scale=1.0, size=None):
        v = self._take("n", size)
        return super().normal(loc, scale, size) if v is None else loc + scale * v

    def random(self, size=None, dtype=np.float64, out=None):
        v = self._take("u", size) if out is None and dtype is np.float64 else None
        return super().random(size, dtype=dtype, out=out) if v is None else v

    def uniform(self, low=0.0, high=1.0, size=None):
        v = self._take("u", size)
        return super().uniform(low, high, size) if v is None else low + (high - low) * v


def batched_values(d):
    """``d.values`` when it stands for ``d.sample``, else None.

    The class defining ``values`` must be the one defining each of ``sample``, ``value``,
    ``value_at`` and ``profile`` (that ``d``'s class has), or derive from it: a subclass that
    overrides one of them without overriding ``values`` is sampled one time at a time.

    Parameters
    ----------
    d : disturbance
        An object of :mod:`workbench.dynamics.disturbances` (or one with the same protocol).

    Returns
    -------
    callable or None
        ``d.values`` (``values(times, dt) -> (m, n, dim)``, what m ``sample`` calls give), or
        None when ``d`` is to be sampled one time at a time.

    Examples
    --------
    >>> from workbench.dynamics.disturbances import ConstantWind
    >>> class Doubled(ConstantWind):
    ...     def sample(self, t, dt):
    ...         return {self.target: 2 * self.value_at(t, dt)}
    >>> batched_values(ConstantWind([1.0, 0.0, 0.0])) is not None, batched_values(Doubled([1.0, 0.0, 0.0]))
    (True, None)
    """
    mro = type(d).__mro__

    def owner(name):
        return next((c for c in mro if name in c.__dict__), None)

    v = owner("values")
    if v is None or not callable(getattr(d, "values", None)):
        return None
    for name in ("sample", "value", "value_at", "profile"):
        o = owner(name)
        if o is not None and not issubclass(v, o):
            return None
    return d.values


class Disturbances:
    """Resets the disturbance objects (``reset(n, rng)`` with a
    :class:`BatchGenerator` of their own) and, for each event interval
    [t, t + T), writes the sum of their ``sample(t, T)`` (a
    ``{Env field: (n, 3)}`` dict, or an (n, 3) array for the ``target``
    field) into the Env; the value is held over the interval (at most one
    controller period). Disturbances with target ``"measurement"`` are added
    to the measurement at each controller sample instead (:meth:`measurement`)."""

    ENV_TARGETS = ("wind_force", "wind_velocity", "ext_torque")

    def __init__(self, items, n, seeds, env):
        self.items = tuple(items)
        self.env = env
        for d, s in zip(self.items, seeds):
            if not (hasattr(d, "reset") and hasattr(d, "sample")):
                raise SpecError(
                    "disturbances", f"{type(d).__name__} has no reset(n, rng)/sample(t, dt)"
                )
            target = getattr(d, "target", "wind_force")
            if target not in self.ENV_TARGETS + ("measurement",):
                raise SpecError("disturbances", f"{type(d).__name__}: unknown target {target!r}")
            d.reset(n, BatchGenerator(s))
        self.env_items = [
            d for d in self.items if getattr(d, "target", "wind_force") != "measurement"
        ]
        self.meas_items = [
            d for d in self.items if getattr(d, "target", "wind_force") == "measurement"
        ]
        self.fields = [getattr(env, k) for k in self.ENV_TARGETS]  # views into the Env
        self.base = [f.copy() for f in self.fields]
        self.scratch = [np.empty(f.shape) for f in self.fields]
        self.index = {k: i for i, k in enumerate(self.ENV_TARGETS)}

    def apply(self, t, interval):
        if not self.env_items:
            return
        # summed in contiguous scratch arrays (base + each value, in order), then written
        # once into the Env's strided fields
        sums = {}
        for d in self.env_items:
            v = d.sample(t, interval)
            items = v.items() if isinstance(v, dict) else ((getattr(d, "target", "wind_force"), v),)
            for key, val in items:
                i = self.index[key]
                acc = sums.get(i)
                if acc is None:
                    acc = sums[i] = self.scratch[i]
                    np.copyto(acc, self.base[i])
                acc += val
        for i, acc in sums.items():
            np.copyto(self.fields[i], acc)

    def presample(self, times, interval):
        """What :meth:`apply` would write at each of m sample times, without writing it.

        Parameters
        ----------
        times : sequence of m float
            The sample times, in order: the values :meth:`apply` would be called with.
        interval : float
            The hold interval T of every sample.

        Returns
        -------
        list of (int, ndarray)
            ``(i, V)`` for each field ``self.fields[i]`` (``ENV_TARGETS[i]``) that
            :meth:`apply` writes, V an (m, n, 3) C-contiguous float64 array whose row j is
            bit for bit what ``apply(times[j], interval)`` writes there: the base value plus
            each disturbance's sample, added in the items' order. ``[]`` without Env
            disturbances or for m = 0.

        Notes
        -----
        Every disturbance is advanced through the m times, consuming its random stream as m
        :meth:`apply` calls would, so later :meth:`apply` or :meth:`presample` calls continue
        identically. A disturbance with a ``values(times, dt) -> (m, n, 3)`` method (those of
        :mod:`workbench.dynamics.disturbances`) gives all m samples of its ``target`` in one
        call; any other, or a subclass that overrides ``sample``, ``value``, ``value_at`` or
        ``profile`` but not ``values``, is sampled with ``sample(t, interval)`` at each
        time. Each disturbance is sampled through all m times before the next one (they draw
        from generators of their own), and must write the same fields at every time.
        """
        times = [float(t) for t in times]
        m = len(times)
        if not self.env_items or m == 0:
            return []
        sums = {}

        def acc_for(i):
            acc = sums.get(i)
            if acc is None:
                acc = sums[i] = np.empty((m,) + self.base[i].shape)
                acc[...] = self.base[i]
            return acc

        for d in self.env_items:
            values = batched_values(d)
            if values is not None:
                acc = acc_for(self.index[getattr(d, "target", "wind_force")])
                acc += values(times, interval)
                continue
            keys = None
            for j, t in enumerate(times):
                v = d.sample(t, interval)
                items = (
                    tuple(v.items())
                    if isinstance(v, dict)
                    else ((getattr(d, "target", "wind_force"), v),)
                )
                ks = tuple(sorted(key for key, _ in items))
                if keys is None:
                    keys = ks
                elif ks != keys:
                    raise SpecError(
                        "disturbances",
                        f"{type(d).__name__}.sample wrote {keys} at t = {times[0]!r} and {ks} "
                        f"at t = {t!r}: presample needs the same fields at every time",
                    )
                for key, val in items:
                    acc_for(self.index[key])[j] += val
        return [(i, sums[i]) for i in sorted(sums)]

    def measurement(self, t, period, y):
        """Add the measurement disturbances to y[:, first:first + dim] in place (``first`` 0
        unless the disturbance has one), and renormalise the quaternion if they reach it."""
        for d in self.meas_items:
            v, a = self._measurement_sample(d, t, period, y.shape[1])
            add_measurement(y, v, a)

    def presample_measurement(self, times, period, nx):
        """What :meth:`measurement` would add at each of m controller samples, drawn now in
        the same order: ``[(first, V)]``, one per measurement disturbance, V (m, n, dim)
        (``[]`` without them or for m = 0); :func:`~workbench.sim._kernels.add_measurement`
        of each ``V[j]`` in turn is what :meth:`measurement` does at ``times[j]``."""
        if not self.meas_items or not len(times):
            return []
        out = []
        for d in self.meas_items:
            first = getattr(d, "first", 0)
            values = batched_values(d)
            if values is not None:
                v = np.ascontiguousarray(values(list(times), period), dtype=float)
                self._measurement_span(d, first, v.shape[2], nx)
                out.append((first, v))
                continue
            rows = [self._measurement_sample(d, t, period, nx)[0] for t in times]
            if len({r.shape for r in rows}) != 1:
                raise SpecError(
                    "disturbances",
                    f"{type(d).__name__} changed the shape of its samples between times",
                )
            out.append((first, np.stack(rows)))
        return out

    @staticmethod
    def _measurement_sample(d, t, period, nx):
        """(sample (n, dim) C-contiguous floats, first component) of a measurement
        disturbance at ``t``; an error if it reaches past the state's ``nx`` components."""
        v = np.ascontiguousarray(d.sample(t, period), dtype=float)
        a = getattr(d, "first", 0)
        Disturbances._measurement_span(d, a, v.shape[1], nx)
        return v, a

    @staticmethod
    def _measurement_span(d, first, dim, nx):
        if first + dim > nx:
            raise SpecError(
                "disturbances",
                f"{type(d).__name__} adds to measurement components {first}..{first + dim - 1};"
                f" the state has {nx}",
            )


def schedule_faults(faults, dt, n_steps):
    """[(physics step index, fault)] sorted by time; a fault at time t acts from
    the first physics step at or after t."""
    events = getattr(faults, "events", faults)  # a dynamics FaultSchedule or a sequence
    out = []
    for f in events:
        t = getattr(f, "t", None)
        if t is None or not math.isfinite(float(t)) or float(t) < 0:
            raise SpecError("faults", f"{f!r}: expected a fault event with a time t >= 0 s")
        k = int(math.ceil(float(t) / dt - 1e-9))
        if k <= n_steps:
            out.append((k, f))
    out.sort(key=lambda kf: kf[0])
    return out


def apply_fault(fault, env, t):
    fault.apply(env)


def input_limits(model):
    """(u_min, u_max), (nu,) each: rotor speed limits then flap angle limits."""
    if hasattr(model, "u_min") and hasattr(model, "u_max"):
        return np.asarray(model.u_min, float).copy(), np.asarray(model.u_max, float).copy()
    v = getattr(model, "vehicle", None)
    rotors = getattr(model, "rotors", None) or getattr(v, "rotors", None)
    if rotors is None:
        raise ModelError(
            f"{type(model).__name__}: no rotors or u_min/u_max to take input limits from"
        )
    lo = [r.omega_min for r in rotors]
    hi = [r.omega_max for r in rotors]
    if getattr(v, "flaps", None) is not None:
        lo += [v.flaps.angle_min] * v.flaps.count
        hi += [v.flaps.angle_max] * v.flaps.count
    return np.array(lo, float), np.array(hi, float)


def shift_direction(model, vehicle, nr):
    """Thrust-only shift direction of the squared speeds for "compensate"
    clipping: ``Mixer(vehicle).shift`` of the nominal vehicle (the flight
    software's mixer); all ones for a plant without a vehicle."""
    if vehicle is None:
        return np.ones(nr)
    from ..dynamics import Mixer

    v = Mixer(vehicle).shift
    if v is None:
        raise SpecError(
            "fidelity.clipping",
            f"'compensate' needs a thrust-only shift of the squared speeds; the torque rows of "
            f"{vehicle.name!r} admit none",
        )
    return np.ascontiguousarray(v, dtype=float)
