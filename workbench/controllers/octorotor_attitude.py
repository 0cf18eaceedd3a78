"""Attitude controllers of the octorotor study: the PID (16)–(17) and the IT2-FNN law (24)/(27).

Both regulate the ZYX Euler angles η = (φ, θ, ψ) to η_d = (0, 0, ψ_ref) and share the same
altitude hold (16), with the feed-forward m g the paper omits and the tilt compensation
1/(cφ cθ) (docs/studies/octorotor_it2fnn.md, control laws as flown):

* altitude: U1 = (m g + K_p1 e_z + K_d1 ė_z + K_i1 ∫e_z) / (cφ cθ), e_z = z_ref − z;
* PID (17): U_j = K_pj e_j + K_dj ė_j + K_ij ∫e_j, e = η_d − η, ė = η̇_d − T(η) ω;
* IT2-FNN (24): τ = W̆ᵀΦ(e, ė) + K_d ē, ē = ė + Λ e, with the projected adaptive law (27)
  advanced once per controller sample (:class:`workbench.adaptive.IT2FNNLaw`).

The torque command is used as the body torque [U2, U3, U4] (the paper's (23), τ_η = U),
and [U1, U2, U3, U4] is allocated by the vehicle's mixer (minimum-norm squared speeds,
clipped to [Ω_min², Ω_max²]).  Each controller has :meth:`log`, its internal state as named
(N, k) arrays, which the verification stage records along every flight.
"""

from __future__ import annotations

import copy

import numpy as np

from ..adaptive import IT2FNNLaw, paper_networks
from ..dynamics import quat_to_euler
from ..dynamics.allocation import Mixer
from ..errors import ModelError, SpecError

__all__ = ["AttitudePID", "IT2FNNAttitude", "euler_rates", "euler_inertia"]


def euler_rates(eul: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """η̇ = T(η) ω, (5) of the octorotor study.

    Parameters
    ----------
    eul : (N, 3) array, rad
        ZYX Euler angles (φ, θ, ψ).
    omega : (N, 3) array, rad/s
        Body rates (p, q, r).

    Returns
    -------
    (N, 3) array, rad/s

    Examples
    --------
    >>> import numpy as np
    >>> euler_rates(np.zeros((1, 3)), np.array([[0.1, 0.2, 0.3]])).tolist()
    [[0.1, 0.2, 0.3]]
    """
    phi, th = eul[:, 0], eul[:, 1]
    p, q, r = omega[:, 0], omega[:, 1], omega[:, 2]
    sp, cp, tt, ct = np.sin(phi), np.cos(phi), np.tan(th), np.cos(th)
    return np.column_stack([p + sp * tt * q + cp * tt * r, cp * q - sp * r, (sp * q + cp * r) / ct])


def euler_inertia(eul: np.ndarray, inertia) -> np.ndarray:
    """M₂(η) = Wᵀ diag(I) W, (22) of the octorotor study, (N, 3, 3) in kg m².

    Examples
    --------
    >>> import numpy as np
    >>> M = euler_inertia(np.array([[0.3, -0.5, 0.0]]), [0.03, 0.03, 0.05])
    >>> bool(np.isclose(M[0, 1, 1], 0.03 * np.cos(0.3) ** 2 + 0.05 * np.sin(0.3) ** 2))
    True
    """
    phi, th = eul[:, 0], eul[:, 1]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
    n = eul.shape[0]
    W = np.zeros((n, 3, 3))
    W[:, 0, 0] = 1.0
    W[:, 0, 2] = -st
    W[:, 1, 1] = cp
    W[:, 1, 2] = sp * ct
    W[:, 2, 1] = -sp
    W[:, 2, 2] = cp * ct
    inertia = np.asarray(inertia, float)
    Id = np.diag(inertia) if inertia.ndim == 1 else inertia
    return np.einsum("nji,jk,nkl->nil", W, Id, W)


def _vec3(value, name, positive=False):
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v < 0) or (positive and np.any(v <= 0)):
        raise SpecError(
            name, f"expected three finite values {'> 0' if positive else '>= 0'}, got {value!r}"
        )
    return v


