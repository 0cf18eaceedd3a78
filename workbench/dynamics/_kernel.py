"""The numba kernel: one right-hand side, used by both the RK4 stepper and ``Model.rhs``.

Everything the model computes goes through :func:`_deriv`; :func:`rhs_batch` calls it on a
batch, :func:`step_serial` / :func:`step_parallel` integrate it with classical RK4 and the
inputs held over ``nsteps`` steps. One code path, so the Jacobians and the DOP853 reference
see exactly what the simulator integrates.

Packed arguments (built once by :class:`~workbench.dynamics.Model`):

* ``sp`` (NP,): mass, g, flap tau, flap min, flap max, d_V
* ``J`` (2, 3, 3): nominal inertia and its inverse
* ``body`` (2, 3): k_r and translational drag
* ``rot`` (n_rotors, NR): x, y, z, spin, k_f, k_m, omega_min, omega_max, tau_m, rate_max, J_r
* ``E3`` (N, 3, 3): per vehicle wind force (W, N), wind velocity (W, m/s), external torque (B, N m)
* ``EFF`` (N, n_rotors): rotor effectiveness; ``ISCALE`` (N,): inertia scale
* ``flags``: bit 1 instant motors, bit 2 saturate, bit 4 rotor gyroscopic torque
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["rhs_batch", "step_serial", "step_parallel", "prepare_state", "NP", "NR",
           "INSTANT", "SATURATE", "GYRO"]

# indices in the scalar parameter vector ``sp``
_MASS, _G, _FTAU, _FMIN, _FMAX, _DV = range(6)
NP = 6
# columns of the rotor table ``rot`` (n_rotors, NR)
_RX, _RY, _RZ, _SPIN, _KF, _KM, _OMIN, _OMAX, _TAU, _RMAX, _JR = range(11)
NR = 11
# bits of ``flags``
INSTANT, SATURATE, GYRO = 1, 2, 4


@numba.njit(cache=True, fastmath=False, inline="always")
def _clip(v, lo, hi):
    return min(max(v, lo), hi)


@numba.njit(cache=True, fastmath=False, inline="always")
def _deriv(x, u, out, sp, J, body, rot, nf, e3, eff, iscale, flags):
    """xdot of one vehicle. ``x`` (nx,), ``u`` (nu,), ``out`` (nx,) written in place."""
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    gyro = (flags & 4) != 0
    nr = rot.shape[0]
    mass = sp[_MASS]
    g = sp[_G]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    p, q, r = x[10], x[11], x[12]
    # --- rotors: effective speeds and motor lag
    fsum = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    hz = 0.0
    for i in range(nr):
        if saturate:
            c = _clip(u[i], rot[i, _OMIN], rot[i, _OMAX])
        else:
            c = u[i]
        if eff[i] == 0.0:
            c = 0.0
        tau = rot[i, _TAU]
        if instant or tau == 0.0:
            w = c
            out[13 + i] = 0.0
        else:
            w = x[13 + i]
            d = (c - w) / tau
            if saturate:
                rm = rot[i, _RMAX]
                if d > rm:
                    d = rm
                elif d < -rm:
                    d = -rm
            out[13 + i] = d
        w2 = w * w
        f = eff[i] * rot[i, _KF] * w2
        fsum += f
        if nf == 0:
            tx += rot[i, _RY] * f
            ty -= rot[i, _RX] * f
        tz += eff[i] * rot[i, _SPIN] * rot[i, _KM] * w2
        hz -= rot[i, _SPIN] * rot[i, _JR] * w
    # --- body force
    if nf == 0:
        fbx = 0.0
        fby = 0.0
        fbz = fsum
    else:
        a1 = 0.0
        a2 = 0.0
        for j in range(2):
            if saturate:
                c = _clip(u[nr + j], sp[_FMIN], sp[_FMAX])
            else:
                c = u[nr + j]
            if instant or sp[_FTAU] == 0.0:
                a = c
                out[13 + nr + j] = 0.0
            else:
                a = x[13 + nr + j]
                out[13 + nr + j] = (c - a) / sp[_FTAU]
            if j == 0:
                a1 = a
            else:
                a2 = a
        c1 = np.cos(a1)
        s1 = np.sin(a1)
        c2 = np.cos(a2)
        s2 = np.sin(a2)
        nrm = np.sqrt(c1 * c1 * s2 * s2 + c2 * c2)
        fbx = -fsum * c1 * s2 / nrm
        fby = -fsum * s1 * c2 / nrm
        fbz = fsum * c1 * c2 / nrm
        # the vectored force acts d_V below the origin: (0, 0, -d_V) x F_B
        tx += sp[_DV] * fby
        ty -= sp[_DV] * fbx
    # --- rotation matrix body -> world
    R00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    R01 = 2.0 * (qx * qy - qw * qz)
    R02 = 2.0 * (qx * qz + qw * qy)
    R10 = 2.0 * (qx * qy + qw * qz)
    R11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    R12 = 2.0 * (qy * qz - qw * qx)
    R20 = 2.0 * (qx * qz - qw * qy)
    R21 = 2.0 * (qy * qz + qw * qx)
    R22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    # translational drag in body axes, on the velocity relative to the air
    c0 = body[1, 0]
    c1_ = body[1, 1]
    c2_ = body[1, 2]
    if c0 != 0.0 or c1_ != 0.0 or c2_ != 0.0:
        vrx = x[3] - e3[1, 0]
        vry = x[4] - e3[1, 1]
        vrz = x[5] - e3[1, 2]
        fbx -= c0 * (R00 * vrx + R10 * vry + R20 * vrz)
        fby -= c1_ * (R01 * vrx + R11 * vry + R21 * vrz)
        fbz -= c2_ * (R02 * vrx + R12 * vry + R22 * vrz)
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (R00 * fbx + R01 * fby + R02 * fbz + e3[0, 0]) / mass
    out[4] = (R10 * fbx + R11 * fby + R12 * fbz + e3[0, 1]) / mass
    out[5] = (R20 * fbx + R21 * fby + R22 * fbz + e3[0, 2]) / mass - g
    # --- attitude kinematics q' = q (x) (0, w) / 2
    out[6] = -0.5 * (qx * p + qy * q + qz * r)
    out[7] = 0.5 * (qw * p + qy * r - qz * q)
    out[8] = 0.5 * (qw * q + qz * p - qx * r)
    out[9] = 0.5 * (qw * r + qx * q - qy * p)
    # --- rotational dynamics  J w' = tau - w x J w - k_r w - w x h + tau_ext
    s = iscale
    Jp = s * (J[0, 0, 0] * p + J[0, 0, 1] * q + J[0, 0, 2] * r)
    Jq = s * (J[0, 1, 0] * p + J[0, 1, 1] * q + J[0, 1, 2] * r)
    Jr = s * (J[0, 2, 0] * p + J[0, 2, 1] * q + J[0, 2, 2] * r)
    mx = tx - (q * Jr - r * Jq) - body[0, 0] * p + e3[2, 0]
    my = ty - (r * Jp - p * Jr) - body[0, 1] * q + e3[2, 1]
    mz = tz - (p * Jq - q * Jp) - body[0, 2] * r + e3[2, 2]
    if gyro:
        # -w x (0, 0, hz)
        mx -= q * hz
        my += p * hz
    out[10] = (J[1, 0, 0] * mx + J[1, 0, 1] * my + J[1, 0, 2] * mz) / s
    out[11] = (J[1, 1, 0] * mx + J[1, 1, 1] * my + J[1, 1, 2] * mz) / s
    out[12] = (J[1, 2, 0] * mx + J[1, 2, 1] * my + J[1, 2, 2] * mz) / s


@numba.njit(cache=True, fastmath=False)
def rhs_batch(X, U, sp, J, body, rot, nf, E3, EFF, ISCALE, flags):
    """xdot for a batch: ``X`` (N, nx), ``U`` (N, nu) -> (N, nx)."""
    n, nx = X.shape
    out = np.empty((n, nx))
    for i in range(n):
        _deriv(X[i], U[i], out[i], sp, J, body, rot, nf, E3[i], EFF[i], ISCALE[i], flags)
    return out


@numba.njit(cache=True, fastmath=False, inline="always")
def _prepare_one(x, u, sp, rot, nf, eff, flags):
    # instantaneous actuators follow the (clipped) command; lost rotors are forced to zero
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    nr = rot.shape[0]
    for i in range(nr):
        if eff[i] == 0.0:
            x[13 + i] = 0.0
        elif instant or rot[i, _TAU] == 0.0:
            if saturate:
                x[13 + i] = _clip(u[i], rot[i, _OMIN], rot[i, _OMAX])
            else:
                x[13 + i] = u[i]
    if nf > 0 and (instant or sp[_FTAU] == 0.0):
        for j in range(nf):
            if saturate:
                x[13 + nr + j] = _clip(u[nr + j], sp[_FMIN], sp[_FMAX])
            else:
                x[13 + nr + j] = u[nr + j]


@numba.njit(cache=True, fastmath=False)
def prepare_state(X, U, sp, rot, nf, EFF, flags):
    """Copy of ``X`` with instantaneous actuators at their command and lost rotors at zero."""
    out = X.copy()
    for i in range(X.shape[0]):
        _prepare_one(out[i], U[i], sp, rot, nf, EFF[i], flags)
    return out


@numba.njit(cache=True, fastmath=False)
def _step_one(x, u, dt, nsteps, sp, J, body, rot, nf, e3, eff, iscale, flags, w):
    """RK4 of one vehicle in place; ``w`` (5, nx) is scratch space."""
    nx = x.shape[0]
    k1 = w[0]
    k2 = w[1]
    k3 = w[2]
    k4 = w[3]
    xt = w[4]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(nsteps):
        _prepare_one(x, u, sp, rot, nf, eff, flags)
        _deriv(x, u, k1, sp, J, body, rot, nf, e3, eff, iscale, flags)
        for j in range(nx):
            xt[j] = x[j] + h2 * k1[j]
        _deriv(xt, u, k2, sp, J, body, rot, nf, e3, eff, iscale, flags)
        for j in range(nx):
            xt[j] = x[j] + h2 * k2[j]
        _deriv(xt, u, k3, sp, J, body, rot, nf, e3, eff, iscale, flags)
        for j in range(nx):
            xt[j] = x[j] + dt * k3[j]
        _deriv(xt, u, k4, sp, J, body, rot, nf, e3, eff, iscale, flags)
        for j in range(nx):
            x[j] += h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    _prepare_one(x, u, sp, rot, nf, eff, flags)


@numba.njit(cache=True, fastmath=False)
def step_serial(X, U, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, flags):
    """``nsteps`` RK4 steps of size ``dt`` with ``U`` held; returns the new (N, nx) state."""
    out = X.copy()
    w = np.empty((5, X.shape[1]))
    for i in range(X.shape[0]):
        _step_one(out[i], U[i], dt, nsteps, sp, J, body, rot, nf, E3[i], EFF[i], ISCALE[i], flags, w)
    return out


@numba.njit(cache=True, fastmath=False, parallel=True)
def step_parallel(X, U, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, flags):
    """As :func:`step_serial`, vehicles spread over threads (``numba.prange``)."""
    out = X.copy()
    w = np.empty((X.shape[0], 5, X.shape[1]))
    for i in numba.prange(X.shape[0]):
        _step_one(out[i], U[i], dt, nsteps, sp, J, body, rot, nf, E3[i], EFF[i], ISCALE[i], flags, w[i])
    return out
