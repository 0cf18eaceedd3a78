"""Cascaded PD position/attitude controller for quadrotors (Crazyflie study, eqs. 6–9; see
docs/studies/crazyflie_wind_and_rotor_failure.md, cascaded PD).

Outer loop (6): ``r̈_des = r̈_T − K_d (ṙ − ṙ_T) − K_p (r − r_T)``.
Desired attitude (Mellinger–Kumar): ``φ_des = (r̈₁ sψ_T − r̈₂ cψ_T)/g``,
``θ_des = (r̈₁ cψ_T + r̈₂ sψ_T)/g``, ``ψ_des = ψ_T``.
Thrust (8): ``u₁ = m (g + r̈₃_des)``.
Inner loop (9): ``τ = I [−k_p,φ(φ − φ_des) − k_d,φ p; −k_p,θ(θ − θ_des) − k_d,θ q;
−k_p,ψ(ψ − ψ_des) − k_d,ψ(r − ψ̇_T)]`` (optionally ``+ ω × Iω``).
Allocation: the rotor speeds solve ``[u₁, τ] = B Ω²`` with
``B = [k_f; y_i k_f; −x_i k_f; s_i k_m]`` (least squares for more than four
rotors); negative squares are set to zero (a rotor cannot push down).

The Euler angles are ZYX, computed from the measured quaternion; to first
order about hover they equal the paper's Z-X-Y angles, which is all (6)–(9)
use.
"""

from __future__ import annotations

import copy
import math

import numba
import numpy as np

from ..dynamics.allocation import effectiveness
from ..errors import ModelError, SpecError
from ._compiled import CompiledUpdate

__all__ = ["CascadedPD", "allocation_matrix", "fill_reference11"]


def fill_reference11(ref, out: np.ndarray) -> np.ndarray:
    """Write a reference as the full (N, 11) [position, velocity, acceleration, ψ, ψ̇] into ``out``.

    ``ref`` is None (all zero), (N, 3) positions, (N, 4) positions and yaw, or (N, 11).

    Raises
    ------
    SpecError
        Another shape.
    """
    n = out.shape[0]
    out[:] = 0.0
    if ref is None:
        return out
    ref = np.asarray(ref, dtype=float)
    if ref.ndim != 2 or ref.shape[0] != n or ref.shape[1] not in (3, 4, 11):
        raise SpecError(
            "ref", f"expected shape (N, 3), (N, 4) or (N, 11) with N = {n}, got {ref.shape}"
        )
    if ref.shape[1] == 11:
        out[:] = ref
    else:
        out[:, :3] = ref[:, :3]
        if ref.shape[1] == 4:
            out[:, 9] = ref[:, 3]
    return out


