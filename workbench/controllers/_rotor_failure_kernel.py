"""Numba kernel of :class:`~workbench.controllers.rotor_failure.RotorFailureController`.

One call updates a batch of vehicles in place: measurement (quaternion → ZYX Euler angles of
the normalised quaternion), the discrete K in negative feedback on the scaled error, the
feedback-linearising law (``"rates"`` or ``"exact"``), the altitude loop, the allocation to
the three remaining rotors with clipping, the force-rate limit and the conversion to speeds.
Every constant matrix is prepared once by the controller; the kernel follows the order of the
NumPy reference path (``RotorFailureController._update_reference``) so both agree to round-off.
"""

from __future__ import annotations

import math

import numba
import numpy as np

LAW_RATES = 0
LAW_EXACT = 1
CLIP_PRIORITY = 0
CLIP_NAIVE = 1
CLIP_NONE = 2


@numba.njit(cache=True, error_model="numpy", nogil=True)
def rotor_failure_kernel(
    X,
    r3,
    zref,
    xk,
    zint,
    Fprev,
    has_prev,
    out,
    r_bar,
    ys,
    us,
    scaled,
    Ad,
    Bd,
    Cd,
    Dd,
    law,
    Ti,
    Iner,
    Jlin,
    Axi,
    Bxi,
    tau_bar,
    k_r,
    h_gyro,
    altitude,
    kp,
    kd,
    ki,
    m,
    g,
    rate_hz,
    alt_dir,
    u_bar,
    Ginv,
    rem,
    clipping,
    o,
    pa,
    pb,
    Gp_inv,
    f_max,
    step,
    failed,
    k_f,
):
    n = X.shape[0]
    E = np.empty((3, n))
    PT = np.empty((2, n))
    for i in range(n):
        # reduced state [phi, theta, p, q, r - r_bar]
        qw, qx, qy, qz = X[i, 6], X[i, 7], X[i, 8], X[i, 9]
        nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw /= nq
        qx /= nq
        qy /= nq
        qz /= nq
        phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        s = 2.0 * (qw * qy - qz * qx)
        s = min(1.0, max(-1.0, s))
        PT[0, i] = phi
        PT[1, i] = math.asin(s)
        # K on the (scaled) error
        E[0, i] = r3[i, 0] - phi
        E[1, i] = r3[i, 1] - PT[1, i]
        E[2, i] = r3[i, 2] - (X[i, 12] - r_bar)
        if scaled:
            for j in range(3):
                E[j, i] = E[j, i] / ys[j]
    VS = _k_update(xk, E, Ad, Bd, Cd, Dd)
    v = np.empty(3)
    du = np.empty(3)
    w = np.empty(3)
    Iw = np.empty(3)
    c = np.empty(3)
    need = np.empty(3)
    acc = np.empty(3)
    xi = np.empty(5)
    F = np.empty(4)
    ua = np.empty(3)
    for i in range(n):
        phi, the = PT[0, i], PT[1, i]
        p, q = X[i, 10], X[i, 11]
        dr = X[i, 12] - r_bar
        r = dr + r_bar  # as the reference path rebuilds it from the reduced state
        vs = VS[:, i]
        for j in range(3):
            v[j] = vs[j] * us[j] if scaled else vs[j]
        # feedback-linearising law
        w[0] = p
        w[1] = q
        w[2] = dr + r_bar
        for j in range(3):
            Iw[j] = Iner[j, 0] * w[0] + Iner[j, 1] * w[1] + Iner[j, 2] * w[2]
        c[0] = w[1] * Iw[2] - w[2] * Iw[1]
        c[1] = w[2] * Iw[0] - w[0] * Iw[2]
        c[2] = w[0] * Iw[1] - w[1] * Iw[0]
        if law == LAW_RATES:
            dw0, dw1, dw2 = w[0], w[1], w[2] - r_bar
            for j in range(3):
                need[j] = c[j] - (Jlin[j, 0] * dw0 + Jlin[j, 1] * dw1 + Jlin[j, 2] * dw2)
            for j in range(3):
                du[j] = v[j] + (Ti[j, 0] * need[0] + Ti[j, 1] * need[1] + Ti[j, 2] * need[2])
        else:
            sf = math.sin(phi)
            cf = math.cos(phi)
            tt = math.tan(the)
            cth = math.cos(the)
            xi[0] = phi
            xi[1] = the
            xi[2] = p + (q * sf + r * cf) * tt
            xi[3] = q * cf - r * sf
            xi[4] = dr
            phid, thd = xi[2], xi[3]
            h0 = (q * cf - r * sf) * phid * tt + (q * sf + r * cf) * thd / cth**2
            h1 = -(q * sf + r * cf) * phid
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            for k in range(5):
                a0 += xi[k] * Axi[0, k]
                a1 += xi[k] * Axi[1, k]
                a2 += xi[k] * Axi[2, k]
            b0 = 0.0
            b1 = 0.0
            b2 = 0.0
            for k in range(3):
                b0 += v[k] * Bxi[0, k]
                b1 += v[k] * Bxi[1, k]
                b2 += v[k] * Bxi[2, k]
            acc[0] = a0 + b0 - h0
            acc[1] = a1 + b1 - h1
            acc[2] = a2 + b2
            # N^-1(x) acc
            wd0 = acc[0] + (-sf / cf * tt) * acc[1] + (-tt / cf) * acc[2]
            wd1 = (1.0 / cf) * acc[1] + (sf / cf) * acc[2]
            wd2 = acc[2]
            for j in range(3):
                need[j] = (
                    wd0 * Iner[j, 0]
                    + wd1 * Iner[j, 1]
                    + wd2 * Iner[j, 2]
                    + c[j]
                    + w[j] * k_r[j]
                    - tau_bar[j]
                )
            need[0] -= h_gyro * q
            need[1] -= -h_gyro * p
            for j in range(3):
                du[j] = need[0] * Ti[j, 0] + need[1] * Ti[j, 1] + need[2] * Ti[j, 2]
        # altitude loop around m g with tilt compensation
        if altitude:
            ez = X[i, 2] - zref[i]
            az = -kp * ez - kd * X[i, 5] - ki * zint[i]
            zint[i] = zint[i] + ez / rate_hz
            tilt = math.cos(phi) * math.cos(the)
            tilt = min(1.0, max(0.2, tilt))
            du_alt = m * (g + az) / tilt - m * g
            for j in range(3):
                du[j] += du_alt * alt_dir[j]
        # allocation to the remaining rotors
        for j in range(3):
            ua[j] = u_bar[j] + du[j]
        for j in range(4):
            F[j] = 0.0
        for j in range(3):
            F[rem[j]] = Ginv[j, 0] * ua[0] + Ginv[j, 1] * ua[1] + Ginv[j, 2] * ua[2]
        if clipping == CLIP_PRIORITY and F[o] < 0.0:
            F[pa] = Gp_inv[0, 0] * ua[0] + Gp_inv[0, 1] * ua[1]
            F[pb] = Gp_inv[1, 0] * ua[0] + Gp_inv[1, 1] * ua[1]
            F[o] = 0.0
        for j in range(4):
            if clipping == CLIP_NONE:
                F[j] = min(F[j], f_max[j])
            else:
                F[j] = min(max(F[j], 0.0), f_max[j])
        if has_prev:
            for j in range(4):
                F[j] = min(max(F[j], Fprev[i, j] - step), Fprev[i, j] + step)
        F[failed] = 0.0
        for j in range(4):
            Fprev[i, j] = F[j]
            if clipping == CLIP_NONE:
                a = math.sqrt(abs(F[j]) / k_f[j])
                out[i, j] = a if F[j] > 0.0 else (-a if F[j] < 0.0 else 0.0)
            else:
                out[i, j] = math.sqrt(F[j] / k_f[j])
        for j in range(4, out.shape[1]):
            out[i, j] = 0.0


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _k_update(xk, E, Ad, Bd, Cd, Dd):
    """The discrete K of every vehicle at once: returns ``v = Cd xk + Dd e`` (3, N) and
    sets ``xk`` (N, nk) to ``Ad xk + Bd e``; ``E`` (3, N) holds the errors e.

    Each entry is its sum over k in order from 0.0, the state part plus the input part, as
    in the reference path; the vehicles are the inner loop, so the sums of different
    vehicles run side by side instead of one addition chain after another: the same
    operations, the same bits.
    """
    n, nk = xk.shape
    XT = np.ascontiguousarray(xk.T)
    VS = np.empty((3, n))
    a = np.empty(n)
    b = np.empty(n)
    for j in range(3):
        _dot_rows(Cd[j], XT, a)
        _dot_rows(Dd[j], E, b)
        for i in range(n):
            VS[j, i] = a[i] + b[i]
    for j in range(nk):
        _dot_rows(Ad[j], XT, a)
        _dot_rows(Bd[j], E, b)
        for i in range(n):
            xk[i, j] = a[i] + b[i]
    return VS


@numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _dot_rows(coef, rows, out):
    """``out[i] = sum_k coef[k] rows[k, i]``, the terms added in order of k from 0.0."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for k in range(coef.shape[0]):
        ck = coef[k]
        rk = rows[k]
        for i in range(out.shape[0]):
            out[i] += rk[i] * ck


def gyro_linearisation(inertia, r_bar):
    """J_lin = [ω̄]× I − [I ω̄]× at ω̄ = (0, 0, r̄): the linear part of ω × Iω removed by the
    ``"rates"`` law."""

    def skew(a):
        x, y, z = a
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])

    wbar = np.array([0.0, 0.0, r_bar])
    return skew(wbar) @ inertia - skew(inertia @ wbar)
