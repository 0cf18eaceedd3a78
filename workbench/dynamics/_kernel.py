"""The numba kernel: one right-hand side, used by both the RK4 stepper and ``Model.rhs``.

Everything the model computes goes through :func:`_deriv`; :func:`rhs_batch` calls it on a
batch, :func:`step_serial` / :func:`step_parallel` integrate it with classical RK4 and the
inputs held over ``nsteps`` steps. One code path, so the Jacobians and the DOP853 reference
see exactly what the simulator integrates.

Vehicles are processed in chunks of :data:`LANES`, transposed into lane-minor scratch
(rows = state entries, columns = vehicles), so every loop over vehicles is a plain loop the
compiler vectorises (SIMD); per vehicle the arithmetic and its order are those of the scalar
formulas (no fastmath), so results do not depend on N or on the chunking.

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
]

# indices in the scalar parameter vector ``sp``
_MASS, _G, _FTAU, _FMIN, _FMAX, _DV = range(6)
NP = 6
# columns of the rotor table ``rot`` (n_rotors, NR)
_RX, _RY, _RZ, _SPIN, _KF, _KM, _OMIN, _OMAX, _TAU, _RMAX, _JR = range(11)
NR = 11
# bits of ``flags``
INSTANT, SATURATE, GYRO, REVERSIBLE, ROTOR_ACCEL, BODY = 1, 2, 4, 8, 16, 32


#: vehicles per chunk. Chunks are stored lane-minor ((rows, LANES), a "structure of arrays")
#: so the loops over vehicles are straight loops the compiler can turn into SIMD; per
#: vehicle the arithmetic and its order are those of the scalar formulas, so results do not
#: depend on the chunking or on N. 32 keeps the six (nx, LANES) RK4 buffers in L1 (measured
#: 6.9e6 vehicle-steps/s at N = 1000, against 5.2e6 with 16 and 5.5e6 with 64).
LANES = 32


@numba.njit(cache=True, fastmath=False, inline="always")
def _clip(v, lo, hi):
    return min(max(v, lo), hi)


@numba.njit(cache=True, fastmath=False)
def _deriv(x, u, out, m, sp, J, body, rot, nf, e3, eff, iscale, bv, flags, acc):
    """xdot of the first ``m`` lanes of a chunk, written into ``out``.

    ``x`` (nx, L), ``u`` (nu, L), ``out`` (nx, L), ``e3`` (9, L) (row 3 k + j: component j of
    the wind force (k = 0), wind velocity (1), external torque (2)), ``eff`` (n_rotors, L),
    ``iscale`` (L,), ``bv`` (4, L) each vehicle's mass and k_r (:func:`_load` fills them),
    ``acc`` (8, L) scratch. Columns are vehicles."""
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    gyro = (flags & 4) != 0
    rev = (flags & 8) != 0
    racc = (flags & 16) != 0
    nr = rot.shape[0]
    g = sp[_G]
    fs = acc[0]
    tx = acc[1]
    ty = acc[2]
    tz = acc[3]
    hz = acc[4]
    fbx = acc[5]
    fby = acc[6]
    fbz = acc[7]
    for l in range(m):
        fs[l] = 0.0
        tx[l] = 0.0
        ty[l] = 0.0
        tz[l] = 0.0
        hz[l] = 0.0
    # --- rotors: effective speeds and motor lag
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
        xi = x[13 + i]
        ui = u[i]
        ei = eff[i]
        oi = out[13 + i]
        for l in range(m):
            c = ui[l]
            if saturate:
                c = _clip(c, lo, hi)
            if ei[l] == 0.0:
                c = 0.0
            if lag:
                w = xi[l]
                d = (c - w) / tau
                if saturate:
                    d = _clip(d, -rm, rm)
                oi[l] = d
                if react:
                    tz[l] += sjr * d
            else:
                w = c
                oi[l] = 0.0
            w2 = w * abs(w) if rev else w * w
            f = ei[l] * kf * w2
            fs[l] += f
            if nf == 0:
                tx[l] += ry * f
                ty[l] -= rx * f
            tz[l] += ei[l] * spin * km * w2
            hz[l] -= sjr * w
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
                    c = _clip(u[nr + j, l], sp[_FMIN], sp[_FMAX])
                else:
                    c = u[nr + j, l]
                if finst:
                    a = c
                    out[13 + nr + j, l] = 0.0
                else:
                    a = x[13 + nr + j, l]
                    out[13 + nr + j, l] = (c - a) / sp[_FTAU]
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
    for l in range(m):
        qw = x[6, l]
        qx = x[7, l]
        qy = x[8, l]
        qz = x[9, l]
        p = x[10, l]
        q = x[11, l]
        r = x[12, l]
        bx = fbx[l]
        by = fby[l]
        bz = fbz[l]
        mass_ = bv[0, l]  # this vehicle's mass and rotational drag
        kr0 = bv[1, l]
        kr1 = bv[2, l]
        kr2 = bv[3, l]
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
        if drag:
            vrx = x[3, l] - e3[3, l]
            vry = x[4, l] - e3[4, l]
            vrz = x[5, l] - e3[5, l]
            bx -= c0 * (R00 * vrx + R10 * vry + R20 * vrz)
            by -= c1_ * (R01 * vrx + R11 * vry + R21 * vrz)
            bz -= c2_ * (R02 * vrx + R12 * vry + R22 * vrz)
        out[0, l] = x[3, l]
        out[1, l] = x[4, l]
        out[2, l] = x[5, l]
        out[3, l] = (R00 * bx + R01 * by + R02 * bz + e3[0, l]) / mass_
        out[4, l] = (R10 * bx + R11 * by + R12 * bz + e3[1, l]) / mass_
        out[5, l] = (R20 * bx + R21 * by + R22 * bz + e3[2, l]) / mass_ - g
        # --- attitude kinematics q' = q (x) (0, w) / 2
        out[6, l] = -0.5 * (qx * p + qy * q + qz * r)
        out[7, l] = 0.5 * (qw * p + qy * r - qz * q)
        out[8, l] = 0.5 * (qw * q + qz * p - qx * r)
        out[9, l] = 0.5 * (qw * r + qx * q - qy * p)
        # --- rotational dynamics  J w' = tau - w x J w - k_r w - w x h + tau_ext
        s = iscale[l]
        Jp = s * (J00 * p + J01 * q + J02 * r)
        Jq = s * (J10 * p + J11 * q + J12 * r)
        Jr = s * (J20 * p + J21 * q + J22 * r)
        mx = tx[l] - (q * Jr - r * Jq) - kr0 * p + e3[6, l]
        my = ty[l] - (r * Jp - p * Jr) - kr1 * q + e3[7, l]
        mz = tz[l] - (p * Jq - q * Jp) - kr2 * r + e3[8, l]
        if gyro:
            # -w x (0, 0, hz)
            mx -= q * hz[l]
            my += p * hz[l]
        out[10, l] = (I00 * mx + I01 * my + I02 * mz) / s
        out[11, l] = (I10 * mx + I11 * my + I12 * mz) / s
        out[12, l] = (I20 * mx + I21 * my + I22 * mz) / s


@numba.njit(cache=True, fastmath=False)
def _prepare(x, u, m, sp, rot, nf, eff, flags):
    # instantaneous actuators follow the (clipped) command; lost rotors are forced to zero
    instant = (flags & 1) != 0
    saturate = (flags & 2) != 0
    rev = (flags & 8) != 0
    nr = rot.shape[0]
    for i in range(nr):
        inst = instant or rot[i, _TAU] == 0.0
        hi = rot[i, _OMAX]
        lo = -hi if rev else rot[i, _OMIN]
        xi = x[13 + i]
        ui = u[i]
        ei = eff[i]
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
            for l in range(m):
                if saturate:
                    x[13 + nr + j, l] = _clip(u[nr + j, l], sp[_FMIN], sp[_FMAX])
                else:
                    x[13 + nr + j, l] = u[nr + j, l]


@numba.njit(cache=True, fastmath=False)
def _scratch(nx, nu, nr, n):
    """Lane-minor scratch of one chunk of L = min(LANES, n) lanes: states/stages (6, nx, L),
    inputs (nu, L), env rows (9 + n_rotors + 1 + 4, L), accumulators (8, L)."""
    L = min(LANES, n)
    return (np.empty((6, nx, L)), np.empty((nu, L)), np.empty((14 + nr, L)), np.empty((8, L)))


@numba.njit(cache=True, fastmath=False)
def _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, xs, us, es):
    """Transpose vehicles c0 .. c0 + m - 1 into the lane-minor chunk buffers (mass and k_r
    from ``BODYV`` with bit 32 of ``flags``, else the model's)."""
    pv = (flags & 32) != 0
    nx = X.shape[1]
    nu = U.shape[1]
    nr = EFF.shape[1]
    for l in range(m):
        v = c0 + l
        for j in range(nx):
            xs[j, l] = X[v, j]
        for j in range(nu):
            us[j, l] = U[v, j]
        for k in range(3):
            for j in range(3):
                es[3 * k + j, l] = E3[v, k, j]
        for j in range(nr):
            es[9 + j, l] = EFF[v, j]
        es[9 + nr, l] = ISCALE[v]
        if pv:
            for j in range(4):
                es[10 + nr + j, l] = BODYV[v, j]
        else:
            es[10 + nr, l] = sp[_MASS]
            for j in range(3):
                es[11 + nr + j, l] = body[0, j]


@numba.njit(cache=True, fastmath=False)
def rhs_batch(X, U, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags):
    """xdot for a batch: ``X`` (N, nx), ``U`` (N, nu) -> (N, nx)."""
    n, nx = X.shape
    nr = rot.shape[0]
    out = np.empty((n, nx))
    ws, us, es, acc = _scratch(nx, U.shape[1], nr, n)
    xs = ws[0]
    ks = ws[1]
    for c0 in range(0, n, LANES):
        m = min(LANES, n - c0)
        _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, xs, us, es)
        _deriv(
            xs,
            us,
            ks,
            m,
            sp,
            J,
            body,
            rot,
            nf,
            es[0:9],
            es[9 : 9 + nr],
            es[9 + nr],
            es[10 + nr : 14 + nr],
            flags,
            acc,
        )
        for l in range(m):
            for j in range(nx):
                out[c0 + l, j] = ks[j, l]
    return out


