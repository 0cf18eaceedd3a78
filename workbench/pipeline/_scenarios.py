"""Scenarios as simulator inputs: initial states, references, disturbances and faults.

Everything here is a plain function of the design's scenario table; the same seed
gives the same initial states and noise for every variant and fidelity.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "initial_states",
    "reference_function",
    "disturbances",
    "faults",
    "start_position",
    "goal_position",
    "trajectory",
]


def _draw(rng: np.random.Generator, dist: str, a: float, size) -> np.ndarray:
    if dist == "uniform":
        return rng.uniform(-a, a, size)
    return rng.normal(0.0, a, size)


def start_position(scenario) -> np.ndarray | None:
    """Where the reference starts (None: the trim position)."""
    ref = scenario.reference
    if ref.kind == "hold":
        return None if ref.position is None else np.asarray(ref.position, float)
    if ref.kind == "step":
        return np.asarray(ref.start, float)
    if ref.kind == "schedule":
        return np.asarray(ref.positions[0], float)
    if ref.kind == "attitude":
        return None
    if ref.kind in ("bang_bang", "circle"):
        return trajectory(ref, 0.0)[0]
    return np.asarray(ref.points[0], float)


def goal_position(scenario) -> np.ndarray | None:
    """Where the reference ends (None: the trim position, or an attitude reference).

    Parameters
    ----------
    scenario : ScenarioSpec

    Returns
    -------
    (3,) array or None
        The final position of the reference, m.

    Examples
    --------
    >>> from workbench.pipeline._spec import ScenarioSpec
    >>> sc = ScenarioSpec.model_validate({"duration": 30.0, "reference": {"kind": "bang_bang"}})
    >>> goal_position(sc).tolist()
    [5.0, 5.0, 0.0]
    """
    ref = scenario.reference
    if ref.kind == "hold":
        return None if ref.position is None else np.asarray(ref.position, float)
    if ref.kind in ("step", "bang_bang"):
        return np.asarray(ref.target, float)
    if ref.kind == "schedule":
        return np.asarray(ref.positions[-1], float)
    if ref.kind == "attitude":
        return None
    if ref.kind == "circle":
        return trajectory(ref, math.inf)[0]
    return np.asarray(ref.points[-1], float)


def initial_states(seed: int, scenario, trim_state: np.ndarray, r_bar: float) -> np.ndarray:
    """(N, nx) seeded random initial states about the trim.

    Roll and pitch (added to the fixed ``euler`` angles), p and q, r − r̄, and (when
    asked) position and velocity are drawn
    (uniform on [−a, a] or normal with standard deviation a) from
    ``scenario.initial_states``; everything else stays at the trim, the position at the
    reference's start.  The draws for position and velocity come after the attitude
    ones, so adding them does not change the attitude draws.
    """
    from ..dynamics import euler_to_quat

    spec = scenario.initial_states
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n = spec.count
    att = _draw(rng, spec.distribution, spec.attitude, (n, 2))
    pq = _draw(rng, spec.distribution, spec.rates, (n, 2))
    dr = _draw(rng, spec.distribution, spec.yaw_rate, n)
    x0 = np.tile(np.asarray(trim_state, float), (n, 1))
    p0 = start_position(scenario)
    if p0 is not None:
        x0[:, 0:3] = p0
    eul = np.column_stack([att, np.zeros(n)])
    if any(spec.euler):  # fixed starting angles (the drawn roll and pitch add to them)
        eul = eul + np.asarray(spec.euler, float)
    x0[:, 6:10] = euler_to_quat(eul)
    x0[:, 10:12] = pq
    x0[:, 12] = r_bar + dr
    if spec.position > 0:
        x0[:, 0:3] += _draw(rng, spec.distribution, spec.position, (n, 3))
    if spec.velocity > 0:
        x0[:, 3:6] += _draw(rng, spec.distribution, spec.velocity, (n, 3))
    return x0


def _min_jerk(s):
    """Position, velocity, acceleration shape of a rest-to-rest minimum-jerk leg, s in [0, 1]."""
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


def _bang_bang(ref):
    """(a, T, start, unit direction, distance) of a bang-bang reference."""
    p0, p1 = np.asarray(ref.start, float), np.asarray(ref.target, float)
    dist = float(np.linalg.norm(p1 - p0))
    if ref.duration is not None:
        T = float(ref.duration)
        acc = 4.0 * dist / T**2
    else:
        acc = 1.0 if ref.acceleration is None else float(ref.acceleration)
        T = 2.0 * math.sqrt(dist / acc)
    return acc, T, p0, (p1 - p0) / dist, dist


def _circle_legs(ref):
    """(start times, durations, waypoint angles in rad) of a circle reference."""
    ang = np.radians(np.asarray(ref.angles, float))
    nleg = ang.size - 1
    dur = np.broadcast_to(np.asarray(ref.durations, float), (nleg,)).astype(float)
    starts = np.concatenate([[0.0], np.cumsum(dur + ref.dwell)[:-1]])
    return starts, dur, ang


def trajectory(ref, t: float) -> np.ndarray:
    """(4, 3) position, velocity, acceleration and jerk of a ``bang_bang`` or ``circle``
    reference at time ``t``, from their closed forms.

    Bang-bang (distance D along the unit vector u, acceleration a, T = 2 √(D/a)): the
    path length is a τ²/2 for τ = t − at ≤ T/2 and D − a (T − τ)²/2 after, so the
    acceleration is +a u then −a u; the jerk is zero except for the impulses at the start,
    the midpoint and the end (returned as 0).  Circle (centre c, radius R): the angle
    θ(t) follows a rest-to-rest minimum-jerk profile between consecutive waypoint angles,
    θ = θ_k + Δθ (10 s³ − 15 s⁴ + 6 s⁵), s = τ/T_k; with e_r = (cos θ, sin θ, 0) and
    e_t = (−sin θ, cos θ, 0): p = c + R e_r, v = R θ̇ e_t, a = R θ̈ e_t − R θ̇² e_r,
    j = R (θ⃛ − θ̇³) e_t − 3 R θ̇ θ̈ e_r.

    Parameters
    ----------
    ref : BangBangReference or CircleReference
    t : float, s

    Returns
    -------
    (4, 3) array
        Rows: position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³).

    Examples
    --------
    The default bang-bang (to [5, 5, 0] at 1 m/s²) takes 2 √(√50) = 5.32 s; halfway in
    time it is halfway in space at its top speed √(a D) = 2.66 m/s:

    >>> from workbench.pipeline._spec import BangBangReference
    >>> ref = BangBangReference()
    >>> T = 2 * 50 ** 0.25
    >>> pvaj = trajectory(ref, T / 2)
    >>> pvaj[0].round(3).tolist(), round(float((pvaj[1] ** 2).sum() ** 0.5), 3)
    ([2.5, 2.5, 0.0], 2.659)
    >>> trajectory(ref, T)[:2].round(9).tolist()
    [[5.0, 5.0, 0.0], [0.0, 0.0, 0.0]]
    """
    out = np.zeros((4, 3))
    if ref.kind == "bang_bang":
        acc, T, p0, u, dist = _bang_bang(ref)
        tau = min(max(t - ref.at, 0.0), T)
        if tau <= T / 2:
            s, sd, sdd = 0.5 * acc * tau**2, acc * tau, acc
        else:
            r = T - tau
            s, sd, sdd = dist - 0.5 * acc * r**2, acc * r, -acc
        if tau <= 0.0 or tau >= T:
            sdd = 0.0
        out[0], out[1], out[2] = p0 + s * u, sd * u, sdd * u
        return out
    if ref.kind != "circle":
        raise ValueError(f"trajectory: kind {ref.kind!r} has no closed form here")
    starts, dur, ang = _circle_legs(ref)
    k = int(np.searchsorted(starts, t, side="right")) - 1
    k = min(max(k, 0), dur.size - 1)
    tau = min(max(t - starts[k], 0.0), dur[k])
    s = tau / dur[k]
    d = ang[k + 1] - ang[k]
    T = dur[k]
    th = ang[k] + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    w = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    al = d * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    je = d * (60 - 360 * s + 360 * s**2) / T**3
    if tau <= 0.0 or tau >= T:  # at rest, before a leg or after it
        je = 0.0
    R = float(ref.radius)
    er = np.array([math.cos(th), math.sin(th), 0.0])
    et = np.array([-math.sin(th), math.cos(th), 0.0])
    out[0] = np.asarray(ref.centre, float) + R * er
    out[1] = R * w * et
    out[2] = R * al * et - R * w**2 * er
    out[3] = R * (je - w**3) * et - 3 * R * w * al * er
    return out


def reference_function(scenario, trim_position):
    """``f(t) -> (11,)`` [position, velocity, acceleration, ψ, ψ̇] of the scenario's reference.

    An ``attitude`` reference gives (13,): the start position held, ψ_C at 9, φ_C and θ_C
    at 11 and 12.

    Examples
    --------
    >>> from workbench.pipeline._spec import ScenarioSpec
    >>> sc = ScenarioSpec.model_validate({"duration": 4.0, "reference": {
    ...     "kind": "min_jerk", "points": [[0, 0, 0], [1, 0, 0]], "durations": [2.0]}})
    >>> f = reference_function(sc, [0, 0, 0])
    >>> [round(float(v), 3) for v in (f(1.0)[0], f(1.0)[3], f(2.0)[0], f(3.0)[0])]
    [0.5, 0.938, 1.0, 1.0]
    """
    ref = scenario.reference
    out = np.zeros(11)
    p0 = np.asarray(trim_position, float)
    if ref.kind == "hold":
        pos = p0 if ref.position is None else np.asarray(ref.position, float)
        out[:3], out[9] = pos, ref.yaw

        def hold(t, _o=out):
            return _o

        return hold
    if ref.kind == "step":
        a, b = np.asarray(ref.start, float), np.asarray(ref.target, float)

        def stepf(t):
            r = np.zeros(11)
            if t >= ref.at:
                r[:3], r[9] = b, ref.yaw
            else:
                r[:3] = a
            return r

        return stepf
    if ref.kind == "schedule":
        times = np.asarray(ref.times, float)
        pos = np.asarray(ref.positions, float)
        yaws = np.zeros(len(times)) if ref.yaws is None else np.asarray(ref.yaws, float)

        def sched(t):
            i = int(np.searchsorted(times, t, side="right")) - 1
            r = np.zeros(11)
            r[:3], r[9] = pos[max(i, 0)], yaws[max(i, 0)]
            return r

        return sched
    if ref.kind == "attitude":  # (13,): the start held, ψ_C at 9, then φ_C, θ_C
        times = np.asarray(ref.times, float)
        eul = np.column_stack([ref.roll, ref.pitch, ref.yaw]).astype(float)

        def attitude(t):
            i = max(int(np.searchsorted(times, t, side="right")) - 1, 0)
            r = np.zeros(13)
            r[:3], r[9], r[11], r[12] = p0, eul[i, 2], eul[i, 0], eul[i, 1]
            return r

        return attitude
    if ref.kind in ("bang_bang", "circle"):

        def closed_form(t):
            r = np.zeros(11)
            r[:9] = trajectory(ref, float(t))[:3].ravel()
            r[9] = ref.yaw
            return r

        return closed_form
    pts = np.asarray(ref.points, float)
    dur = np.asarray(ref.durations, float)
    stop = getattr(ref, "stop", 0.0)
    starts = np.concatenate([[0.0], np.cumsum(dur + stop)[:-1]])
    smooth = ref.kind == "min_jerk"

    def legs(t):
        r = np.zeros(11)
        k = int(np.searchsorted(starts, t, side="right")) - 1
        k = min(max(k, 0), len(dur) - 1)
        tau = t - starts[k]
        d = pts[k + 1] - pts[k]
        if tau >= dur[k]:
            r[:3] = pts[k + 1]
            return r
        s = max(tau, 0.0) / dur[k]
        if smooth:
            p, v, a = _min_jerk(s)
            r[:3] = pts[k] + d * p
            r[3:6] = d * v / dur[k]
            r[6:9] = d * a / dur[k] ** 2
        else:
            r[:3] = pts[k] + d * s
            r[3:6] = d / dur[k]
        return r

    return legs


def disturbances(scenario):
    """Disturbance objects of :mod:`workbench.dynamics.disturbances` for the scenario."""
    from ..dynamics.disturbances import (
        ConstantWind,
        DiscreteGust,
        DrydenTurbulence,
        SensorNoise,
        SinusoidalWind,
    )

    w = scenario.wind
    out = []
    if any(w.mean):
        out.append(ConstantWind(list(w.mean), target="wind_velocity"))
    if w.turbulence > 0:
        speed = max(float(np.linalg.norm(w.mean)), 1.0)
        out.append(
            DrydenTurbulence(
                [w.turbulence] * 3,
                [50.0, 50.0, 10.0],
                airspeed=speed,
                heading=math.atan2(w.mean[1], w.mean[0]),
            )
        )
    if any(w.force):
        out.append(ConstantWind(list(w.force), target="wind_force"))
    for d in scenario.disturbances:
        if d.kind == "gusts":
            out.append(DiscreteGust(list(d.amplitude), duration=d.duration, times=list(d.times)))
            if any(d.torque):
                out.append(
                    DiscreteGust(
                        list(d.torque),
                        duration=d.duration,
                        times=list(d.times),
                        target="ext_torque",
                    )
                )
            continue
        if d.kind == "sensor_noise":
            # y[:, :13]: position, velocity, quaternion (a small rotation δ about each body
            # axis moves the vector part by δ/2), body rates
            sig = np.zeros(13)
            sig[7:10] = 0.5 * d.attitude
            sig[10:13] = d.rates
            out.append(SensorNoise(13, sigma=sig, bandwidth=d.bandwidth))
            continue
        target = "wind_force" if d.kind == "force" else "ext_torque"
        if any(d.amplitude) and d.frequency > 0:
            out.append(
                SinusoidalWind(
                    list(d.amplitude),
                    frequency=d.frequency,
                    offset=list(d.offset),
                    t0=d.start,
                    target=target,
                )
            )
        elif any(d.offset):
            out.append(
                SinusoidalWind(
                    [0.0, 0.0, 0.0], frequency=0.0, offset=list(d.offset), t0=d.start, target=target
                )
            )
    return out


def faults(scenario, failed_rotor: int | None):
    """Fault events: the model's rotor loss at t = 0 (rotor_failure), then the scenario's."""
    from ..dynamics.faults import InertiaChange, RotorEffectiveness, RotorLoss

    out = [] if failed_rotor is None else [RotorLoss(t=0.0, rotor=failed_rotor)]
    for f in scenario.faults:
        if f.kind == "rotor_loss":
            out.append(RotorLoss(t=f.at, rotor=f.rotor))
        elif f.kind == "partial":
            out.append(RotorEffectiveness(t=f.at, rotor=f.rotor, factor=f.effectiveness))
        else:
            out.append(InertiaChange(t=f.at, factor=f.factor))
    return out
