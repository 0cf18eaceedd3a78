"""The numba kernel: one right-hand side, used by both the RK4 stepper and ``Model.rhs``.

Everything the model computes goes through :func:`_deriv`; :func:`rhs_batch` calls it on a
batch, :func:`step_serial` / :func:`step_parallel` integrate it with classical RK4 and the
inputs held over ``nsteps`` steps. One code path, so the Jacobians and the DOP853 reference
see exactly what the simulator integrates.

Vehicles are processed in chunks of :data:`LANES`, transposed into one flat lane-minor
buffer per chunk (rows = state entries and the other per-vehicle quantities, columns =
vehicles) whose row offsets are compile-time constants, so the loops over vehicles are plain
loops over rows LLVM can prove apart: the rigid-body, rotor and stage-sum loops vectorise
(SIMD; the flap loop calls sin and cos and does not). Per vehicle the arithmetic and its
order are those of the scalar formulas (no fastmath, no fused multiply-add), so results do
not depend on N or on the chunking. The layout holds at most :data:`NRMAX` rotors and
:data:`NFMAX` flaps. Float division follows IEEE (numba's ``error_model="numpy"``): a
division by zero would give inf, not raise; mass, inertia scale and time constants are
checked positive where they are set.

Packed arguments (built once by :class:`~workbench.dynamics.Model`):

* ``sp`` (NP,): mass, g, flap tau, flap min, flap max, d_V
* ``J`` (2, 3, 3): nominal inertia and its inverse
* ``body`` (2, 3): k_r and translational drag
* ``rot`` (n_rotors, NR): x, y, z, spin, k_f, k_m, omega_min, omega_max, tau_m, rate_max, J_r
* ``E3`` (N, 3, 3): per vehicle wind force (W, N), wind velocity (W, m/s), external torque (B, N m)
* ``EFF`` (N, n_rotors): rotor effectiveness; ``ISCALE`` (N,): inertia scale
* ``BODYV`` (N, 4): per vehicle mass and k_r (x, y, z), read only with bit 32 of ``flags``
  (otherwise ``sp``'s mass and ``body``'s k_r serve every vehicle, and ``BODYV`` may be any
  (·, 4) array)
* ``flags``: bit 1 instant motors, bit 2 saturate, bit 4 rotor gyroscopic torque, bit 8
  reversible rotors (thrust ``k_f Ω|Ω|``, reaction torque ``k_m Ω|Ω|``, speeds clipped to
  ``[-omega_max, omega_max]``; physically impossible for fixed-pitch rotors, "as in the paper"
  runs only), bit 16 the body's reaction to rotor acceleration ``s_i J_r dΩ_i/dt`` about z_B
  (the motor torque that spins rotor i up acts on the body too; lagged motors only, an
  instantaneous motor has no finite dΩ/dt), bit 32 per-vehicle mass and k_r (``BODYV``)
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "rhs_batch",
    "step_serial",
    "step_parallel",
    "prepare_state",
    "NP",
    "NR",
    "INSTANT",
    "SATURATE",
    "GYRO",
    "REVERSIBLE",
    "ROTOR_ACCEL",
    "BODY",
    "LANES",
    "NRMAX",
    "NFMAX",
]

# indices in the scalar parameter vector ``sp``
_MASS, _G, _FTAU, _FMIN, _FMAX, _DV = range(6)
NP = 6
# columns of the rotor table ``rot`` (n_rotors, NR)
_RX, _RY, _RZ, _SPIN, _KF, _KM, _OMIN, _OMAX, _TAU, _RMAX, _JR = range(11)
NR = 11
# bits of ``flags``
INSTANT, SATURATE, GYRO, REVERSIBLE, ROTOR_ACCEL, BODY = 1, 2, 4, 8, 16, 32


#: vehicles per chunk. A chunk is one flat lane-minor buffer (:func:`_scratch`): row ``k``
#: holds entry ``k`` of every vehicle, at ``F[k * LANES + l]``, so the loops over vehicles
#: are straight loops, and since the row offsets are compile-time constants LLVM sees that
#: the rows cannot overlap and turns the rigid-body, rotor and stage-sum loops into SIMD (a
#: buffer of runtime-strided rows needs a runtime overlap check per pair of rows, and the
#: rigid-body loop had too many to be vectorised). Per vehicle the arithmetic and its order
#: are those of the scalar formulas (no fastmath), so results do not depend on the chunking
#: or on N. 64 lanes: the RK4 step measured 1.9-2.2x the former kernel's speed, against
#: 1.35-1.45x with 16, 1.8-2.0x with 32 and 2.0-2.2x with 128 (N = 1000 Crazyflies and
#: N = 100 Bebop 2s, the two kernels interleaved in one process).
LANES = 64
#: most rotors and flaps the buffer layout holds (:class:`~workbench.dynamics.Model` checks)
NRMAX = 16
NFMAX = 2
_NX = 13 + NRMAX + NFMAX
_NU = NRMAX + NFMAX
# row offsets in a chunk buffer: the state, a stage's input, a stage's derivative, the RK4
# sum of the stage derivatives, the inputs, the Env rows (wind force, wind velocity, external
# torque), rotor effectiveness, inertia scale, mass and k_r, the accumulators
_RX = 0
_RXS = _NX
_RK = 2 * _NX
_RA = 3 * _NX
_RU = 4 * _NX
_RE = _RU + _NU
_REFF = _RE + 9
_RISC = _REFF + NRMAX
_RBV = _RISC + 1
_RACC = _RBV + 4
_NROWS = _RACC + 8


@numba.njit(cache=True, fastmath=False, inline="always")
def _clip(v, lo, hi):
    return min(max(v, lo), hi)


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _row(F, k):
    """Row ``k`` of a chunk buffer (a view)."""
    return F[k * LANES : (k + 1) * LANES]


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _deriv(F, m, sp, J, body, rot, nf, flags):
    """xdot of the first ``m`` lanes of the chunk buffer ``F``: reads the stage input (rows
    ``_RXS``), the inputs, the Env rows, effectiveness, inertia scale and each vehicle's mass
    and k_r (:func:`_load` fills them); writes rows ``_RK``; rows ``_RACC`` are scratch."""
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    gyro = (flags & 4) != 0
    rev = (flags & 8) != 0
    racc = (flags & 16) != 0
    nr = rot.shape[0]
    g = sp[_G]
    W = LANES
    fs = _row(F, _RACC)
    tx = _row(F, _RACC + 1)
    ty = _row(F, _RACC + 2)
    tz = _row(F, _RACC + 3)
    hz = _row(F, _RACC + 4)
    fbx = _row(F, _RACC + 5)
    fby = _row(F, _RACC + 6)
    fbz = _row(F, _RACC + 7)
    for l in range(m):
        fs[l] = 0.0
        tx[l] = 0.0
        ty[l] = 0.0
        tz[l] = 0.0
        hz[l] = 0.0
    # --- rotors: effective speeds and motor lag
    a_fs = np.uint64(_RACC * W)
    a_tx = np.uint64((_RACC + 1) * W)
    a_ty = np.uint64((_RACC + 2) * W)
    a_tz = np.uint64((_RACC + 3) * W)
    a_hz = np.uint64((_RACC + 4) * W)
    for i in range(nr):
        hi = rot[i, _OMAX]
        lo = -hi if rev else rot[i, _OMIN]
        tau = rot[i, _TAU]
        rm = rot[i, _RMAX]
        kf = rot[i, _KF]
        spin = rot[i, _SPIN]
        km = rot[i, _KM]
        rx = rot[i, _RX]
        ry = rot[i, _RY]
        sjr = spin * rot[i, _JR]
        lag = not (instant or tau == 0.0)
        # reaction to the rotor's acceleration: the rotor spins about -s_i z_B, the motor
        # torque J_r dΩ/dt that speeds it up pushes the body the other way, +s_i J_r dΩ/dt
        react = racc and lag and sjr != 0.0
        # unsigned offsets and lane index: numba adds no negative-index wraparound (a select
        # LLVM cannot see through), so the loop vectorises
        xo = np.uint64((_RXS + 13 + i) * W)
        uo = np.uint64((_RU + i) * W)
        eo = np.uint64((_REFF + i) * W)
        oo = np.uint64((_RK + 13 + i) * W)
        for l in range(np.uint64(m)):
            c = F[uo + l]
            e = F[eo + l]
            if saturate:
                c = _clip(c, lo, hi)
            if e == 0.0:
                c = 0.0
            if lag:
                w = F[xo + l]
                d = (c - w) / tau
                if saturate:
                    d = _clip(d, -rm, rm)
                F[oo + l] = d
                if react:
                    F[a_tz + l] += sjr * d
            else:
                w = c
                F[oo + l] = 0.0
            w2 = w * abs(w) if rev else w * w
            f = e * kf * w2
            F[a_fs + l] += f
            if nf == 0:
                F[a_tx + l] += ry * f
                F[a_ty + l] -= rx * f
            F[a_tz + l] += e * spin * km * w2
            F[a_hz + l] -= sjr * w
    # --- body force
    if nf == 0:
        for l in range(m):
            fbx[l] = 0.0
            fby[l] = 0.0
            fbz[l] = fs[l]
    else:
        finst = instant or sp[_FTAU] == 0.0
        for l in range(m):
            a1 = 0.0
            a2 = 0.0
            for j in range(2):
                if saturate:
                    c = _clip(F[(_RU + nr + j) * W + l], sp[_FMIN], sp[_FMAX])
                else:
                    c = F[(_RU + nr + j) * W + l]
                if finst:
                    a = c
                    F[(_RK + 13 + nr + j) * W + l] = 0.0
                else:
                    a = F[(_RXS + 13 + nr + j) * W + l]
                    F[(_RK + 13 + nr + j) * W + l] = (c - a) / sp[_FTAU]
                if j == 0:
                    a1 = a
                else:
                    a2 = a
            c1 = np.cos(a1)
            s1 = np.sin(a1)
            c2 = np.cos(a2)
            s2 = np.sin(a2)
            nrm = np.sqrt(c1 * c1 * s2 * s2 + c2 * c2)
            fbx[l] = -fs[l] * c1 * s2 / nrm
            fby[l] = -fs[l] * s1 * c2 / nrm
            fbz[l] = fs[l] * c1 * c2 / nrm
            # the vectored force acts d_V below the origin: (0, 0, -d_V) x F_B
            tx[l] += sp[_DV] * fby[l]
            ty[l] -= sp[_DV] * fbx[l]
    c0 = body[1, 0]
    c1_ = body[1, 1]
    c2_ = body[1, 2]
    drag = c0 != 0.0 or c1_ != 0.0 or c2_ != 0.0
    J00, J01, J02 = J[0, 0, 0], J[0, 0, 1], J[0, 0, 2]
    J10, J11, J12 = J[0, 1, 0], J[0, 1, 1], J[0, 1, 2]
    J20, J21, J22 = J[0, 2, 0], J[0, 2, 1], J[0, 2, 2]
    I00, I01, I02 = J[1, 0, 0], J[1, 0, 1], J[1, 0, 2]
    I10, I11, I12 = J[1, 1, 0], J[1, 1, 1], J[1, 1, 2]
    I20, I21, I22 = J[1, 2, 0], J[1, 2, 1], J[1, 2, 2]
    # every row below at a constant offset of the one buffer: a loop LLVM vectorises
    for l in range(m):
        qw = F[(_RXS + 6) * W + l]
        qx = F[(_RXS + 7) * W + l]
        qy = F[(_RXS + 8) * W + l]
        qz = F[(_RXS + 9) * W + l]
        p = F[(_RXS + 10) * W + l]
        q = F[(_RXS + 11) * W + l]
        r = F[(_RXS + 12) * W + l]
        bx = F[(_RACC + 5) * W + l]
        by = F[(_RACC + 6) * W + l]
        bz = F[(_RACC + 7) * W + l]
        mass_ = F[_RBV * W + l]  # this vehicle's mass and rotational drag
        kr0 = F[(_RBV + 1) * W + l]
        kr1 = F[(_RBV + 2) * W + l]
        kr2 = F[(_RBV + 3) * W + l]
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
        vx = F[(_RXS + 3) * W + l]
        vy = F[(_RXS + 4) * W + l]
        vz = F[(_RXS + 5) * W + l]
        # translational drag in body axes, on the velocity relative to the air
        if drag:
            vrx = vx - F[(_RE + 3) * W + l]
            vry = vy - F[(_RE + 4) * W + l]
            vrz = vz - F[(_RE + 5) * W + l]
            bx -= c0 * (R00 * vrx + R10 * vry + R20 * vrz)
            by -= c1_ * (R01 * vrx + R11 * vry + R21 * vrz)
            bz -= c2_ * (R02 * vrx + R12 * vry + R22 * vrz)
        F[_RK * W + l] = vx
        F[(_RK + 1) * W + l] = vy
        F[(_RK + 2) * W + l] = vz
        F[(_RK + 3) * W + l] = (R00 * bx + R01 * by + R02 * bz + F[_RE * W + l]) / mass_
        F[(_RK + 4) * W + l] = (R10 * bx + R11 * by + R12 * bz + F[(_RE + 1) * W + l]) / mass_
        F[(_RK + 5) * W + l] = (R20 * bx + R21 * by + R22 * bz + F[(_RE + 2) * W + l]) / mass_ - g
        # --- attitude kinematics q' = q (x) (0, w) / 2
        F[(_RK + 6) * W + l] = -0.5 * (qx * p + qy * q + qz * r)
        F[(_RK + 7) * W + l] = 0.5 * (qw * p + qy * r - qz * q)
        F[(_RK + 8) * W + l] = 0.5 * (qw * q + qz * p - qx * r)
        F[(_RK + 9) * W + l] = 0.5 * (qw * r + qx * q - qy * p)
        # --- rotational dynamics  J w' = tau - w x J w - k_r w - w x h + tau_ext
        s = F[_RISC * W + l]
        Jp = s * (J00 * p + J01 * q + J02 * r)
        Jq = s * (J10 * p + J11 * q + J12 * r)
        Jr = s * (J20 * p + J21 * q + J22 * r)
        mx = F[(_RACC + 1) * W + l] - (q * Jr - r * Jq) - kr0 * p + F[(_RE + 6) * W + l]
        my = F[(_RACC + 2) * W + l] - (r * Jp - p * Jr) - kr1 * q + F[(_RE + 7) * W + l]
        mz = F[(_RACC + 3) * W + l] - (p * Jq - q * Jp) - kr2 * r + F[(_RE + 8) * W + l]
        if gyro:
            # -w x (0, 0, hz)
            h = F[(_RACC + 4) * W + l]
            mx -= q * h
            my += p * h
        F[(_RK + 10) * W + l] = (I00 * mx + I01 * my + I02 * mz) / s
        F[(_RK + 11) * W + l] = (I10 * mx + I11 * my + I12 * mz) / s
        F[(_RK + 12) * W + l] = (I20 * mx + I21 * my + I22 * mz) / s


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _prepare(F, m, sp, rot, nf, flags):
    # instantaneous actuators follow the (clipped) command; lost rotors are forced to zero
    # (on the state, rows _RX)
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    rev = (flags & 8) != 0
    nr = rot.shape[0]
    for i in range(nr):
        inst = instant or rot[i, _TAU] == 0.0
        hi = rot[i, _OMAX]
        lo = -hi if rev else rot[i, _OMIN]
        xi = _row(F, _RX + 13 + i)
        ui = _row(F, _RU + i)
        ei = _row(F, _REFF + i)
        for l in range(m):
            if ei[l] == 0.0:
                xi[l] = 0.0
            elif inst:
                if saturate:
                    xi[l] = _clip(ui[l], lo, hi)
                else:
                    xi[l] = ui[l]
    if nf > 0 and (instant or sp[_FTAU] == 0.0):
        for j in range(nf):
            xj = _row(F, _RX + 13 + nr + j)
            uj = _row(F, _RU + nr + j)
            for l in range(m):
                if saturate:
                    xj[l] = _clip(uj[l], sp[_FMIN], sp[_FMAX])
                else:
                    xj[l] = uj[l]


@numba.njit(cache=True, fastmath=False)
def _scratch():
    """One chunk buffer (:data:`LANES` lanes of every row)."""
    return np.empty(_NROWS * LANES)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, F, r0):
    """Transpose vehicles c0 .. c0 + m - 1 into the chunk buffer: the states into rows from
    ``r0``, the inputs and Env rows into theirs (mass and k_r from ``BODYV`` with bit 32 of
    ``flags``, else the model's)."""
    pv = (flags & 32) != 0
    nx = X.shape[1]
    nu = U.shape[1]
    nr = EFF.shape[1]
    W = LANES
    for l in range(m):
        v = c0 + l
        for j in range(nx):
            F[(r0 + j) * W + l] = X[v, j]
        for j in range(nu):
            F[(_RU + j) * W + l] = U[v, j]
        for k in range(3):
            for j in range(3):
                F[(_RE + 3 * k + j) * W + l] = E3[v, k, j]
        for j in range(nr):
            F[(_REFF + j) * W + l] = EFF[v, j]
        F[_RISC * W + l] = ISCALE[v]
        if pv:
            for j in range(4):
                F[(_RBV + j) * W + l] = BODYV[v, j]
        else:
            F[_RBV * W + l] = sp[_MASS]
            for j in range(3):
                F[(_RBV + 1 + j) * W + l] = body[0, j]


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _store(F, r0, out, c0, m):
    """Rows ``r0 ..`` of the first ``m`` lanes back into vehicles c0 .. of ``out`` (N, nx)."""
    nx = out.shape[1]
    for l in range(m):
        for j in range(nx):
            out[c0 + l, j] = F[(r0 + j) * LANES + l]


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def rhs_batch(X, U, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags):
    """xdot for a batch: ``X`` (N, nx), ``U`` (N, nu) -> (N, nx)."""
    n, nx = X.shape
    out = np.empty((n, nx))
    F = _scratch()
    for c0 in range(0, n, LANES):
        m = min(LANES, n - c0)
        _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, F, _RXS)
        _deriv(F, m, sp, J, body, rot, nf, flags)
        _store(F, _RK, out, c0, m)
    return out


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def prepare_state(X, U, sp, rot, nf, EFF, flags):
    """Copy of ``X`` with instantaneous actuators at their command and lost rotors at zero."""
    n, nx = X.shape
    out = np.empty((n, nx))
    F = _scratch()
    E3 = np.zeros((n, 3, 3))
    ISC = np.ones(n)
    for c0 in range(0, n, LANES):
        m = min(LANES, n - c0)
        _load(X, U, E3, EFF, ISC, np.zeros((1, 4)), 0, sp, np.zeros((2, 3)), c0, m, F, _RX)
        _prepare(F, m, sp, rot, nf, flags)
        _store(F, _RX, out, c0, m)
    return out


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _step_chunk(X, U, out, c0, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags, F):
    """RK4 of vehicles c0 .. c0 + LANES - 1 (or to the end), written into ``out``.

    Per step: k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + dt/2 k2), k4 = f(x + dt k3) and
    x += dt/6 (((k1 + 2 k2) + 2 k3) + k4), the sum built stage by stage in rows ``_RA`` in
    that order."""
    n, nx = X.shape
    m = min(LANES, n - c0)
    W = LANES
    _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, F, _RX)
    h2 = 0.5 * dt
    h6 = dt / 6.0
    # rows j of the state, stage input, derivative and sum lie constant distances apart:
    # the loops over lanes need no overlap checks and vectorise
    for _ in range(nsteps):
        _prepare(F, m, sp, rot, nf, flags)
        for j in range(nx):
            o = j * W
            for l in range(m):
                F[_RXS * W + o + l] = F[_RX * W + o + l]
        _deriv(F, m, sp, J, body, rot, nf, flags)
        for j in range(nx):
            o = j * W
            for l in range(m):
                k = F[_RK * W + o + l]
                F[_RA * W + o + l] = k
                F[_RXS * W + o + l] = F[_RX * W + o + l] + h2 * k
        _deriv(F, m, sp, J, body, rot, nf, flags)
        for j in range(nx):
            o = j * W
            for l in range(m):
                k = F[_RK * W + o + l]
                F[_RA * W + o + l] = F[_RA * W + o + l] + 2.0 * k
                F[_RXS * W + o + l] = F[_RX * W + o + l] + h2 * k
        _deriv(F, m, sp, J, body, rot, nf, flags)
        for j in range(nx):
            o = j * W
            for l in range(m):
                k = F[_RK * W + o + l]
                F[_RA * W + o + l] = F[_RA * W + o + l] + 2.0 * k
                F[_RXS * W + o + l] = F[_RX * W + o + l] + dt * k
        _deriv(F, m, sp, J, body, rot, nf, flags)
        for j in range(nx):
            o = j * W
            for l in range(m):
                F[_RX * W + o + l] += h6 * (F[_RA * W + o + l] + F[_RK * W + o + l])
    _prepare(F, m, sp, rot, nf, flags)
    _store(F, _RX, out, c0, m)


