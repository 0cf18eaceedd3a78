"""Small numba kernels of the engine's per-sample work (checks, sensors, clipping)."""

from __future__ import annotations

import math

import numba

__all__ = [
    "check_bounds",
    "measure",
    "add_measurement",
    "clip_naive",
    "clip_compensate",
    "REASONS",
]

#: Reason codes of :func:`check_bounds`.
REASONS = {1: "non-finite state", 2: "attitude", 3: "body rate", 4: "position"}


@numba.njit(cache=True, nogil=True)
def check_bounds(x, alive, max_tilt_cos, max_rate, lo, hi, codes):
    """Per-vehicle validity check of (N, nx) states, writes codes (N,) int8:
    0 valid, 1 non-finite, 2 tilt beyond bound, 3 body-rate norm beyond bound,
    4 outside the position box. Vehicles with ``alive`` False get 0.
    Returns the number of vehicles that failed."""
    n, nx = x.shape
    bad = 0
    for i in range(n):
        codes[i] = 0
        if not alive[i]:
            continue
        finite = True
        for j in range(nx):
            if not math.isfinite(x[i, j]):
                finite = False
                break
        if not finite:
            codes[i] = 1
            bad += 1
            continue
        qw, qx, qy, qz = x[i, 6], x[i, 7], x[i, 8], x[i, 9]
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        c = 1.0 - 2.0 * (qx * qx + qy * qy) / n2
        if c < max_tilt_cos:
            codes[i] = 2
            bad += 1
            continue
        w2 = x[i, 10] * x[i, 10] + x[i, 11] * x[i, 11] + x[i, 12] * x[i, 12]
        if w2 > max_rate * max_rate:
            codes[i] = 3
            bad += 1
            continue
        for j in range(3):
            if x[i, j] < lo[j] or x[i, j] > hi[j]:
                codes[i] = 4
                bad += 1
                break
    return bad


@numba.njit(cache=True, nogil=True)
def measure(x, y, n_pos, n_vel, n_att, n_rate, std, groups):
    """Update the held measurement y (N, nx) from the state x for the sensor
    groups flagged in ``groups`` (4,) bool: position, velocity, attitude, rate.
    ``n_*`` (N, 3) standard normals per group, ``std`` (4,) per-group standard
    deviations. The attitude noise is a small body-frame rotation δ:
    q ← q ⊗ [1, δ/2], renormalised. Rotor and flap entries are copied."""
    n, nx = x.shape
    for i in range(n):
        if groups[0]:
            for j in range(3):
                y[i, j] = x[i, j] + std[0] * n_pos[i, j]
        if groups[1]:
            for j in range(3):
                y[i, 3 + j] = x[i, 3 + j] + std[1] * n_vel[i, j]
        if groups[2]:
            w, a, b, c = x[i, 6], x[i, 7], x[i, 8], x[i, 9]
            dx = 0.5 * std[2] * n_att[i, 0]
            dy = 0.5 * std[2] * n_att[i, 1]
            dz = 0.5 * std[2] * n_att[i, 2]
            qw = w - a * dx - b * dy - c * dz
            qx = a + w * dx + b * dz - c * dy
            qy = b + w * dy + c * dx - a * dz
            qz = c + w * dz + a * dy - b * dx
            nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            y[i, 6] = qw / nq
            y[i, 7] = qx / nq
            y[i, 8] = qy / nq
            y[i, 9] = qz / nq
        if groups[3]:
            for j in range(3):
                y[i, 10 + j] = x[i, 10 + j] + std[3] * n_rate[i, j]
        for j in range(13, nx):
            y[i, j] = x[i, j]


@numba.njit(cache=True, nogil=True)
def add_measurement(y, v, first):
    """``y[:, first:first + w] += v`` for v (N, w); where that reaches the quaternion
    ``y[:, 6:10]``, it is renormalised (its squares summed in index order, as numpy's
    ``norm`` sums them)."""
    n, w = v.shape
    renorm = first < 10 and first + w > 6
    for i in range(n):
        for k in range(w):
            y[i, first + k] += v[i, k]
        if renorm:
            s = 0.0
            for k in range(6, 10):
                s += y[i, k] * y[i, k]
            nq = math.sqrt(s)
            for k in range(6, 10):
                y[i, k] /= nq


@numba.njit(cache=True, nogil=True)
def clip_naive(u, out, lo, hi, nr, v):
    """Clip every command u_ij to [lo_j, hi_j] (``nr`` and ``v`` unused; same
    signature as :func:`clip_compensate`)."""
    n, nu = u.shape
    for i in range(n):
        for j in range(nu):
            v = u[i, j]
            if v < lo[j]:
                v = lo[j]
            elif v > hi[j]:
                v = hi[j]
            out[i, j] = v


@numba.njit(cache=True, nogil=True)
def clip_compensate(u, out, lo, hi, nr, v):
    """The Bebop 2 SIL study's Algorithm 1 on the squared rotor commands w_j = Ω_j², as
    ``workbench.dynamics.Mixer`` "compensate": if some w_j < ω_min,j², shift
    w ← w + f v with the smallest f that lifts all of them to their limit;
    else if some w_j > ω_max,j², shift down with the smallest |f| that brings
    them all under; then clip and take the square root. ``v`` (nr,) is the
    thrust-only direction (all ones when the torque rows sum to zero). Flap
    commands (columns nr:) are clipped to their limits."""
    n, nu = u.shape
    for i in range(n):
        up = -math.inf
        dn = math.inf
        below = False
        above = False
        for j in range(nr):
            w = u[i, j] * u[i, j]
            if w < lo[j] * lo[j]:
                below = True
                f = (lo[j] * lo[j] - w) / v[j]
                if f > up:
                    up = f
            elif w > hi[j] * hi[j]:
                above = True
                f = (hi[j] * hi[j] - w) / v[j]
                if f < dn:
                    dn = f
        fix = 0.0
        if below:
            fix = up
        elif above:
            fix = dn
        for j in range(nr):
            w = u[i, j] * u[i, j] + fix * v[j]
            if w < lo[j] * lo[j]:
                w = lo[j] * lo[j]
            elif w > hi[j] * hi[j]:
                w = hi[j] * hi[j]
            out[i, j] = math.sqrt(w)
        for j in range(nr, nu):
            x = u[i, j]
            if x < lo[j]:
                x = lo[j]
            elif x > hi[j]:
                x = hi[j]
            out[i, j] = x