def allocation_matrix(vehicle) -> np.ndarray:
    """(4, n_rotors) map from squared rotor speeds to ``[thrust N, τ_x, τ_y, τ_z N m]``.

    The dynamics room's :func:`workbench.dynamics.allocation.effectiveness` of the
    vehicle's nominal rotors (the matrix its :class:`~workbench.dynamics.Mixer` inverts).

    Parameters
    ----------
    vehicle : Vehicle
        Its ``rotors`` (positions, spin directions, k_f, k_m) are read.

    Returns
    -------
    (4, n_rotors) array
        Row 0: thrust per ω², N s²; rows 1–3: body torques per ω², N m s².

    Examples
    --------
    >>> from workbench.vehicles import load
    >>> B = allocation_matrix(load("crazyflie21"))
    >>> float(B[0].sum() * 1788.6**2 / 9.81)   # four rotors at hover speed carry 30 g
    0.0300...
    """
    return effectiveness(vehicle.rotors)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _pd_kernel(y, ref, nref, out, m, g, J, kp, kd, kpa, kda, Minv, gyro):
    n = y.shape[0]
    nr = Minv.shape[0]
    tmp = np.zeros(9 + nr)
    rt = tmp[0:3]
    vt = tmp[3:6]
    at = tmp[6:9]
    w2 = tmp[9:]
    for i in range(n):
        psit = 0.0
        psidt = 0.0
        for j in range(3):
            rt[j] = 0.0
            vt[j] = 0.0
            at[j] = 0.0
        if nref >= 3:
            for j in range(3):
                rt[j] = ref[i, j]
        if nref == 4:
            psit = ref[i, 3]
        elif nref == 11:
            for j in range(3):
                vt[j] = ref[i, 3 + j]
                at[j] = ref[i, 6 + j]
            psit = ref[i, 9]
            psidt = ref[i, 10]
        # (6) desired acceleration
        a0 = at[0] - kd[0] * (y[i, 3] - vt[0]) - kp[0] * (y[i, 0] - rt[0])
        a1 = at[1] - kd[1] * (y[i, 4] - vt[1]) - kp[1] * (y[i, 1] - rt[1])
        a2 = at[2] - kd[2] * (y[i, 5] - vt[2]) - kp[2] * (y[i, 2] - rt[2])
        # desired attitude (Mellinger-Kumar, small angles)
        sp = math.sin(psit)
        cp = math.cos(psit)
        phid = (a0 * sp - a1 * cp) / g
        thed = (a0 * cp + a1 * sp) / g
        # measured ZYX Euler angles
        qw, qx, qy, qz = y[i, 6], y[i, 7], y[i, 8], y[i, 9]
        phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        s = 2.0 * (qw * qy - qz * qx)
        s = min(1.0, max(-1.0, s))
        the = math.asin(s)
        psi = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        epsi = psi - psit
        epsi = (epsi + math.pi) % (2.0 * math.pi) - math.pi
        p, q, r = y[i, 10], y[i, 11], y[i, 12]
        # (8) thrust, (9) torques
        T = m * (g + a2)
        al0 = -kpa[0] * (phi - phid) - kda[0] * p
        al1 = -kpa[1] * (the - thed) - kda[1] * q
        al2 = -kpa[2] * epsi - kda[2] * (r - psidt)
        t0 = J[0, 0] * al0 + J[0, 1] * al1 + J[0, 2] * al2
        t1 = J[1, 0] * al0 + J[1, 1] * al1 + J[1, 2] * al2
        t2 = J[2, 0] * al0 + J[2, 1] * al1 + J[2, 2] * al2
        if gyro:
            h0 = J[0, 0] * p + J[0, 1] * q + J[0, 2] * r
            h1 = J[1, 0] * p + J[1, 1] * q + J[1, 2] * r
            h2 = J[2, 0] * p + J[2, 1] * q + J[2, 2] * r
            t0 += q * h2 - r * h1
            t1 += r * h0 - p * h2
            t2 += p * h1 - q * h0
        for k in range(nr):
            w2[k] = Minv[k, 0] * T + Minv[k, 1] * t0 + Minv[k, 2] * t1 + Minv[k, 3] * t2
            out[i, k] = math.sqrt(w2[k]) if w2[k] > 0.0 else 0.0


def _gains(value, name):
    a = np.array(value, dtype=float)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise SpecError(f"CascadedPD.{name}", f"expected a number or 3 numbers >= 0, got {value!r}")
    return a


