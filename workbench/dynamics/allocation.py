"""Control allocation (mixers): wrench [T, tau_x, tau_y, tau_z] -> rotor speed commands.

* :func:`effectiveness` — the 4 x n matrix M mapping squared speeds to the wrench.
* :class:`Mixer` — minimum-norm inverse with a named clipping strategy:

  - ``"naive"``: ``w = M^+ W``; ``Omega = min(sqrt(max(w, omega_min^2)), omega_max)``;
  - ``"compensate"``: Algorithm 1 of the Bebop 2 SIL study (docs/studies/bebop2_sil.md,
    clipping compensation) on the squared speeds,
    generalised: the squared speeds are shifted along the direction of the null space of the
    torque rows closest to the all-ones vector (all-ones when the torque rows sum to zero, as
    for every preset layout), so the three torques stay exactly as requested and only the
    thrust changes; then clipped.

  Both first apply the vehicle's total-thrust cap (Bebop 2: 18.6 N).
* For the flap-vectored spherical UAV, ``Mixer.allocate`` maps [F_z, L, M, N] to
  [Omega_1, Omega_2, alpha_1, alpha_2] by one Newton step (Matassini et al. eq. (46)) from the previous
  input, then clips to the actuator ranges.

Examples
--------
>>> import numpy as np
>>> import workbench as wb
>>> M = wb.dynamics.effectiveness(wb.vehicles.load("crazyflie21").rotors)
>>> M.shape, float(M[0, 0])  # thrust row: k_f per squared speed
((4, 4), 2.3e-08)
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError
from ..vehicles import Vehicle

__all__ = ["effectiveness", "Mixer", "STRATEGIES", "flap_wrench"]

STRATEGIES = ("naive", "compensate")


def effectiveness(rotors) -> np.ndarray:
    """Effectiveness matrix of a rotor set.

    Parameters
    ----------
    rotors : sequence of Rotor

    Returns
    -------
    (4, n) array
        ``M`` with ``[T, tau_x, tau_y, tau_z] = M @ Omega**2``: rows ``k_f``,
        ``y_i k_f``, ``-x_i k_f``, ``s_i k_m`` (N and N m per (rad/s)^2).

    Examples
    --------
    The Bebop 2 mixer (6) (docs/studies/bebop2_sil.md, mixer): 1/(4 b_f) = 29244.6.

    >>> from workbench.vehicles import load
    >>> M = effectiveness(load("bebop2").rotors)
    >>> round(float(np.linalg.pinv(M)[0, 0]), 1)
    29244.6
    """
    M = np.empty((4, len(rotors)))
    for i, r in enumerate(rotors):
        M[:, i] = [r.k_f, r.position[1] * r.k_f, -r.position[0] * r.k_f, r.spin * r.k_m]
    return M


def flap_wrench(F, tau, a1, a2, d_V):
    """Body wrench [F_z, L, M, N] of the flap-vectored thrust (Matassini et al. eqs. (3)-(4), our axes).

    Parameters
    ----------
    F : array
        Total rotor thrust, N.
    tau : array
        Rotor reaction torque about +z_B, N m.
    a1, a2 : array
        Flap angles, rad.
    d_V : float
        Offset of the force below the origin, m.

    Returns
    -------
    (..., 4) array
        ``[F_z, L, M, N]`` in body axes (x forward, y left, z up). Works on complex input
        (used for complex-step Jacobians).
    """
    c1, s1, c2, s2 = np.cos(a1), np.sin(a1), np.cos(a2), np.sin(a2)
    n = np.sqrt(c1 * c1 * s2 * s2 + c2 * c2)
    fx = -F * c1 * s2 / n
    fy = -F * s1 * c2 / n
    fz = F * c1 * c2 / n
    return np.stack([fz, d_V * fy, -d_V * fx, tau + 0 * fz], axis=-1)


class Mixer:
    """Allocation for one vehicle.

    Parameters
    ----------
    vehicle : Vehicle
    geometry : {"nominal", "sil"}
        Which rotor set the effectiveness matrix is built from.

    Attributes
    ----------
    M : (4, n_rotors) array
        Effectiveness (squared speeds -> [T, tau_x, tau_y, tau_z]).
    M_pinv : (n_rotors, 4) array
        Minimum-norm inverse.
    shift : (n_rotors,) array
        Direction of the squared-speed shift of the ``"compensate"`` strategy (all ones when
        the torque rows sum to zero).

    Examples
    --------
    Four Crazyflie rotors at the hover speed give the weight and no torque; the mixer inverts it.

    >>> import numpy as np
    >>> import workbench as wb
    >>> mixer = wb.dynamics.Mixer(wb.vehicles.load("crazyflie21"))
    >>> W = mixer.wrench(np.full((1, 4), 1788.6))
    >>> np.round(W, 4).tolist()
    [[0.2943, 0.0, 0.0, 0.0]]
    >>> np.round(mixer.allocate(W), 1).tolist()
    [[1788.6, 1788.6, 1788.6, 1788.6]]
    """

    def __init__(self, vehicle: Vehicle, geometry: str = "nominal"):
        if not isinstance(vehicle, Vehicle):
            raise ModelError(f"Mixer: vehicle: expected a Vehicle, got {type(vehicle).__name__}")
        if geometry not in ("nominal", "sil"):
            raise ModelError(f"Mixer: geometry: expected 'nominal' or 'sil', got {geometry!r}")
        self.vehicle = vehicle
        rotors = (
            vehicle.sil_rotors if (geometry == "sil" and vehicle.sil_rotors) else vehicle.rotors
        )
        self.rotors = rotors
        self.n_rotors = len(rotors)
        self.flaps = vehicle.flaps
        self.M = effectiveness(rotors)
        self.M_pinv = np.linalg.pinv(self.M)
        self.omega_min = np.array([r.omega_min for r in rotors])
        self.omega_max = np.array([r.omega_max for r in rotors])
        self.thrust_cap = vehicle.thrust_cap
        Mt = self.M[1:]
        ones = np.ones(self.n_rotors)
        v = ones - np.linalg.pinv(Mt) @ (Mt @ ones)
        self.shift = v if np.all(v > 1e-9) else None
        if self.flaps is not None:
            r1, r2 = rotors
            self.k_f = r1.k_f
            if r2.k_f != r1.k_f or r1.spin != -r2.spin:
                raise ModelError("Mixer: the flap vehicle needs two equal, contra-rotating rotors")

    @property
    def nu(self) -> int:
        return self.n_rotors + (self.flaps.count if self.flaps else 0)

    # ------------------------------------------------------------------ forward
    def wrench(self, u) -> np.ndarray:
        """Wrench of actuator values.

        Parameters
        ----------
        u : (N, n_rotors) or (N, nu) array
            Rotor speeds, rad/s (and, for the flap vehicle, flap angles, rad).

        Returns
        -------
        (N, 4) array
            ``[T, tau_x, tau_y, tau_z]`` (flap vehicle: ``[F_z, L, M, N]``), N and N m.
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if self.flaps is None:
            if u.shape[1] != self.n_rotors:
                raise ModelError(f"u: expected shape (N, {self.n_rotors}), got {u.shape}")
            return (u**2) @ self.M.T
        if u.shape[1] != self.nu:
            raise ModelError(f"u: expected shape (N, {self.nu}), got {u.shape}")
        w2 = u[:, :2] ** 2
        F = w2 @ self.M[0]
        tau = w2 @ self.M[3]
        return flap_wrench(F, tau, u[:, 2], u[:, 3], self.flaps.d_V)

    # ------------------------------------------------------------------ inverse
    def squared_speeds(self, wrench) -> np.ndarray:
        """Minimum-norm squared speeds ``M^+ W`` (N, n_rotors), no limits, no cap."""
        W = np.atleast_2d(np.asarray(wrench, dtype=float))
        if W.shape[1] != 4:
            raise ModelError(f"wrench: expected shape (N, 4), got {W.shape}")
        return W @ self.M_pinv.T

    def allocate(self, wrench, strategy: str = "naive", previous=None) -> np.ndarray:
        """Actuator commands for a requested wrench.

        Parameters
        ----------
        wrench : (N, 4) array
            ``[T, tau_x, tau_y, tau_z]`` in N, N m (flap vehicle: ``[F_z, L, M, N]``).
        strategy : {"naive", "compensate"}
            Clipping strategy (module docstring). Ignored for the flap vehicle, which clips.
        previous : (N, nu) array, optional
            Flap vehicle only: the previous input ``[Omega_1, Omega_2, alpha_1, alpha_2]``,
            the point of the Newton step (46); hover when omitted.

        Returns
        -------
        (N, nu) array
            Speed commands, rad/s (and flap angle commands, rad).

        Examples
        --------
        Algorithm 1 keeps the torques and gives up thrust (docs/studies/bebop2_sil.md):

        >>> from workbench.vehicles import load
        >>> mix = Mixer(load("crazyflie21"))
        >>> W = np.array([[0.55, 0.0, 0.0, 2e-4]])
        >>> w = mix.wrench(mix.allocate(W, "compensate"))
        >>> bool(np.allclose(w[0, 1:], W[0, 1:], rtol=1e-9, atol=1e-15)), bool(w[0, 0] < 0.55)
        (True, True)
        """
        if strategy not in STRATEGIES:
            raise ModelError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
        W = np.array(np.atleast_2d(np.asarray(wrench, dtype=float)))
        if W.ndim != 2 or W.shape[1] != 4:
            raise ModelError(f"wrench: expected shape (N, 4), got {np.shape(wrench)}")
        if self.flaps is not None:
            return self._allocate_flaps(W, previous)
        if self.thrust_cap is not None:
            W[:, 0] = np.minimum(W[:, 0], self.thrust_cap)
        w = W @ self.M_pinv.T
        lo, hi = self.omega_min**2, self.omega_max**2
        if strategy == "compensate":
            w = self._compensate(w, lo, hi)
        w = np.clip(w, lo, hi)
        return np.sqrt(w)

    def _compensate(self, w, lo, hi):
        if self.shift is None:
            raise ModelError(
                f"strategy 'compensate': the torque rows of {self.vehicle.name!r} admit no "
                "positive thrust-only shift of the squared speeds"
            )
        v = self.shift
        below = w < lo
        above = w > hi
        fix = np.zeros(w.shape[0])
        # shift up just enough that every rotor reaches its lower limit
        up = np.where(below, (lo - w) / v, -np.inf).max(axis=1)
        dn = np.where(above, (hi - w) / v, np.inf).min(axis=1)
        anyb = below.any(axis=1)
        fix[anyb] = up[anyb]
        only_above = ~anyb & above.any(axis=1)
        fix[only_above] = dn[only_above]
        return w + fix[:, None] * v[None, :]

    # ------------------------------------------------------------------ flap vehicle
    def _f(self, uR):
        F, tau, a1, a2 = uR[..., 0], uR[..., 1], uR[..., 2], uR[..., 3]
        return flap_wrench(F, tau, a1, a2, self.flaps.d_V)

    def jacobian(self, uR) -> np.ndarray:
        """Jacobian (N, 4, 4) of ``[F, tau, alpha_1, alpha_2] -> [F_z, L, M, N]`` (complex step)."""
        uR = np.atleast_2d(np.asarray(uR, dtype=float))
        h = 1e-30
        Jm = np.empty((uR.shape[0], 4, 4))
        for k in range(4):
            z = uR.astype(complex)
            z[:, k] += 1j * h
            Jm[:, :, k] = self._f(z).imag / h
        return Jm

    def _speeds_to_FT(self, om):
        w2 = om**2
        return w2 @ self.M[0], w2 @ self.M[3]

    def _allocate_flaps(self, W, previous):
        n = W.shape[0]
        if previous is None:
            prev = np.zeros((n, 4))
            prev[:, :2] = np.sqrt(np.linalg.pinv(self.M) @ [self.vehicle.weight, 0, 0, 0])
        else:
            prev = np.atleast_2d(np.asarray(previous, dtype=float))
            if prev.shape != (n, 4):
                raise ModelError(f"previous: expected shape ({n}, 4), got {prev.shape}")
        F0, t0 = self._speeds_to_FT(prev[:, :2])
        uR0 = np.column_stack([F0, t0, prev[:, 2], prev[:, 3]])
        Jm = self.jacobian(uR0)
        uR = uR0 + np.linalg.solve(Jm, (W - self._f(uR0))[..., None])[..., 0]
        # [F, tau] -> squared speeds through the rotor rows of M (T and tau_z)
        A = self.M[[0, 3]]
        w2 = np.linalg.solve(A, uR[:, :2].T).T
        w2 = np.clip(w2, self.omega_min**2, self.omega_max**2)
        a = np.clip(uR[:, 2:], self.flaps.angle_min, self.flaps.angle_max)
        return np.column_stack([np.sqrt(w2), a])

    def __repr__(self):
        return f"Mixer({self.vehicle.name!r}, n_rotors={self.n_rotors})"
