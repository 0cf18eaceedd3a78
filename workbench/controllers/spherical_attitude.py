"""Attitude control of the flap-vectored spherical UAV (spherical-UAV study,
docs/studies/spherical_uav_nndob.md): outer P loop on the Euler angles, an inner
NN-DOB or PI law, and allocation by linearised inversion.

Loops, at every sample (workbench axes: world z up, body x forward, y left, z up)
    * Outer: η̇_C = k_η ∘ (η_C − η), η = (φ, θ, ψ) (ψ error wrapped), η_C from the
      reference, and the vertical-velocity command v_z,C = 0 (the paper's "null loop"
      on Ṗ_D). The feed-forward of the inner loop is the outer loop's derivative
      between command steps, η̈_C = −k_η ∘ η̇.
    * Inner, four channels [v_z, attitude] with a known input gain; the NN-DOB
      (:class:`workbench.adaptive.NNDOB`, eqs. (27)–(29)) gives
      ν = α e + ẋ_C − D̂ per channel:

      - ``law="si"`` (single integrator, eq. (29)): x = [v_z, p, q, r], ω_C = J⁻¹ η̇_C,
        torque T = I₀ ν (the channel ω̇ = I₀⁻¹ T + D).
      - ``law="nlmimo"`` (NL-MIMO, eq. (40)): x = [v_z, φ̇, θ̇, ψ̇],
        η̈ = f(η, η̇) + g T + D with g = J I₀⁻¹ and
        f = −J (dJ⁻¹/dt) η̇ − J I₀⁻¹[(J⁻¹η̇) × (I₀ J⁻¹η̇)] (appendix B, corrected), so
        T = I₀ J⁻¹ (ν − f).
      - ``law="pi"`` (baseline): x as for ``"si"``, ν = K_P e + K_I ∫e, no feed-forward.

      The vertical channel v̇_z = cφ cθ F_z/m − g + D takes its known gravity and tilt:
      F_z = m (g + ν₀)/(cφ cθ), with cφ cθ held at 0.2 or more (78° of tilt). I₀ is the
      controller's (nominal) inertia.
    * Allocation (eqs. (45)–(46), :class:`FlapAllocator`): [F_z, L, M, N] → rotor speeds
      and flap angles by Newton steps from the previous command, then the rotor-speed
      and flap limits.
"""

from __future__ import annotations

import math

import numpy as np

from ..adaptive import NNDOB, RBFLayer
from ..dynamics import Mixer, quat_to_euler
from ..errors import ModelError

__all__ = ["FlapAllocator", "SphericalAttitudeController", "euler_rate_matrix", "LAWS"]

#: Inner laws: single-integrator NN-DOB (29), NL-MIMO NN-DOB (40), PI baseline.
LAWS = ("si", "nlmimo", "pi")


def euler_rate_matrix(phi, theta):
    """J with η̇ = J ω (ZYX Euler angles), and J⁻¹; (N, 3, 3) each.

    Parameters
    ----------
    phi, theta : (N,) arrays
        Roll and pitch, rad (|θ| < π/2).

    Examples
    --------
    >>> J, Ji = euler_rate_matrix(np.array([0.3]), np.array([-0.2]))
    >>> bool(np.allclose(J[0] @ Ji[0], np.eye(3)))
    True
    """
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    n = np.shape(phi)[0]
    J = np.zeros((n, 3, 3))
    J[:, 0, 0] = 1.0
    J[:, 0, 1] = sf * st / ct
    J[:, 0, 2] = cf * st / ct
    J[:, 1, 1] = cf
    J[:, 1, 2] = -sf
    J[:, 2, 1] = sf / ct
    J[:, 2, 2] = cf / ct
    Ji = np.zeros((n, 3, 3))
    Ji[:, 0, 0] = 1.0
    Ji[:, 0, 2] = -st
    Ji[:, 1, 1] = cf
    Ji[:, 1, 2] = sf * ct
    Ji[:, 2, 1] = -sf
    Ji[:, 2, 2] = cf * ct
    return J, Ji