@numba.njit(cache=True, fastmath=False)
def prepare_state(X, U, sp, rot, nf, EFF, flags):
    """Copy of ``X`` with instantaneous actuators at their command and lost rotors at zero."""
    n, nx = X.shape
    nr = rot.shape[0]
    out = np.empty((n, nx))
    ws, us, es, acc = _scratch(nx, U.shape[1], nr, n)
    xs = ws[0]
    E3 = np.zeros((n, 3, 3))
    ISC = np.ones(n)
    for c0 in range(0, n, LANES):
        m = min(LANES, n - c0)
        _load(X, U, E3, EFF, ISC, np.zeros((1, 4)), 0, sp, np.zeros((2, 3)), c0, m, xs, us, es)
        _prepare(xs, us, m, sp, rot, nf, es[9 : 9 + nr], flags)
        for l in range(m):
            for j in range(nx):
                out[c0 + l, j] = xs[j, l]
    return out


@numba.njit(cache=True, fastmath=False)
def _step_chunk(
    X, U, out, c0, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags, ws, us, es, acc
):
    """RK4 of vehicles c0 .. c0 + LANES - 1 (or to the end), written into ``out``."""
    n, nx = X.shape
    nr = rot.shape[0]
    m = min(LANES, n - c0)
    _load(X, U, E3, EFF, ISCALE, BODYV, flags, sp, body, c0, m, ws[0], us, es)
    x = ws[0]
    k1 = ws[1]
    k2 = ws[2]
    k3 = ws[3]
    k4 = ws[4]
    xt = ws[5]
    e3 = es[0:9]
    eff = es[9 : 9 + nr]
    isc = es[9 + nr]
    bv = es[10 + nr : 14 + nr]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(nsteps):
        _prepare(x, us, m, sp, rot, nf, eff, flags)
        _deriv(x, us, k1, m, sp, J, body, rot, nf, e3, eff, isc, bv, flags, acc)
        for j in range(nx):
            for l in range(m):
                xt[j, l] = x[j, l] + h2 * k1[j, l]
        _deriv(xt, us, k2, m, sp, J, body, rot, nf, e3, eff, isc, bv, flags, acc)
        for j in range(nx):
            for l in range(m):
                xt[j, l] = x[j, l] + h2 * k2[j, l]
        _deriv(xt, us, k3, m, sp, J, body, rot, nf, e3, eff, isc, bv, flags, acc)
        for j in range(nx):
            for l in range(m):
                xt[j, l] = x[j, l] + dt * k3[j, l]
        _deriv(xt, us, k4, m, sp, J, body, rot, nf, e3, eff, isc, bv, flags, acc)
        for j in range(nx):
            for l in range(m):
                x[j, l] += h6 * (k1[j, l] + 2.0 * k2[j, l] + 2.0 * k3[j, l] + k4[j, l])
    _prepare(x, us, m, sp, rot, nf, eff, flags)
    for l in range(m):
        for j in range(nx):
            out[c0 + l, j] = x[j, l]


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
    ws, us, es, acc = _scratch(nx, U.shape[1], rot.shape[0], n)
    for c0 in range(0, n, LANES):
        _step_chunk(
            X,
            U,
            out,
            c0,
            dt,
            nsteps,
            sp,
            J,
            body,
            rot,
            nf,
            E3,
            EFF,
            ISCALE,
            BODYV,
            flags,
            ws,
            us,
            es,
            acc,
        )
    return out


@numba.njit(cache=True, fastmath=False, parallel=True)
def step_parallel(X, U, dt, nsteps, sp, J, body, rot, nf, E3, EFF, ISCALE, BODYV, flags):
    """As :func:`step_serial`, chunks of vehicles spread over threads (``numba.prange``)."""
    n, nx = X.shape
    out = np.empty((n, nx))
    nchunks = (n + LANES - 1) // LANES
    for c in numba.prange(nchunks):
        ws, us, es, acc = _scratch(nx, U.shape[1], rot.shape[0], n)
        _step_chunk(
            X,
            U,
            out,
            c * LANES,
            dt,
            nsteps,
            sp,
            J,
            body,
            rot,
            nf,
            E3,
            EFF,
            ISCALE,
            BODYV,
            flags,
            ws,
            us,
            es,
            acc,
        )
    return out