class CascadedPD:
    """Cascaded PD position/attitude controller (Crazyflie study, eqs. 6–9).

    Implements the controller protocol :class:`workbench.protocols.Controller`.

    Parameters
    ----------
    vehicle : Vehicle
        A multirotor without flaps (mass, inertia, g and rotor geometry are used).
    kp_pos, kd_pos : float or (3,)
        Outer-loop gains K_p (1/s²) and K_d (1/s) per world axis.
    kp_att, kd_att : float or (3,)
        Inner-loop gains k_p (1/s²) and k_d (1/s) for roll, pitch, yaw; the
        torque is I times the PD angular acceleration.
    rate_hz : float, default 500
        Update rate.
    gyro_compensation : bool, default False
        Add ``ω × Iω`` to the torque (the option of (9)).

    Notes
    -----
    ``update(t, y, ref)`` takes y (N, nx) in the state layout and ref as
    (N, 3) positions ``r_T`` m, (N, 4) ``[r_T, ψ_T]``, or (N, 11)
    ``[r_T, ṙ_T, r̈_T, ψ_T, ψ̇_T]``; ``None`` holds the origin with ψ = 0.
    It returns the rotor-speed commands (N, n_rotors), rad/s. The law is
    static, so ``at_rate`` only changes ``rate_hz``.

    The closed loop linearised at hover (ψ = 0) is, per horizontal axis,
    ``ẍ = g θ``, ``θ̈ = −k_p,θ (θ − θ_des) − k_d,θ θ̇`` with
    ``θ_des = −(K_d ẋ + K_p (x − x_T))/g`` (and ``φ`` for −y), and
    ``z̈ = −K_d z ż − K_p z (z − z_T)`` vertically.

    Examples
    --------
    The default gains leave a constant force F a static position error F/(m k_p).

    >>> import workbench as wb
    >>> pd = wb.controllers.CascadedPD(wb.vehicles.load("crazyflie21"))
    >>> pd.rate_hz, [float(k) for k in pd.kp_pos]
    (500.0, [4.0, 4.0, 6.0])
    """

    def __init__(
        self,
        vehicle,
        *,
        kp_pos=(4.0, 4.0, 6.0),
        kd_pos=(3.0, 3.0, 4.0),
        kp_att=(625.0, 625.0, 64.0),
        kd_att=(35.0, 35.0, 12.8),
        rate_hz=500.0,
        gyro_compensation=False,
    ):
        if getattr(vehicle, "flaps", None) is not None:
            raise ModelError(
                f"CascadedPD: vehicle {vehicle.name!r} has flaps; expected a plain multirotor"
            )
        self.vehicle = vehicle
        self.kp_pos = _gains(kp_pos, "kp_pos")
        self.kd_pos = _gains(kd_pos, "kd_pos")
        self.kp_att = _gains(kp_att, "kp_att")
        self.kd_att = _gains(kd_att, "kd_att")
        try:
            self.rate_hz = float(rate_hz)
        except (TypeError, ValueError):
            raise SpecError(
                "CascadedPD.rate_hz", f"expected a positive number of Hz, got {rate_hz!r}"
            ) from None
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise SpecError(
                "CascadedPD.rate_hz", f"expected a positive number of Hz, got {rate_hz!r}"
            )
        self.gyro_compensation = bool(gyro_compensation)
        B = allocation_matrix(vehicle)
        if np.linalg.matrix_rank(B) < 4:
            raise ModelError(f"CascadedPD: the allocation matrix of {vehicle.name!r} has rank < 4")
        self._Minv = np.ascontiguousarray(np.linalg.pinv(B))
        self._J = np.ascontiguousarray(np.asarray(vehicle.inertia, dtype=float))
        self._m = float(vehicle.mass)
        self._g = float(vehicle.g)
        self.n_rotors = len(vehicle.rotors)
        self._out = np.zeros((0, self.n_rotors))
        self._zref = np.zeros((0, 0))

    def at_rate(self, hz: float) -> CascadedPD:
        """A copy running at ``hz`` (the law is static, nothing else changes)."""
        c = copy.copy(self)
        c.rate_hz = float(hz)
        c._out = np.zeros((0, self.n_rotors))
        return c

    def reset(self, n: int) -> None:
        """Prepare for a batch of n vehicles."""
        self._out = np.zeros((int(n), self.n_rotors))
        self._zref = np.zeros((int(n), 3))

    def compiled_update(self, ref):
        """:meth:`update` as a kernel the simulator calls from its own compiled loop, for
        ``ref`` held from now on (:class:`~workbench.controllers.kernels.CompiledUpdate`);
        None before :meth:`reset`, for a ``ref`` :meth:`update` would refuse, or in a
        subclass with its own :meth:`update`."""
        n = self._out.shape[0]
        if type(self).update is not CascadedPD.update or n == 0:
            return None
        R = self._zref if ref is None else np.asarray(ref)
        if R.ndim != 2 or R.shape[0] != n or R.shape[1] not in (3, 4, 11):
            return None
        R = np.array(R, dtype=float, order="C")  # a writable copy: one compiled signature
        return CompiledUpdate("cascaded_pd", (R, R.shape[1], self._out), self._constants())

    def _constants(self) -> tuple:
        """The kernel's arguments after the output array: mass, g, inertia, the four gains,
        the inverse allocation and the gyroscopic compensation flag."""
        return (
            self._m,
            self._g,
            self._J,
            self.kp_pos,
            self.kd_pos,
            self.kp_att,
            self.kd_att,
            self._Minv,
            self.gyro_compensation,
        )

    def update(self, t: float, y: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
        """Rotor-speed commands (N, n_rotors), rad/s, from y (N, nx) and ref."""
        n = y.shape[0]
        if self._out.shape[0] != n:
            raise ModelError(
                f"CascadedPD.update: reset({self._out.shape[0]}) was called, got y for N = {n}"
            )
        if ref is None:
            ref = self._zref
        elif ref.ndim != 2 or ref.shape[0] != n or ref.shape[1] not in (3, 4, 11):
            raise SpecError(
                "ref", f"expected shape (N, 3), (N, 4) or (N, 11) with N = {n}, got {ref.shape}"
            )
        _pd_kernel(y, ref, ref.shape[1], self._out, *self._constants())
        return self._out