def _mv(A, x):
    """Batched matrix-vector product (N, i, j) · (N, j) -> (N, i)."""
    return (A @ x[..., None])[..., 0]


def _dJinv(phi, theta, dphi, dtheta):
    """d(J⁻¹)/dt, (N, 3, 3) (appendix B, eq. (B.2))."""
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    out = np.zeros((np.shape(phi)[0], 3, 3))
    out[:, 0, 2] = -ct * dtheta
    out[:, 1, 1] = -sf * dphi
    out[:, 1, 2] = cf * ct * dphi - sf * st * dtheta
    out[:, 2, 1] = -cf * dphi
    out[:, 2, 2] = -sf * ct * dphi - cf * st * dtheta
    return out


class FlapAllocator:
    """Linearised inversion (45)–(46) of the flap-vectored thrust, with the actuator limits.

    u_R = [F, τ, α₁, α₂] → f(u_R) = [F_z, L, M, N] (:func:`workbench.dynamics.flap_wrench`);
    each call takes ``newton_steps`` steps u_R ← u_R + (∂f/∂u_R)⁻¹ (u_C − f(u_R)) from the
    previous command, maps [F, τ] to squared rotor speeds, then clips the speeds to
    [Ω_min, Ω_max] and the flaps to their range.

    Parameters
    ----------
    vehicle : Vehicle
        The flap-vectored vehicle (two equal contra-rotating rotors, two flaps).
    newton_steps : int, default 1
        Newton steps per call (1: eq. (46) as printed, one step per sample).

    Examples
    --------
    >>> from workbench.vehicles import load
    >>> al = FlapAllocator(load("spherical_uav"), newton_steps=4)
    >>> W = np.array([[5.8, 0.004, -0.003, 0.002]])
    >>> u, clipped = al(W)
    >>> bool(np.allclose(al.wrench(u), W, atol=1e-12)), bool(clipped[0])
    (True, False)
    """

    def __init__(self, vehicle, newton_steps: int = 1):
        if getattr(vehicle, "flaps", None) is None:
            raise ModelError(
                f"FlapAllocator: vehicle {vehicle.name!r} has no flaps; expected the "
                "flap-vectored vehicle"
            )
        if int(newton_steps) != newton_steps or newton_steps < 1:
            raise ModelError(f"FlapAllocator: newton_steps = {newton_steps!r}; expected >= 1")
        self.mixer = Mixer(vehicle)
        self.newton_steps = int(newton_steps)
        self.d_V = float(vehicle.flaps.d_V)
        self.A = self.mixer.M[[0, 3]]  # squared speeds -> [F, τ]
        self.A_inv = np.linalg.inv(self.A)
        self.w2_min = self.mixer.omega_min**2
        self.w2_max = self.mixer.omega_max**2
        self.a_min = float(vehicle.flaps.angle_min)
        self.a_max = float(vehicle.flaps.angle_max)
        self.hover = np.r_[np.sqrt(np.linalg.solve(self.A, [vehicle.weight, 0.0])), 0.0, 0.0]

    def wrench(self, u) -> np.ndarray:
        """[F_z, L, M, N] (N, 4) of actuator values u = [Ω₁, Ω₂, α₁, α₂] (N, 4)."""
        return self.mixer.wrench(u)

    def jacobian(self, uR):
        """f(u_R) and its Jacobian ∂f/∂u_R in closed form, (N, 4) and (N, 4, 4).

        f = [F A, d_V F B, d_V F C, τ] with (A, B, C) = (c₁c₂, −s₁c₂, c₁s₂)/n and
        n = √(c₁² s₂² + c₂²) (eqs. (3)–(4) in the workbench's axes).
        """
        F, tau, a1, a2 = uR[:, 0], uR[:, 1], uR[:, 2], uR[:, 3]
        c1, s1, c2, s2 = np.cos(a1), np.sin(a1), np.cos(a2), np.sin(a2)
        n = np.sqrt(c1 * c1 * s2 * s2 + c2 * c2)
        n1 = -c1 * s1 * s2 * s2 / n  # ∂n/∂α₁
        n2 = -s1 * s1 * s2 * c2 / n  # ∂n/∂α₂
        A, B, C = c1 * c2 / n, -s1 * c2 / n, c1 * s2 / n
        dA = (-s1 * c2 / n - A * n1 / n, -c1 * s2 / n - A * n2 / n)
        dB = (-c1 * c2 / n - B * n1 / n, s1 * s2 / n - B * n2 / n)
        dC = (-s1 * s2 / n - C * n1 / n, c1 * c2 / n - C * n2 / n)
        d = self.d_V
        J = np.zeros((uR.shape[0], 4, 4))
        J[:, 0, 0], J[:, 1, 0], J[:, 2, 0] = A, d * B, d * C
        J[:, 3, 1] = 1.0
        for k in range(2):
            J[:, 0, 2 + k] = F * dA[k]
            J[:, 1, 2 + k] = d * F * dB[k]
            J[:, 2, 2 + k] = d * F * dC[k]
        f = np.column_stack([F * A, d * F * B, d * F * C, tau])
        return f, J

    def _uR(self, u):
        w2 = u[:, :2] ** 2
        F, tau = w2 @ self.A.T[:, 0], w2 @ self.A.T[:, 1]
        return np.column_stack([F, tau, u[:, 2], u[:, 3]])

    def __call__(self, wrench, previous=None):
        """Actuator commands for a wrench and whether a limit was active.

        Parameters
        ----------
        wrench : (N, 4) array
            [F_z (N), L, M, N (N m)], body axes.
        previous : (N, 4) array, optional
            The previous command [Ω₁, Ω₂ (rad/s), α₁, α₂ (rad)]; hover when omitted.

        Returns
        -------
        u : (N, 4) array
            Rotor-speed (rad/s) and flap-angle (rad) commands within the limits.
        clipped : (N,) bool array
            A rotor-speed or flap limit was active.
        """
        W = np.atleast_2d(np.asarray(wrench, float))
        n = W.shape[0]
        prev = np.tile(self.hover, (n, 1)) if previous is None else np.asarray(previous, float)
        uR = self._uR(prev)
        for _ in range(self.newton_steps):
            f, J = self.jacobian(uR)
            uR = uR + np.linalg.solve(J, (W - f)[..., None])[..., 0]
        w2 = uR[:, :2] @ self.A_inv.T
        w2c = np.clip(w2, self.w2_min, self.w2_max)
        ac = np.clip(uR[:, 2:], self.a_min, self.a_max)
        clipped = (w2c != w2).any(axis=1) | (ac != uR[:, 2:]).any(axis=1)
        return np.column_stack([np.sqrt(w2c), ac]), clipped