class _AttitudeBase:
    """Altitude hold, Euler-angle errors and allocation shared by both attitude laws."""

    def __init__(self, vehicle, *, rate_hz, kp_z, kd_z, ki_z, tilt_max):
        self.vehicle = vehicle
        self.mixer = Mixer(vehicle)
        if self.mixer.flaps is not None:
            raise ModelError(f"{type(self).__name__}: {vehicle.name!r} has flaps; expected rotors")
        self.rate_hz = float(rate_hz)
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise SpecError("rate_hz", f"expected a rate > 0 Hz, got {rate_hz!r}")
        self.kz = np.array([kp_z, kd_z, ki_z], dtype=float)
        if not np.all(np.isfinite(self.kz)) or np.any(self.kz < 0):
            raise SpecError("altitude gains", f"expected three gains >= 0, got {self.kz.tolist()}")
        if not (0 < tilt_max < np.pi / 2):
            raise SpecError("tilt_max", f"expected an angle in (0, π/2) rad, got {tilt_max!r}")
        self.cos_min = float(np.cos(tilt_max))
        self.m, self.g = float(vehicle.mass), float(vehicle.g)
        self.n = 0

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def at_rate(self, hz: float):
        c = copy.copy(self)
        c.rate_hz = float(hz)
        c.reset(0)
        return c

    def reset(self, n: int) -> None:
        self.n = int(n)
        self.z_int = np.zeros(self.n)
        self.e = np.zeros((self.n, 3))
        self.edot = np.zeros((self.n, 3))
        self.tau = np.zeros((self.n, 3))
        self.thrust = np.zeros(self.n)

    def _errors(self, y, ref):
        if y.shape[0] != self.n:
            raise ModelError(
                f"{type(self).__name__}.update: reset({self.n}) was called, got y for "
                f"N = {y.shape[0]}"
            )
        eul = quat_to_euler(y[:, 6:10])
        etad = euler_rates(eul, y[:, 10:13])
        psi_ref = np.zeros(self.n) if ref is None or ref.shape[1] < 11 else ref[:, 9]
        psid_ref = np.zeros(self.n) if ref is None or ref.shape[1] < 11 else ref[:, 10]
        e = -eul
        e[:, 2] = np.angle(np.exp(1j * (psi_ref - eul[:, 2])))
        edot = -etad
        edot[:, 2] += psid_ref
        return eul, e, edot

    def _altitude(self, y, ref, eul):
        z_ref = np.zeros(self.n) if ref is None else ref[:, 2]
        vz_ref = np.zeros(self.n) if ref is None or ref.shape[1] < 11 else ref[:, 5]
        ez = z_ref - y[:, 2]
        u = self.m * self.g + self.kz[0] * ez + self.kz[1] * (vz_ref - y[:, 5])
        u = u + self.kz[2] * self.z_int
        self.z_int += self.dt * ez
        c = np.maximum(np.cos(eul[:, 0]) * np.cos(eul[:, 1]), self.cos_min)
        return np.maximum(u, 0.0) / c

    def update(self, t: float, y: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
        """Rotor-speed commands (N, n_rotors), rad/s.

        ``ref`` is the (N, 11) [position, velocity, acceleration, ψ, ψ̇] reference or None;
        only z, ż, ψ and ψ̇ are used (φ_d = θ_d = 0).
        """
        eul, e, edot = self._errors(y, ref)
        thrust = self._altitude(y, ref, eul)
        tau = self._torque(e, edot, eul)
        self.e, self.edot, self.tau, self.thrust = e, edot, tau, thrust
        wrench = np.column_stack([thrust, tau])
        return self.mixer.allocate(wrench)

    def log(self) -> dict:
        """Internal state as named (N, k) arrays: e and ė (rad, rad/s), τ (N m), U1 (N)."""
        return {
            "e": self.e.copy(),
            "edot": self.edot.copy(),
            "tau": self.tau.copy(),
            "thrust": self.thrust[:, None].copy(),
        }


class AttitudePID(_AttitudeBase):
    """The octorotor study's PID (16)–(17): attitude PID on (φ, θ, ψ) with altitude hold.

    Parameters
    ----------
    vehicle : Vehicle
    kp, kd, ki : (3,) arrays
        Gains on (φ, θ, ψ): N m/rad, N m s/rad, N m/(rad s).
    kp_z, kd_z, ki_z : float
        Altitude gains, N/m, N s/m, N/(m s).
    i_max : float
        Anti-windup: largest |K_i ∫e| per axis, N m.
    rate_hz : float
    tilt_max : float
        The tilt compensation 1/(cφ cθ) is capped at this tilt, rad.

    Examples
    --------
    >>> from workbench.vehicles import load
    >>> c = AttitudePID(load("octorotor"), kp=(3, 3, 1), kd=(0.5, 0.5, 0.4), ki=(6, 6, 1))
    >>> c.reset(2); c.log()["e"].shape
    (2, 3)
    """

    def __init__(
        self,
        vehicle,
        *,
        kp,
        kd,
        ki,
        kp_z=20.0,
        kd_z=12.0,
        ki_z=5.0,
        i_max=0.5,
        rate_hz=50.0,
        tilt_max=1.2,
    ):
        self.kp = _vec3(kp, "kp")
        self.kd = _vec3(kd, "kd")
        self.ki = _vec3(ki, "ki")
        if not (np.isfinite(i_max) and i_max > 0):
            raise SpecError("i_max", f"expected a torque > 0 N m, got {i_max!r}")
        self.i_max = float(i_max)
        super().__init__(
            vehicle, rate_hz=rate_hz, kp_z=kp_z, kd_z=kd_z, ki_z=ki_z, tilt_max=tilt_max
        )
        self.reset(0)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.integral = np.zeros((self.n, 3))

    def _torque(self, e, edot, eul):
        ti = np.clip(self.ki * self.integral, -self.i_max, self.i_max)
        self.integral += self.dt * e
        # anti-windup by clamping: the stored integral never commands more than i_max
        lim = np.where(self.ki > 0, self.i_max / np.where(self.ki > 0, self.ki, 1.0), np.inf)
        self.integral = np.clip(self.integral, -lim, lim)
        return self.kp * e + self.kd * edot + ti

    def log(self) -> dict:
        out = super().log()
        out["integral"] = self.integral.copy()
        return out


class IT2FNNAttitude(_AttitudeBase):
    """The octorotor study's IT2-FNN law (24) with the projected adaptive law (27).

    Parameters
    ----------
    vehicle : Vehicle
    k : float
        Adaptation gain, (N m)² s per rad² … (weights per second per unit Φ ē).
    Kd : (3,) array
        Diagonal of K_d, N m s/rad.
    Lam : (3,) array
        Diagonal of Λ, 1/s.
    M : (3,) array or None
        Ball radii of the projection, N m; None: ‖w_i(0)‖ (the paper's Γ_i).
    clamp : bool
        Radial clamp after each Euler step of the projection (False only to show the bound
        is then lost).
    output_scale : float
        Multiplier on the paper's consequent weights, N m per table unit.
    psi_group : {1, 2}
        Consequent group the yaw network copies.
    residual : {"ebar", "paper"}
        r_i = ē_i, or (M_η ē)_i with M_η = M₂ at hover (diag I).
    kp_z, kd_z, ki_z, rate_hz, tilt_max
        As for :class:`AttitudePID`.

    Examples
    --------
    >>> from workbench.vehicles import load
    >>> c = IT2FNNAttitude(load("octorotor"), k=1.0, Kd=(0.5, 0.5, 0.4), Lam=(5, 5, 2))

    With ``bound="initial"`` the projection radius of each network is the norm of its
    initial weights (θ: the paper's group-1 consequents):

    >>> import numpy as np
    >>> from workbench.adaptive import paper_networks
    >>> n = paper_networks()["theta"]
    >>> c.reset(3); c.log()["w_theta"].shape, round(float(c.M[1]), 4)
    ((3, 6), 8.5724)
    >>> bool(np.isclose(c.M[1], np.linalg.norm(np.r_[n.w_left0, n.w_right0])))
    True
    """

    def __init__(
        self,
        vehicle,
        *,
        k,
        Kd,
        Lam,
        M=None,
        clamp=True,
        output_scale=1.0,
        psi_group=2,
        residual="ebar",
        kp_z=20.0,
        kd_z=12.0,
        ki_z=5.0,
        rate_hz=50.0,
        tilt_max=1.2,
    ):
        super().__init__(
            vehicle, rate_hz=rate_hz, kp_z=kp_z, kd_z=kd_z, ki_z=ki_z, tilt_max=tilt_max
        )
        if not (np.isfinite(output_scale) and output_scale > 0):
            raise SpecError("output_scale", f"expected a factor > 0, got {output_scale!r}")
        nets = paper_networks(psi_group=psi_group)
        self.channels = ("phi", "theta", "psi")
        scaled = []
        for ch in self.channels:
            net = nets[ch]
            scaled.append(
                type(net)(
                    net.antecedents,
                    net.w_left0 * output_scale,
                    net.w_right0 * output_scale,
                    input_scale=net.input_scale,
                )
            )
        inertia = np.asarray(vehicle.inertia, float)
        M_eta = np.diag(inertia) if inertia.ndim == 1 else inertia
        self.law = IT2FNNLaw(
            tuple(scaled),
            k=float(k),
            Kd=np.asarray(Kd, float),
            Lam=np.asarray(Lam, float),
            M=None if M is None else np.asarray(M, float),
            M_eta=M_eta if residual == "paper" else None,
            residual=residual,
        )
        self.clamp = bool(clamp)
        self.M = self.law.M
        self.k = float(k)
        self.reset(0)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.law.reset(self.n)
        self.ebar = np.zeros((self.n, 3))

    def at_rate(self, hz: float):
        c = copy.copy(self)
        c.law = copy.deepcopy(self.law)
        c.rate_hz = float(hz)
        c.reset(0)
        return c

    def _torque(self, e, edot, eul):
        from ..adaptive import projection_step

        law = self.law
        self.ebar = edot + law.Lam * e
        Phi = law.regressors(e, edot)
        tau = np.einsum("nip,nip->ni", law.W, Phi) + self.ebar @ law.Kd.T
        r = self.ebar if law.residual == "ebar" else self.ebar @ law.M_eta.T
        y = law.k * Phi * r[..., None]
        law.W = projection_step(law.W, y, law.M, self.dt, clamp=self.clamp)
        return tau

    @property
    def W(self) -> np.ndarray:
        """Current weights (N, 3, 6): per channel [w_L; w_R], N m."""
        return self.law.W

    def log(self) -> dict:
        """As :meth:`AttitudePID.log` plus ē (rad/s) and the weights ``w_<channel>`` (N, 6)."""
        out = super().log()
        out["ebar"] = self.ebar.copy()
        for i, ch in enumerate(self.channels):
            out[f"w_{ch}"] = self.law.W[:, i].copy()
        return out