@numba.njit(cache=True, fastmath=False, nogil=True)
def step_serial(X, U, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags):
    """``nsteps`` RK4 steps of size ``dt`` with ``U`` held; returns the new (N, nx) state.

    Public as :data:`workbench.dynamics.step_kernel`, for compiled loops that advance a batch
    themselves (:mod:`workbench.sim._fused`); the arguments after ``nsteps`` are
    :meth:`Model.kernel_arguments(env) <workbench.dynamics.Model.kernel_arguments>`.

    Parameters
    ----------
    X : (N, nx) C-contiguous float array
    U : (N, nu) C-contiguous float array, held over the steps
    dt : float, s
    nsteps : int, at least 1
    sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags
        The packed model and Env (module docstring).

    Returns
    -------
    (N, nx) array, a new one (``X`` is not written)

    Examples
    --------
    Two Crazyflies at hover stay there, and 100 steps with the input held are 100 single
    steps, bit for bit.

    >>> import numpy as np
    >>> from workbench.dynamics import Model, step_kernel
    >>> from workbench.vehicles import load
    >>> m = Model(load("crazyflie21"))
    >>> x, u = m.hover_state(2), m.hover_input(2)
    >>> args = m.kernel_arguments(m.env(2))
    >>> x100 = step_kernel(x, u, 1e-3, 100, *args)
    >>> float(abs(x100 - x).max()) < 1e-12
    True
    >>> x1 = x
    >>> for _ in range(100):
    ...     x1 = step_kernel(x1, u, 1e-3, 1, *args)
    >>> bool(np.array_equal(x1, x100))
    True
    """
    n, nx = X.shape
    out = np.empty((n, nx))
    F = _scratch()
    for c0 in range(0, n, LANES):
        _step_chunk(
            X, U, out, c0, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags, F
        )
    return out


@numba.njit(cache=True, fastmath=False, parallel=True)
def step_parallel(X, U, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags):
    """As :func:`step_serial`, chunks of vehicles spread over threads (``numba.prange``)."""
    n, nx = X.shape
    out = np.empty((n, nx))
    nchunks = (n + LANES - 1) // LANES
    for c in numba.prange(nchunks):
        F = _scratch()
        _step_chunk(
            X, U, out, c * LANES, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags, F
        )
    return out