class SphericalAttitudeController:
    """Outer P loop on the Euler angles + NN-DOB (or PI) inner law + flap allocation.

    Parameters
    ----------
    vehicle : Vehicle
        The flap-vectored vehicle; its mass and inertia are the controller's nominal ones.
    law : {"si", "nlmimo", "pi"}
        Inner law (module docstring).
    alpha : (4,) floats, 1/s
        α for [v_z, φ, θ, ψ] channels (the paper: [5, 6, 6, 6]).
    eta : float or (4,) floats
        η₁ = η₂ (the paper: 2).
    k_outer : (3,) floats, 1/s
        Outer P gains [k_φ, k_θ, k_ψ] (the paper: [2, 2, 4]).
    kp, ki : (4,) floats, 1/s and 1/s²
        PI gains (``law="pi"``); default K_P = α, K_I = α²/4.
    centres, widths : arrays
        RBF layer (9 centres −1…1, widths 0.25).
    rate_hz : float
    newton_steps : int
        Allocation Newton steps per sample.

    Notes
    -----
    The reference is the pipeline's vector: ψ_C at index 9 and, for an attitude
    schedule, φ_C, θ_C at 11, 12 (zero otherwise). :meth:`log` returns the internal
    state after the last sample.
    """

    def __init__(
        self,
        vehicle,
        law: str = "si",
        *,
        alpha=(5.0, 6.0, 6.0, 6.0),
        eta=2.0,
        k_outer=(2.0, 2.0, 4.0),
        kp=None,
        ki=None,
        centres=None,
        widths=0.25,
        rate_hz: float = 500.0,
        newton_steps: int = 1,
    ):
        if law not in LAWS:
            raise ModelError(f"SphericalAttitudeController: law = {law!r}; expected one of {LAWS}")
        self.vehicle = vehicle
        self.law = law
        self.alloc = FlapAllocator(vehicle, newton_steps)
        self.m = float(vehicle.mass)
        self.g = float(vehicle.g)
        self.I0 = np.asarray(vehicle.inertia, float)
        self.I0inv = np.linalg.inv(self.I0)
        self.alpha = np.broadcast_to(np.asarray(alpha, float), (4,)).copy()
        self.eta = np.broadcast_to(np.asarray(eta, float), (4,)).copy()
        self.k_outer = np.broadcast_to(np.asarray(k_outer, float), (3,)).copy()
        self.kp = self.alpha.copy() if kp is None else np.broadcast_to(np.asarray(kp, float), (4,))
        self.ki = self.alpha**2 / 4 if ki is None else np.broadcast_to(np.asarray(ki, float), (4,))
        for name, v in (("k_outer", self.k_outer), ("kp", self.kp)):
            if np.any(~np.isfinite(v)) or np.any(v <= 0):
                raise ModelError(
                    f"SphericalAttitudeController: {name} = {v.tolist()}; expected > 0"
                )
        if np.any(~np.isfinite(self.ki)) or np.any(self.ki < 0):
            raise ModelError(f"SphericalAttitudeController: ki = {self.ki.tolist()}; expected >= 0")
        c = np.linspace(-1.0, 1.0, 9) if centres is None else np.asarray(centres, float)
        self.layer = RBFLayer(centres=c, widths=np.broadcast_to(np.asarray(widths, float), c.shape))
        self.dob = NNDOB(
            k=1.0, alpha=self.alpha, eta1=self.eta, eta2=self.eta, layer=self.layer, m=4
        )
        self.rate_hz = float(rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ModelError(f"SphericalAttitudeController: rate_hz = {rate_hz!r}; expected > 0")
        self.reset(1)

    def reset(self, n: int) -> None:
        """Zero the observers, integrators and histories for a batch of n."""
        self.n = int(n)
        self.dob.reset(self.n)
        self.integral = np.zeros((self.n, 4))
        self.prev = np.tile(self.alloc.hover, (self.n, 1))
        self._t_last = None
        self._e_last = None
        self._samples = 0
        self._clipped_count = np.zeros(self.n)
        self._state = {
            "error": np.zeros((self.n, 4)),
            "estimate": np.zeros((self.n, 4)),
            "torque_estimate": np.zeros((self.n, 3)),
            "wrench": np.zeros((self.n, 4)),
            "clipped": np.zeros((self.n, 1)),
            "clipped_fraction": np.zeros((self.n, 1)),
            "command": np.zeros((self.n, 6)),
            "flaps": np.zeros((self.n, 2)),
        }

    def update(self, t: float, y, ref) -> np.ndarray:
        """Rotor-speed and flap commands (N, 4) from the state y (N, 17)."""
        y = np.asarray(y, float)
        n = y.shape[0]
        # the laws (27)-(28) and the PI integral advance over the time since the last
        # sample with the error held then (the simulator calls the same object at the
        # physics rate at ideal fidelity, at rate_hz otherwise)
        if self._e_last is not None:
            dt = float(t) - self._t_last
            if self.law == "pi":
                self.integral += dt * self._e_last
            else:
                dW, dd = self.dob.derivatives(self._e_last)
                self.dob.W = self.dob.W + dt * dW
                self.dob.delta = self.dob.delta + dt * dd
        self._t_last = float(t)
        eul = quat_to_euler(y[:, 6:10])
        phi, theta = eul[:, 0], eul[:, 1]
        omega = y[:, 10:13]
        vz = y[:, 5]
        cmd = np.zeros((n, 3))
        if ref is not None:
            r = np.asarray(ref, float)
            r = np.broadcast_to(r, (n, r.shape[-1]))
            cmd[:, 2] = r[:, 9]
            if r.shape[1] >= 13:
                cmd[:, 0], cmd[:, 1] = r[:, 11], r[:, 12]
        err = cmd - eul
        err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
        J, Ji = euler_rate_matrix(phi, theta)
        eta_dot = _mv(J, omega)
        eta_dot_c = self.k_outer * err
        eta_ddot_c = -self.k_outer * eta_dot  # derivative of the outer loop between steps
        e = np.empty((n, 4))
        ff = np.zeros((n, 4))
        e[:, 0] = 0.0 - vz
        if self.law == "nlmimo":
            e[:, 1:] = eta_dot_c - eta_dot
            ff[:, 1:] = eta_ddot_c
        else:
            e[:, 1:] = _mv(Ji, eta_dot_c) - omega
            ff[:, 1:] = _mv(Ji, eta_ddot_c)
        self._e_last = e
        if self.law == "pi":
            nu = self.kp * e + self.ki * self.integral
            dhat = np.zeros((n, 4))
        else:
            dhat = self.dob.estimate(e)
            nu = self.alpha * e + ff - dhat  # eq. (29) with k = 1
        tilt = np.maximum(np.cos(phi) * np.cos(theta), 0.2)
        Fz = self.m * (self.g + nu[:, 0]) / tilt
        if self.law == "nlmimo":
            dJi = _dJinv(phi, theta, eta_dot[:, 0], eta_dot[:, 1])
            # J⁻¹η̇ = ω; f = −J (dJ⁻¹/dt) η̇ − J I₀⁻¹ [ω × I₀ ω]
            Iw = omega @ self.I0.T
            wx, wy, wz = omega[:, 0], omega[:, 1], omega[:, 2]
            cross = np.column_stack(
                [
                    wy * Iw[:, 2] - wz * Iw[:, 1],
                    wz * Iw[:, 0] - wx * Iw[:, 2],
                    wx * Iw[:, 1] - wy * Iw[:, 0],
                ]
            )
            gyro = cross @ self.I0inv.T
            f = -_mv(J, _mv(dJi, eta_dot) + gyro)
            torque = _mv(Ji, nu[:, 1:] - f) @ self.I0.T
            tq_hat = _mv(Ji, dhat[:, 1:]) @ self.I0.T
        else:
            torque = nu[:, 1:] @ self.I0.T
            tq_hat = dhat[:, 1:] @ self.I0.T
        W = np.column_stack([Fz, torque])
        u, clipped = self.alloc(W, self.prev)
        self.prev = u
        self._samples += 1
        self._clipped_count += clipped
        st = self._state
        st["error"], st["estimate"], st["torque_estimate"], st["wrench"] = e, dhat, tq_hat, W
        st["clipped"] = clipped.astype(float)[:, None]
        st["clipped_fraction"] = (self._clipped_count / self._samples)[:, None]
        st["command"] = np.column_stack([cmd, eta_dot_c])
        st["flaps"] = u[:, 2:].copy()
        return u

    def log(self) -> dict:
        """The internal state after the last sample, named (N, k) arrays.

        Returns
        -------
        dict
            ``error`` e of the four channels [v_z (m/s), then body rates (SI, PI) or Euler
            rates (NL-MIMO), rad/s]; ``estimate`` D̂ (m/s², rad/s²; zero for PI);
            ``torque_estimate`` the attitude part as a body torque, I₀ D̂ (SI) or
            I₀ J⁻¹ D̂ (NL-MIMO), N m; ``wrench`` the commanded [F_z, L, M, N] (N, N m);
            ``clipped`` 1 when an actuator limit was active at this sample and
            ``clipped_fraction`` the fraction of samples so far with one; ``command``
            [φ_C, θ_C, ψ_C] (rad) and the outer-loop output η̇_C (rad/s); ``flaps`` the
            commanded flap angles [α₁, α₂] (rad).
        """
        return dict(self._state)
