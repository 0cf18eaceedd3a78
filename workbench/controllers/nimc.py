"""Nonlinear internal-model control (NIMC) of the Bebop 2 SIL study, and its nested saturation.

Silano, Oppido, Iannelli, "Software-in-the-loop simulation for improving flight control
system design: a quadrotor case study" (docs/studies/bebop2_sil.md). Frame z up, ZYX angles.

Position (9), q ∈ {x, y, z}: ``u_q = m (α_q/μ_q ė_q − β_q/μ_q² e_q)``, ``α_q = 1 − β_q``,
``e_q = q_r − q``, ``ė_q = −q̇`` (derivative on the measured velocity).  Nested
saturation (14)–(15): ``u_q = m U_q σ((K_q1/U_q) ė_q + ½ σ((K_q2/U_q) ė_q + (K_q1 K_q2/U_q) e_q))``
with ``K_q1 = 1/μ_q``, ``K_q2 = −2 β_q/μ_q`` and ``σ(s) = sgn(s) min(|s|, 1)``; unsaturated it
is (9).  Thrust and reference angles exactly as the released code, without a sign check:
``u_T = √(u_x² + u_y² + (u_z + m g)²)``, ``θ_r = atan((u_x cψ_r + u_y sψ_r)/(u_z + m g))``,
``φ_r = atan(cθ_r (u_x sψ_r − u_y cψ_r)/(u_z + m g))``, clipped to Table II
(±30°, 0 ≤ u_T ≤ 18.6 N).  Attitude (10): the same PD on ``e_η = η_r − η``,
``ė_η = −η̇`` (Euler rates from the body rates) with the cross terms that cancel the
gyroscopic products.  Allocation: the mixer inverse (6) with naive clipping or Algorithm 1.

Besides the controller, the module has the closed-form tools the study checks against the
paper: :func:`constraint_check` ((13a)–(13c)), :func:`attitude_spectral_radius` (the sampled
attitude loop behind the motor lag) and :func:`vertical_check` (the 1-D u_z < −m g runaway).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ModelError, SpecError
from .pd import fill_reference11

__all__ = [
    "TABLE_III",
    "TABLE_IV",
    "RETUNED",
    "NIMCController",
    "pd_law",
    "nested_law",
    "constraint_check",
    "ConstraintRow",
    "attitude_spectral_radius",
    "attitude_loop_matrix",
    "vertical_check",
    "VerticalCheck",
    "euler_rates",
    "attitude_torques",
]

#: Table III: μ and β of x, y, z, φ, θ, ψ (μ_x = 1, not the printed 0.08).
TABLE_III = {
    "mu": (1.0, 1.0, 1.0, 0.09, 0.26, 0.05),
    "beta": (-26.4259, -26.3627, -27.2277, -14.8134, -16.1561, -14.3431),
}
#: Table IV: U_x, U_y, U_z (m/s²) and ε_c (deg).
TABLE_IV = {"U": (1.181, 1.181, 4.667), "eps_c_deg": 18.0}
#: The inner gains retuned with cost (16) in the released code (μ, β of φ, θ, ψ).
RETUNED = {"mu": (0.0544, 0.0543, 0.44), "beta": (-1.7514, -1.7513, -14.3431)}


def _sat(s):
    return np.clip(s, -1.0, 1.0)


def pd_law(e, edot, mu, beta, scale):
    """The internal-model PD (9)/(10) without cross terms: ``scale (α/μ ė − β/μ² e)``.

    Parameters
    ----------
    e, edot : array
        Error (m or rad) and its derivative (m/s or rad/s), broadcast together.
    mu : array, s
        μ > 0 (closed-loop pole at −1/μ).
    beta : array, 1
        β < 0 (closed-loop pole at β/μ).
    scale : array
        m (kg) for the position loop, I (kg m²) for the attitude loop.

    Returns
    -------
    array
        Force (N) or torque (N m).
    """
    mu = np.asarray(mu, float)
    beta = np.asarray(beta, float)
    return scale * ((1.0 - beta) / mu * edot - beta / mu**2 * e)


def nested_law(e, edot, mu, beta, U, m):
    """The nested saturation (14) with the gains (15), force in N (the factor m restored).

    Parameters
    ----------
    e, edot : array, m and m/s
    mu, beta : array
        The NIMC gains of the axis (μ in s, β < 0).
    U : array, m/s²
        The bound: ``|u| ≤ m U``.
    m : float, kg

    Returns
    -------
    array, N
    """
    mu = np.asarray(mu, float)
    beta = np.asarray(beta, float)
    U = np.asarray(U, float)
    k1 = 1.0 / mu
    k2 = -2.0 * beta / mu
    return m * U * _sat(k1 / U * edot + 0.5 * _sat(k2 / U * edot + k1 * k2 / U * e))


def euler_rates(euler, omega):
    """ZYX Euler-angle rates η̇ = T(η) ω (rad/s) from body rates ω, both (N, 3)."""
    phi, the = euler[:, 0], euler[:, 1]
    sp, cp = np.sin(phi), np.cos(phi)
    ct = np.cos(the)
    ct = np.where(np.abs(ct) < 1e-6, 1e-6, ct)
    tt = np.sin(the) / ct
    p, q, r = omega[:, 0], omega[:, 1], omega[:, 2]
    return np.column_stack([p + sp * tt * q + cp * tt * r, cp * q - sp * r, (sp * q + cp * r) / ct])


def _euler(qt):
    w, x, y, z = qt[:, 0], qt[:, 1], qt[:, 2], qt[:, 3]
    nq = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / nq, x / nq, y / nq, z / nq
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    the = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([phi, the, psi])


def _gains(value, n, name):
    a = np.asarray(value, float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6 or a.shape[0] not in (1, n):
        raise SpecError(name, f"expected shape (6,) or ({n}, 6), got {np.shape(value)}")
    return np.broadcast_to(a, (n, 6)).copy()


class NIMCController:
    """The Bebop 2 NIMC, two-rate: attitude every call, position every ``position_every`` calls.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (mass, inertia, g, thrust cap, mixer (6)).
    mu, beta : (6,) or (N, 6) arrays
        μ (s) and β of x, y, z, φ, θ, ψ; one row per vehicle lets one simulation fly N
        candidate gain sets (the tuning stage does).  Default: Table III.
    law : {"pd", "nested"}
        Position law (9) or the nested saturation (14).
    U : (3,) array, m/s²
        Table IV bounds of (14).
    rate_hz : float
        Attitude-loop rate (200 Hz in the paper).
    position_every : int
        The position loop runs every this many attitude samples (2: 100 Hz).
    tilt_max : float, rad
        Table II limit on φ_r and θ_r (30°).
    clipping : {"naive", "compensate"}
        The mixer's rotor-speed clipping: each rotor alone, or Algorithm 1.

    Notes
    -----
    At ideal fidelity the simulator calls :meth:`at_rate` with the physics rate: the copy
    runs *both* loops at every call (the continuous-time MIL model), so the position loop is
    no longer held.  The mixer's clipping and the Table II limits are part of the control
    software and stay on at every fidelity.

    :attr:`probe` records, at every position sample, u_z (N) and whether the thrust hit the
    cap; at every call whether a rotor was clipped.  Copies made by :meth:`at_rate` share
    it, so after a flight it holds that flight's record.
    """

    def __init__(
        self,
        vehicle,
        mu=TABLE_III["mu"],
        beta=TABLE_III["beta"],
        *,
        law: str = "pd",
        U=TABLE_IV["U"],
        rate_hz: float = 200.0,
        position_every: int = 2,
        tilt_max: float = math.radians(30.0),
        clipping: str = "naive",
    ):
        from ..dynamics import Mixer

        if law not in ("pd", "nested"):
            raise SpecError("law", f"expected 'pd' or 'nested', got {law!r}")
        if clipping not in ("naive", "compensate"):
            raise SpecError("clipping", f"expected 'naive' or 'compensate', got {clipping!r}")
        if not (isinstance(position_every, int) and position_every >= 1):
            raise SpecError("position_every", f"expected an integer >= 1, got {position_every!r}")
        if vehicle.n_rotors != 4:
            raise ModelError(
                f"NIMCController: needs a quadrotor, {vehicle.name} has {vehicle.n_rotors}"
            )
        self.vehicle = vehicle
        self.m = float(vehicle.mass)
        self.g = float(vehicle.g)
        self.J = np.diag(np.asarray(vehicle.inertia, float)).copy()
        self.law = law
        self.U = np.asarray(U, float)
        if self.U.shape != (3,) or np.any(self.U <= 0):
            raise SpecError("U", f"expected three positive bounds, got {U!r}")
        self.mu0, self.beta0 = mu, beta
        for name, v in (("mu", mu), ("beta", beta)):
            a = np.asarray(v, float)
            if a.shape[-1:] != (6,):
                raise SpecError(name, f"expected 6 values (x, y, z, φ, θ, ψ), got {np.shape(v)}")
        if np.any(np.asarray(mu, float) <= 0) or np.any(np.asarray(beta, float) >= 0):
            raise SpecError("mu/beta", "NIMC needs μ > 0 and β < 0 on every axis")
        self.rate_hz = float(rate_hz)
        self.position_every = position_every
        self.tilt_max = float(tilt_max)
        self.clipping = clipping
        self.mixer = Mixer(vehicle)
        self.thrust_cap = vehicle.thrust_cap if vehicle.thrust_cap is not None else math.inf
        self.probe = {
            "u_z": [],
            "t_pos": [],
            "cap": [],
            "clip": [],
            "t_att": [],
            "e_att2": [],
            "tau2": [],
            "dtau": [],
            "spread": [],
        }
        self._n = 0

    def at_rate(self, hz: float) -> NIMCController:
        """A copy at ``hz`` running both loops every call (the MIL model); shares :attr:`probe`."""
        c = copy.copy(self)
        c.rate_hz = float(hz)
        c.position_every = 1
        return c

    def reset(self, n: int) -> None:
        """Start a batch of ``n`` vehicles: hover set points, empty probe."""
        self._n = int(n)
        self.mu = _gains(self.mu0, n, "mu")
        self.beta = _gains(self.beta0, n, "beta")
        self._k = 0
        self._ang_r = np.zeros((n, 3))
        self._tau = np.zeros((n, 3))
        self._r = np.zeros((n, 11))
        self._uT = np.full(n, self.m * self.g)
        self.last_uz = np.zeros(n)
        for v in self.probe.values():
            v.clear()

    def position_loop(self, y, r):
        """u_x, u_y, u_z (N, 3), N, from positions and velocities (9) or (14)."""
        e = r[:, 0:3] - y[:, 0:3]
        ed = -y[:, 3:6]
        if self.law == "pd":
            return pd_law(e, ed, self.mu[:, :3], self.beta[:, :3], self.m)
        return nested_law(e, ed, self.mu[:, :3], self.beta[:, :3], self.U[None, :], self.m)

    def update(self, t: float, y, ref) -> np.ndarray:
        """Rotor-speed commands (N, 4), rad/s.

        Parameters
        ----------
        t : float, s
        y : (N, nx) array
            Simulator states (layout of :mod:`workbench.protocols`).
        ref : None or (N, 3), (N, 4) or (N, 11) array
            Position (m), and yaw ψ_r (rad) at column 3 or 9.
        """
        X = np.asarray(y, float)
        n = X.shape[0]
        if n != self._n:
            raise ModelError(f"update: y has {n} rows, the controller was reset for {self._n}")
        r = fill_reference11(ref, self._r)
        psi_r = r[:, 9]
        m, g = self.m, self.g
        if self._k % self.position_every == 0:
            u = self.position_loop(X, r)
            ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
            den = uz + m * g
            den = np.where(den == 0.0, 1e-12, den)  # as released: no sign check
            sp, cp = np.sin(psi_r), np.cos(psi_r)
            the_r = np.arctan((ux * cp + uy * sp) / den)
            phi_r = np.arctan(np.cos(the_r) * (ux * sp - uy * cp) / den)
            uT = np.sqrt(ux**2 + uy**2 + (uz + m * g) ** 2)
            self.probe["u_z"].append(uz.copy())
            self.probe["t_pos"].append(float(t))
            self.probe["cap"].append(uT > self.thrust_cap)
            self._uT = np.minimum(uT, self.thrust_cap)
            self._ang_r[:, 0] = np.clip(phi_r, -self.tilt_max, self.tilt_max)
            self._ang_r[:, 1] = np.clip(the_r, -self.tilt_max, self.tilt_max)
            self._ang_r[:, 2] = psi_r
            self.last_uz = uz
        self._k += 1
        tau = self._tau
        e2 = np.empty(n)
        _attitude_kernel(X, self._ang_r, self.mu, self.beta, self.J, tau, e2)
        W = np.empty((n, 4))
        W[:, 0] = self._uT
        W[:, 1:] = tau
        w = W @ self.mixer.M_pinv.T
        self.probe["clip"].append(np.any((w < 0.0) | (w > self.mixer.omega_max**2), axis=1))
        self.probe["t_att"].append(float(t))
        self.probe["e_att2"].append(e2)
        self.probe["tau2"].append(np.sum(tau * tau, axis=1))
        self.last_wrench = W
        om = self.mixer.allocate(W, self.clipping)
        if self.clipping == "compensate":
            # Algorithm 1 can keep the torques only when the spread of the squared speeds
            # fits between the limits; elsewhere its final clip changes them
            got = (om * om) @ self.mixer.M.T
            fits = np.ptp(w, axis=1) <= self.mixer.omega_max.min() ** 2
            dt = np.max(np.abs(got[:, 1:] - tau), axis=1)
            self.probe["dtau"].append(np.where(fits, dt, 0.0))
            self.probe["spread"].append(~fits)
        return om

    def record(self) -> dict:
        """The probe as arrays.

        ``t_pos (K,)`` s and, per vehicle, ``u_z (N, K)`` N and ``cap (N, K)`` (u_T above the
        cap) at the position samples; ``t_att (L,)`` s and ``clip (N, L)`` (a rotor outside
        its limits before clipping), ``e_att2 (N, L)`` rad² (‖e_η‖²), ``tau2 (N, L)`` (N m)²
        (‖u_η‖²) at the attitude samples; with Algorithm 1 also ``dtau (N, L)`` N m (largest
        torque change made by the clipping where the squared speeds' spread fits in
        [0, Ω_max²]) and ``spread (N, L)`` (it does not).
        """
        out = {}
        for key in ("u_z", "cap", "clip", "e_att2", "tau2", "dtau", "spread"):
            v = self.probe[key]
            out[key] = np.array(v).T if v else np.zeros((self._n, 0))
        out["t_pos"] = np.array(self.probe["t_pos"])
        out["t_att"] = np.array(self.probe["t_att"])
        return out


def attitude_torques(X, ang_r, mu, beta, J):
    """The attitude law (10) with its cross terms, in numpy (the reference of the kernel).

    Parameters
    ----------
    X : (N, nx) array
        Simulator states (quaternion at 6:10, body rates at 10:13).
    ang_r : (N, 3) array, rad
        φ_r, θ_r, ψ_r.
    mu, beta : (N, 6) arrays
        Gains of x, y, z, φ, θ, ψ (columns 3:6 are used).
    J : (3,) array, kg m²

    Returns
    -------
    tau : (N, 3) array, N m
    e2 : (N,) array, rad²
        ‖e_η‖² (ψ error wrapped to (−π, π]).
    """
    eta = _euler(X[:, 6:10])
    e = ang_r - eta
    e[:, 2] = np.angle(np.exp(1j * e[:, 2]))
    ed = -euler_rates(eta, X[:, 10:13])
    m_, b_ = mu[:, 3:], beta[:, 3:]
    tau = pd_law(e, ed, m_, b_, J[None, :])
    Jx, Jy, Jz = J
    tau[:, 0] -= (e[:, 1] * e[:, 2]) / (m_[:, 1] * m_[:, 2]) * (Jy - Jz)
    tau[:, 1] -= (e[:, 0] * e[:, 2]) / (m_[:, 0] * m_[:, 2]) * (Jz - Jx)
    tau[:, 2] -= (e[:, 0] * e[:, 1]) / (m_[:, 0] * m_[:, 1]) * (Jx - Jy)
    return tau, np.sum(e * e, axis=1)


@numba.njit(cache=True, error_model="numpy")
def _attitude_kernel(X, ang_r, mu, beta, J, tau, e2):  # pragma: no cover - compiled
    """:func:`attitude_torques` row by row, into ``tau`` (N, 3) and ``e2`` (N,)."""
    e = np.empty(3)
    ed = np.empty(3)
    for i in range(X.shape[0]):
        w, x, y, z = X[i, 6], X[i, 7], X[i, 8], X[i, 9]
        nq = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nq, x / nq, y / nq, z / nq
        phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        the = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
        psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        sp, cp = math.sin(phi), math.cos(phi)
        ct = math.cos(the)
        if abs(ct) < 1e-6:
            ct = 1e-6
        tt = math.sin(the) / ct
        p, q, r = X[i, 10], X[i, 11], X[i, 12]
        ed[0] = -(p + sp * tt * q + cp * tt * r)
        ed[1] = -(cp * q - sp * r)
        ed[2] = -((sp * q + cp * r) / ct)
        e[0] = ang_r[i, 0] - phi
        e[1] = ang_r[i, 1] - the
        d = ang_r[i, 2] - psi
        e[2] = math.atan2(math.sin(d), math.cos(d))
        s2 = 0.0
        for k in range(3):
            mk, bk = mu[i, 3 + k], beta[i, 3 + k]
            tau[i, k] = J[k] * ((1.0 - bk) / mk * ed[k] - bk / (mk * mk) * e[k])
            s2 += e[k] * e[k]
        e2[i] = s2
        mp, mt, ms = mu[i, 3], mu[i, 4], mu[i, 5]
        tau[i, 0] -= e[1] * e[2] / (mt * ms) * (J[1] - J[2])
        tau[i, 1] -= e[0] * e[2] / (mp * ms) * (J[2] - J[0])
        tau[i, 2] -= e[0] * e[1] / (mp * mt) * (J[0] - J[1])


# ----------------------------------------------------------------- (13) constraint checker


@dataclass(frozen=True)
class ConstraintRow:
    """One inequality of (13) with its numbers."""

    name: str
    lhs: float
    rhs: float
    unit: str
    relation: str
    verdict: bool
    explanation: str


def constraint_check(U, eps_c_deg, m, g, u_T_max) -> tuple:
    """The constraints (13a)–(13c) on the bounds of the nested saturation (factor m in 13c).

    Parameters
    ----------
    U : (3,) array, m/s²
        U_x, U_y, U_z.
    eps_c_deg : float, deg
        The largest tilt ε_c the bounds must keep.
    m : float, kg
    g : float, m/s²
    u_T_max : float, N

    Returns
    -------
    tuple of ConstraintRow
        (13a) U_z < g; (13b) U_x² + U_y² ≤ (g − U_z)² tan² ε_c;
        (13c) m √(U_x² + U_y² + (U_z + g)²) ≤ u_T,max.
    """
    ux, uy, uz = (float(v) for v in U)
    te = math.tan(math.radians(eps_c_deg))
    rows = []
    rows.append(
        ConstraintRow(
            "(13a) U_z < g", uz, g, "m/s²", "<", uz < g, f"U_z = {uz:.4g} < g = {g:.4g} m/s²"
        )
    )
    lhs = ux**2 + uy**2
    rhs = (g - uz) ** 2 * te**2
    rows.append(
        ConstraintRow(
            "(13b) U_x² + U_y² ≤ (g − U_z)² tan² ε_c",
            lhs,
            rhs,
            "m²/s⁴",
            "<=",
            lhs <= rhs,
            f"{ux:.4g}² + {uy:.4g}² = {lhs:.6g} ≤ ({g:.4g} − {uz:.4g})² tan² {eps_c_deg:g}° = "
            f"{rhs:.6g} (the largest tilt is {math.degrees(math.atan(math.sqrt(lhs) / (g - uz))):.2f}°)"
            if uz < g
            else f"U_z ≥ g: no tilt bound ({lhs:.6g} against {rhs:.6g})",
        )
    )
    acc = math.sqrt(ux**2 + uy**2 + (uz + g) ** 2)
    rows.append(
        ConstraintRow(
            "(13c) m √(U_x² + U_y² + (U_z + g)²) ≤ u_T,max",
            m * acc,
            float(u_T_max),
            "N",
            "<=",
            m * acc <= u_T_max,
            f"{m:g} kg × {acc:.5g} m/s² = {m * acc:.4g} N ≤ {u_T_max:g} N "
            f"({100 * m * acc / u_T_max:.0f} % of the limit; printed without m, the check would "
            f"compare m/s² with N)",
        )
    )
    return tuple(rows)


# ----------------------------------------------------------------- sampled attitude loop


def attitude_loop_matrix(mu, beta, *, tau_m=0.0125, ts=0.005, delay=False) -> np.ndarray:
    """The closed-loop transition matrix of one sampled attitude axis.

    ``I·angle¨ = torque``, ``T_m ṫorque + torque = u`` held over ``ts`` (ZOH), with
    ``u = I(−β/μ² e + α/μ ė)``, ``e = −angle``, ``ė = −rate`` (the inertia cancels).  States
    [angle, rate, torque/I] and, with ``delay``, the held command of the previous sample.

    Parameters
    ----------
    mu : float, s
    beta : float
    tau_m : float, s
        Torque (motor) lag.
    ts : float, s
        Sample time.
    delay : bool
        One-sample computation delay.

    Returns
    -------
    (3, 3) or (4, 4) array
    """
    from scipy.linalg import expm

    if not (mu > 0 and tau_m > 0 and ts > 0):
        raise SpecError("mu/tau_m/ts", f"expected positive values, got {mu!r}, {tau_m!r}, {ts!r}")
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau_m]])
    B = np.array([[0.0], [0.0], [1.0 / tau_m]])
    M = expm(np.block([[A, B], [np.zeros((1, 4))]]) * ts)
    Ad, Bd = M[:3, :3], M[:3, 3:]
    K = np.array([[beta / mu**2, -(1.0 - beta) / mu, 0.0]])
    if not delay:
        return Ad + Bd @ K
    return np.block([[Ad, Bd], [K, np.zeros((1, 1))]])


def attitude_spectral_radius(mu, beta, *, tau_m=0.0125, ts=0.005, delay=False) -> float:
    """Spectral radius ρ of :func:`attitude_loop_matrix` (ρ < 1: the sampled loop is stable).

    Examples
    --------
    Table III φ at 200 Hz behind the 12.5 ms motor lag (docs/studies/bebop2_sil.md):

    >>> round(attitude_spectral_radius(0.09, -14.8134), 3)
    0.947
    >>> round(attitude_spectral_radius(0.09, -14.8134, delay=True), 3)
    1.05
    """
    return float(
        np.max(
            np.abs(
                np.linalg.eigvals(attitude_loop_matrix(mu, beta, tau_m=tau_m, ts=ts, delay=delay))
            )
        )
    )


# ----------------------------------------------------------------- 1-D vertical check


@dataclass(frozen=True)
class VerticalCheck:
    """The 1-D vertical loop from an upward velocity: min u_z (N), max |z| (m), runaway."""

    law: str
    zdot0: float
    min_u_z: float
    max_abs_z: float
    runaway: bool
    t: np.ndarray
    z: np.ndarray
    u_z: np.ndarray


def vertical_check(
    law: str,
    zdot0: float,
    *,
    mu=1.0,
    beta=-27.2277,
    U=4.667,
    m=0.5,
    g=9.81,
    tau_m=0.0125,
    thrust_max=18.6,
    rate_hz=100.0,
    physics_hz=1000.0,
    duration=3.0,
    delay=False,
) -> VerticalCheck:
    """The vertical loop alone: ``m z̈ = T − m g``, thrust lag, thrust clip, sampled law, ZOH.

    At each sample ``u_z = law(e = −z, ė = −ż)``, the thrust command is the implemented
    inversion ``u_T = √((u_z + m g)²) = |u_z + m g|`` clipped to [0, thrust_max], and the
    thrust follows it through ``τ_m Ṫ + T = u_T``.  RK4 at ``physics_hz`` from z = 0,
    ż = zdot0, T = m g.

    Parameters
    ----------
    law : {"pd", "nested"}
    zdot0 : float, m/s
    mu, beta, U : float
        Gains of the z axis (s, 1, m/s²).
    m, g, tau_m, thrust_max : float
        kg, m/s², s, N.
    rate_hz, physics_hz, duration : float
        Hz, Hz, s.
    delay : bool
        One-sample computation delay.

    Returns
    -------
    VerticalCheck
        ``runaway`` is ``max |z| > 100 m``.
    """
    if law not in ("pd", "nested"):
        raise SpecError("law", f"expected 'pd' or 'nested', got {law!r}")
    dt = 1.0 / physics_hz
    k = int(round(physics_hz / rate_hz))
    n = int(round(duration * physics_hz))
    z, zd, T = 0.0, float(zdot0), m * g
    uT = pend = m * g
    ts, zs, uzs = [], [], []
    zmax = 0.0
    umin = math.inf

    def f(s, u):
        return np.array([s[1], s[2] / m - g, (u - s[2]) / tau_m])

    for i in range(n):
        if i % k == 0:
            if law == "pd":
                uz = float(pd_law(-z, -zd, mu, beta, m))
            else:
                uz = float(nested_law(-z, -zd, mu, beta, U, m))
            umin = min(umin, uz)
            cmd = min(abs(uz + m * g), thrust_max)
            if delay:
                uT, pend = pend, cmd
            else:
                uT = cmd
            ts.append(i * dt)
            zs.append(z)
            uzs.append(uz)
        s = np.array([z, zd, T])
        k1 = f(s, uT)
        k2 = f(s + 0.5 * dt * k1, uT)
        k3 = f(s + 0.5 * dt * k2, uT)
        k4 = f(s + dt * k3, uT)
        z, zd, T = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        zmax = max(zmax, abs(z))
    return VerticalCheck(
        law, float(zdot0), umin, zmax, zmax > 100.0, np.array(ts), np.array(zs), np.array(uzs)
    )
