"""The batched nonlinear multirotor model: :class:`Env` and :class:`Model`."""

from __future__ import annotations

import math

import numba
import numpy as np

from ..errors import ModelError
from ..vehicles import Vehicle
from . import _kernel as K

__all__ = ["Env", "Model", "POS", "VEL", "QUAT", "RATE"]

POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
RATE = slice(10, 13)

#: batch size from which :meth:`Model.step` spreads vehicles over threads by default (None:
#: only when asked; measured on a shared 2-core box, the threaded stepper gave 6.2e6
#: vehicle-steps/s at N = 1e4 and 7.4e6 at 1e5 against 7.5e6 / 7.7e6 serial)
PARALLEL_MIN_N = None

#: the kernel's per-vehicle mass and k_r when every vehicle has the model's (never read)
_NO_BODY = np.zeros((1, 4))


class Env:
    """Per-vehicle environment and fault state seen by :class:`Model` (mutable).

    Parameters
    ----------
    n : int
        Batch size N.
    n_rotors : int
        Rotors per vehicle.
    instant_motors : bool, default False
        Ideal fidelity: rotor speeds (and flap angles) follow their clipped command
        instantly (the state is set to it); no lag, no rate limit.
    saturate : bool, default True
        Apply the speed limits ``[omega_min, omega_max]``, the motor rate limit and the flap
        range. False reproduces "as in the paper" runs without input limits.
    rotor_gyro : bool, default True
        Include the rotor gyroscopic torque ``-omega x sum h_i`` (zero when J_r = 0).
    rotor_accel : bool, default True
        Include the body's reaction to rotor acceleration, ``sum_i s_i J_r dOmega_i/dt`` about
        z_B (the motor torque that changes a rotor's speed acts on the body too; zero when
        J_r = 0 and with instantaneous motors). False gives the common simplified model that
        keeps only the aerodynamic reaction torque ``s_i k_m Omega_i^2``.
    reversible : bool, default False
        Rotors that can pull: thrust ``k_f Ω|Ω|`` and reaction torque ``k_m Ω|Ω|`` (a negative
        speed gives negative thrust), speed limits ``[-omega_max, omega_max]`` when
        saturating. Physically impossible for fixed-pitch rotors; only for reproducing
        "as in the paper" runs that simulated without a zero-thrust floor.

    Attributes
    ----------
    wind_force : (N, 3) array
        External force in W, N (wind, gusts; added to the rigid body).
    wind_velocity : (N, 3) array
        Air velocity in W, m/s (enters the translational drag only).
    ext_torque : (N, 3) array
        External torque in B, N m.
    rotor_effectiveness : (N, n_rotors) array
        Thrust and reaction-torque factor in [0, 1]; 0 = rotor lost (speed forced to zero).
    inertia_scale : (N,) array
        Factor on the vehicle inertia (the spherical-UAV study's scenario 3: 0.3).
    mass, k_r : (N,) and (N, 3) arrays, read-only
        Each vehicle's own mass (kg) and rotational drag (N m s per axis), NaN where the
        model's vehicle value holds; set with :meth:`set_body`. Exactly as flying that
        vehicle alone with those values in its :class:`~workbench.vehicles.Vehicle`.

    Notes
    -----
    The three (N, 3) arrays are views into one packed (N, 3, 3) buffer handed to the kernel
    without copying; assign into them (``env.wind_force[:] = f`` or ``env.wind_force = f``).

    Examples
    --------
    A batch of two quadrotors; a rotor loss is a zero effectiveness on one rotor of one vehicle.

    >>> from workbench.dynamics import Env
    >>> env = Env(2, 4)
    >>> env.rotor_effectiveness.shape
    (2, 4)
    >>> env.rotor_effectiveness[1, 3] = 0.0
    >>> env.rotor_effectiveness.sum(axis=1).tolist()
    [4.0, 3.0]
    """

    def __init__(
        self,
        n: int,
        n_rotors: int,
        *,
        instant_motors: bool = False,
        saturate: bool = True,
        rotor_gyro: bool = True,
        reversible: bool = False,
        rotor_accel: bool = True,
    ):
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise ModelError(f"Env: n: expected an integer >= 1, got {n!r}")
        if not (isinstance(n_rotors, (int, np.integer)) and n_rotors >= 1):
            raise ModelError(f"Env: n_rotors: expected an integer >= 1, got {n_rotors!r}")
        self.n = int(n)
        self.n_rotors = int(n_rotors)
        self._e3 = np.zeros((self.n, 3, 3))
        self._eff = np.ones((self.n, self.n_rotors))
        self._iscale = np.ones(self.n)
        self._bodyv = np.full((self.n, 4), np.nan)  # mass, k_r x, y, z; NaN: the model's
        self._body_on = False
        self._filled = None  # (model parameters, (N, 4) values) last handed to the kernel
        self.instant_motors = bool(instant_motors)
        self.saturate = bool(saturate)
        self.rotor_gyro = bool(rotor_gyro)
        self.reversible = bool(reversible)
        self.rotor_accel = bool(rotor_accel)

    def _set(self, which, value, name):
        try:
            self._e3[:, which, :] = value
        except ValueError:
            raise ModelError(
                f"Env.{name}: expected an array broadcastable to ({self.n}, 3), got shape "
                f"{np.shape(value)}"
            ) from None

    wind_force = property(
        lambda self: self._e3[:, 0, :], lambda self, v: self._set(0, v, "wind_force")
    )
    wind_velocity = property(
        lambda self: self._e3[:, 1, :], lambda self, v: self._set(1, v, "wind_velocity")
    )
    ext_torque = property(
        lambda self: self._e3[:, 2, :], lambda self, v: self._set(2, v, "ext_torque")
    )

    @property
    def rotor_effectiveness(self) -> np.ndarray:
        return self._eff

    @rotor_effectiveness.setter
    def rotor_effectiveness(self, value):
        v = np.asarray(value, dtype=float)
        if np.any(~np.isfinite(v)) or np.any(v < 0) or np.any(v > 1):
            raise ModelError(f"Env.rotor_effectiveness: expected values in [0, 1], got {value!r}")
        try:
            self._eff[...] = v
        except ValueError:
            raise ModelError(
                f"Env.rotor_effectiveness: expected shape ({self.n}, {self.n_rotors}), got {v.shape}"
            ) from None

    @property
    def inertia_scale(self) -> np.ndarray:
        return self._iscale

    @inertia_scale.setter
    def inertia_scale(self, value):
        v = np.asarray(value, dtype=float)
        if np.any(~np.isfinite(v)) or np.any(v <= 0):
            raise ModelError(f"Env.inertia_scale: expected values > 0, got {value!r}")
        try:
            self._iscale[...] = v
        except ValueError:
            raise ModelError(
                f"Env.inertia_scale: expected shape ({self.n},), got {v.shape}"
            ) from None

    @property
    def mass(self) -> np.ndarray:
        v = self._bodyv[:, 0]
        v.flags.writeable = False
        return v

    @property
    def k_r(self) -> np.ndarray:
        v = self._bodyv[:, 1:]
        v.flags.writeable = False
        return v

    def set_body(self, mass=None, k_r=None) -> None:
        """Per-vehicle mass and rotational drag (None leaves them as they are; NaN entries
        give back the model's vehicle value).

        Parameters
        ----------
        mass : (N,) array or float, optional
            kg, > 0.
        k_r : (N,), (N, 3) array or float, optional
            N m s, >= 0 (one number per vehicle applies to every axis).

        Examples
        --------
        >>> from workbench.dynamics import Env
        >>> env = Env(2, 4)
        >>> env.set_body(mass=[0.5, float("nan")], k_r=[1e-3, 2e-3])
        >>> env.mass.tolist(), env.k_r[1].tolist()
        ([0.5, nan], [0.002, 0.002, 0.002])
        """
        for name, value, col in (("mass", mass, slice(0, 1)), ("k_r", k_r, slice(1, 4))):
            if value is None:
                continue
            v = np.asarray(value, dtype=float)
            if v.ndim == 1:  # one value per vehicle (every axis of k_r)
                v = v[:, None]
            ok = np.isnan(v) | (np.isfinite(v) & ((v > 0) if name == "mass" else (v >= 0)))
            if not np.all(ok):
                raise ModelError(
                    f"Env.{name}: expected finite values {'> 0' if name == 'mass' else '>= 0'} "
                    f"(or NaN for the model's), got {value!r}"
                )
            try:
                self._bodyv[:, col] = v
            except ValueError:
                shape = f"({self.n},)" if name == "mass" else f"({self.n},) or ({self.n}, 3)"
                raise ModelError(
                    f"Env.{name}: expected shape {shape}, got {np.shape(value)}"
                ) from None
        self._body_on = bool(np.any(~np.isnan(self._bodyv)))
        self._filled = None

    def _body_values(self, sp, body) -> np.ndarray:
        """(N, 4) mass and k_r of every vehicle for the kernel (its own or the model's)."""
        f = self._filled
        if f is not None and f[0] is sp:
            return f[1]
        nominal = np.array([sp[K._MASS], *body[0]])
        vals = np.ascontiguousarray(np.where(np.isnan(self._bodyv), nominal, self._bodyv))
        self._filled = (sp, vals)
        return vals

    @property
    def flags(self) -> int:
        """Kernel flag bits (instant motors, saturate, rotor gyro, reversible rotors, rotor
        acceleration reaction)."""
        return (
            (K.INSTANT if self.instant_motors else 0)
            | (K.SATURATE if self.saturate else 0)
            | (K.GYRO if self.rotor_gyro else 0)
            | (K.REVERSIBLE if self.reversible else 0)
            | (K.ROTOR_ACCEL if self.rotor_accel else 0)
            | (K.BODY if self._body_on else 0)
        )

    def copy(self) -> Env:
        """An independent copy."""
        e = Env(
            self.n,
            self.n_rotors,
            instant_motors=self.instant_motors,
            saturate=self.saturate,
            rotor_gyro=self.rotor_gyro,
            reversible=self.reversible,
            rotor_accel=self.rotor_accel,
        )
        e._e3[...] = self._e3
        e._eff[...] = self._eff
        e._iscale[...] = self._iscale
        e._bodyv[...] = self._bodyv
        e._body_on = self._body_on
        return e

    def clear(self) -> None:
        """Zero the external forces and torques, restore every rotor, the inertia, the mass
        and k_r."""
        self._e3[...] = 0.0
        self._eff[...] = 1.0
        self._iscale[...] = 1.0
        self._bodyv[...] = np.nan
        self._body_on = False
        self._filled = None

    def __repr__(self):
        return (
            f"Env(n={self.n}, n_rotors={self.n_rotors}, instant_motors={self.instant_motors}, "
            f"saturate={self.saturate}, rotor_gyro={self.rotor_gyro}, "
            f"reversible={self.reversible}, rotor_accel={self.rotor_accel})"
        )


class Model:
    """Batched nonlinear rigid-body multirotor model, RK4-integrated by one numba kernel.

    State (N, nx): position W (3, m), velocity W (3, m/s), quaternion body -> world (4,
    scalar first), body rates (3, rad/s), rotor speeds (n_rotors, rad/s), flap angles
    (n_flaps, rad). Input (N, nu): rotor speed commands (rad/s), flap angle commands (rad).

    Physics: rotor i gives thrust ``e_i k_f Omega_i^2`` along +z_B at its position (or, with
    flaps, the total thrust vectored by Matassini et al. eq. (3), acting d_V below the origin,
    eq. (4); docs/studies/spherical_uav_nndob.md)
    and reaction torque ``e_i s_i k_m Omega_i^2`` about +z_B; first-order motor lag
    ``tau_m dOmega/dt + Omega = Omega_cmd`` with optional rate limit and speed limits; rotor
    gyroscopic torque ``-omega x sum_i (-s_i J_r Omega_i e_z)`` and the reaction to rotor
    acceleration ``sum_i s_i J_r dOmega_i/dt e_z``; rotational drag ``-k_r omega``;
    translational drag ``-c (R^T (v - v_wind))`` in body axes; external force and torque.

    Parameters
    ----------
    vehicle : Vehicle
    geometry : {"nominal", "sil"}
        Rotor set: the nominal one, or ``vehicle.sil_rotors`` (realistic fidelity; falls back
        to the nominal set when the vehicle has none).

    Attributes
    ----------
    nx, nu, n_rotors, n_flaps : int
    ROTOR, FLAP : slice
        Rotor-speed and flap-angle columns of the state (``POS``, ``VEL``, ``QUAT``, ``RATE``
        are class attributes).
    M : (4, n_rotors) array
        Effectiveness of the rotor set (squared speeds -> [T, tau_x, tau_y, tau_z]).
    u_min, u_max : (nu,) array
        Input limits: rotor speeds (rad/s), then flap angles (rad).
    state_names, input_names : list of str
        Signal names (for named python-control systems).

    Examples
    --------
    The Crazyflie hovers at 1788.6 rad/s (docs/studies/crazyflie_wind_and_rotor_failure.md):

    >>> from workbench.vehicles import load
    >>> m = Model(load("crazyflie21"))
    >>> round(float(m.hover_input(1)[0, 0]), 1)
    1788.6
    >>> x = m.hover_state(1)
    >>> float(abs(m.rhs(0.0, x, m.hover_input(1))).max()) < 1e-12
    True
    """

    POS = POS
    VEL = VEL
    QUAT = QUAT
    RATE = RATE

    def __init__(self, vehicle: Vehicle, geometry: str = "nominal"):
        if not isinstance(vehicle, Vehicle):
            raise ModelError(f"Model: vehicle: expected a Vehicle, got {type(vehicle).__name__}")
        if geometry not in ("nominal", "sil"):
            raise ModelError(f"Model: geometry: expected 'nominal' or 'sil', got {geometry!r}")
        self.vehicle = vehicle
        self.geometry = geometry
        rotors = (
            vehicle.sil_rotors if (geometry == "sil" and vehicle.sil_rotors) else vehicle.rotors
        )
        self.rotors = rotors
        self.n_rotors = len(rotors)
        self.n_flaps = vehicle.n_flaps
        if self.n_rotors > K.NRMAX or self.n_flaps > K.NFMAX:
            raise ModelError(
                f"Model: vehicle {vehicle.name!r}: {self.n_rotors} rotors and {self.n_flaps} "
                f"flaps; the simulator's kernel holds at most {K.NRMAX} rotors and "
                f"{K.NFMAX} flaps (workbench.dynamics._kernel.NRMAX, NFMAX)"
            )
        self.nx = 13 + self.n_rotors + self.n_flaps
        self.nu = self.n_rotors + self.n_flaps
        self.ROTOR = slice(13, 13 + self.n_rotors)
        self.FLAP = slice(13 + self.n_rotors, self.nx)
        fl = vehicle.flaps
        self._sp = np.array(
            [
                vehicle.mass,
                vehicle.g,
                fl.tau if fl else 0.0,
                fl.angle_min if fl else 0.0,
                fl.angle_max if fl else 0.0,
                fl.d_V if fl else 0.0,
            ]
        )
        J0 = np.array(vehicle.inertia, dtype=float)
        self._J = np.ascontiguousarray(np.stack([J0, np.linalg.inv(J0)]))
        self._body = np.ascontiguousarray(np.stack([vehicle.k_r, vehicle.drag]).astype(float))
        rot = np.empty((self.n_rotors, K.NR))
        for i, r in enumerate(rotors):
            rot[i] = [
                *r.position,
                r.spin,
                r.k_f,
                r.k_m,
                r.omega_min,
                r.omega_max,
                r.tau_m,
                r.rate_max,
                r.inertia,
            ]
        self._rot = rot
        from .allocation import effectiveness

        self.M = effectiveness(rotors)
        lo = [r.omega_min for r in rotors] + ([fl.angle_min] * fl.count if fl else [])
        hi = [r.omega_max for r in rotors] + ([fl.angle_max] * fl.count if fl else [])
        self.u_min = np.array(lo, dtype=float)
        self.u_max = np.array(hi, dtype=float)
        self.u_min.setflags(write=False)
        self.u_max.setflags(write=False)
        flaps = [f"alpha{j + 1}" for j in range(self.n_flaps)]
        rot = [f"omega{i + 1}" for i in range(self.n_rotors)]
        self.state_names = (
            ["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r"] + rot + flaps
        )
        self.input_names = [f"{n}_cmd" for n in rot + flaps]

    # ------------------------------------------------------------------ helpers
    def env(self, n: int = 1, **flags) -> Env:
        """A nominal :class:`Env` for a batch of ``n`` (flags as in :class:`Env`)."""
        return Env(n, self.n_rotors, **flags)

    def _batch(self, x, u, env):
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        single = x.ndim == 1
        if single:
            x = x[None, :]
        if u.ndim == 1:
            u = u[None, :]
        if x.ndim != 2 or x.shape[1] != self.nx:
            raise ModelError(f"x: expected shape (N, {self.nx}), got {np.shape(x)}")
        n = x.shape[0]
        if u.shape != (n, self.nu):
            if u.shape == (1, self.nu):
                u = np.broadcast_to(u, (n, self.nu))
            else:
                raise ModelError(f"u: expected shape ({n}, {self.nu}), got {u.shape}")
        if env is None:
            env = Env(n, self.n_rotors)
        elif not isinstance(env, Env):
            raise ModelError(f"env: expected an Env, got {type(env).__name__}")
        elif env.n != n or env.n_rotors != self.n_rotors:
            raise ModelError(
                f"env: expected an Env for n={n} vehicles with {self.n_rotors} rotors, got "
                f"n={env.n}, n_rotors={env.n_rotors}"
            )
        return np.ascontiguousarray(x), np.ascontiguousarray(u), env, single

    # ------------------------------------------------------------------ dynamics
    def rhs(self, t: float, x, u, env: Env | None = None) -> np.ndarray:
        """State derivative.

        Parameters
        ----------
        t : float
            Time, s (the model is time-invariant; time-varying inputs come through ``env``).
        x : (N, nx) or (nx,) array
        u : (N, nu) or (nu,) array
            Held input.
        env : Env, optional
            Nominal (no wind, all rotors healthy, saturation on) when omitted.

        Returns
        -------
        (N, nx) or (nx,) array
            ``dx/dt`` (same shape as ``x``). With ``env.instant_motors`` (or tau = 0) the rotor
            (and flap) rows are zero and the forces use the clipped command.
        """
        X, U, env, single = self._batch(x, u, env)
        out = K.rhs_batch(
            X,
            U,
            self._sp,
            self._J,
            self._body,
            self._rot,
            self.n_flaps,
            env._e3,
            env._eff,
            env._iscale,
            self._bodyv(env),
            env.flags,
        )
        return out[0] if single else out

    def _bodyv(self, env):
        return env._body_values(self._sp, self._body) if env._body_on else _NO_BODY

    def step(
        self, x, u, dt: float, env: Env | None = None, nsteps: int = 1, parallel: bool | None = None
    ) -> np.ndarray:
        """Advance ``nsteps`` fixed RK4 steps of size ``dt`` with ``u`` held.

        Parameters
        ----------
        x : (N, nx) or (nx,) array
        u : (N, nu) or (nu,) array
        dt : float
            Step size, s (> 0).
        env : Env, optional
        nsteps : int, default 1
        parallel : bool, optional
            Spread the batch over numba threads; default when N >= ``PARALLEL_MIN_N`` (None,
            the default: never; threads did not pay on a shared 2-core box).

        Returns
        -------
        (N, nx) or (nx,) array
            The new state (a new array; ``x`` is not modified).
        """
        X, U, env, single = self._batch(x, u, env)
        if not (dt > 0 and math.isfinite(dt)):
            raise ModelError(f"dt: expected a finite step > 0 s, got {dt!r}")
        if not (isinstance(nsteps, (int, np.integer)) and nsteps >= 1):
            raise ModelError(f"nsteps: expected an integer >= 1, got {nsteps!r}")
        out = self.advance(X, U, float(dt), env, int(nsteps), parallel)
        return out[0] if single else out

    @staticmethod
    def steps_in_threads(n: int) -> bool:
        """Whether :meth:`advance` spreads a batch of ``n`` vehicles over numba threads by
        default (``PARALLEL_MIN_N``; otherwise it calls :data:`step_kernel`)."""
        return PARALLEL_MIN_N is not None and n >= PARALLEL_MIN_N and numba.get_num_threads() > 1

    def kernel_arguments(self, env: Env) -> tuple:
        """The arguments of :data:`~workbench.dynamics.step_kernel` after
        ``(X, U, dt, nsteps)``, for ``env`` as it is now: a compiled loop that advances the
        batch itself calls ``step_kernel(X, U, dt, nsteps, *model.kernel_arguments(env))``,
        exactly what :meth:`advance` calls (serially). Values written into the Env's arrays
        in place (``env.wind_velocity[:] = ...``) reach the kernel through the same tuple; a
        fault (new flags, per-vehicle parameters) needs the tuple built anew."""
        return (
            self._sp,
            self._J,
            self._body,
            self._rot,
            self.n_flaps,
            env._e3,
            env._eff,
            env._iscale,
            self._bodyv(env),
            env.flags,
        )

    def advance(
        self, X: np.ndarray, U: np.ndarray, dt: float, env: Env, nsteps: int, parallel=None
    ) -> np.ndarray:
        """:meth:`step` without its input checks, for the simulator's inner loop, which
        validated its arrays once (``X`` (N, nx) and ``U`` (N, nu) C-contiguous float arrays,
        ``env`` an :class:`Env` of N vehicles and this model's rotors, ``dt`` > 0, ``nsteps``
        >= 1); ``parallel`` as in :meth:`step`. About 5 µs less a call."""
        if parallel is None:
            parallel = self.steps_in_threads(X.shape[0])
        step = K.step_parallel if parallel else K.step_serial
        return step(X, U, dt, nsteps, *self.kernel_arguments(env))

    def actuator_state(self, x, u, env: Env | None = None) -> np.ndarray:
        """``x`` with instantaneous actuators at their clipped command and lost rotors at 0."""
        X, U, env, single = self._batch(x, u, env)
        out = K.prepare_state(X, U, self._sp, self._rot, self.n_flaps, env._eff, env.flags)
        return out[0] if single else out

    # ------------------------------------------------------------------ trim
    def hover_speeds(self) -> np.ndarray:
        """Rotor speeds (n_rotors,) rad/s whose thrust and torques balance the weight exactly
        (minimum-norm in the squared speeds), flaps at zero. Limits are not checked."""
        w2 = np.linalg.pinv(self.M) @ np.array([self.vehicle.weight, 0.0, 0.0, 0.0])
        if np.any(w2 < 0):
            raise ModelError(f"{self.vehicle.name}: hover needs negative squared speeds {w2}")
        return np.sqrt(w2)

    def hover_input(self, n: int = 1) -> np.ndarray:
        """Hover input (n, nu): :meth:`hover_speeds` and zero flap angles."""
        u = np.zeros((n, self.nu))
        u[:, : self.n_rotors] = self.hover_speeds()
        return u

    def hover_state(self, n: int = 1, position=None) -> np.ndarray:
        """Hover state (n, nx) at ``position`` (default the origin), level, rotors at hover."""
        x = np.zeros((n, self.nx))
        if position is not None:
            x[:, POS] = position
        x[:, 6] = 1.0
        x[:, self.ROTOR] = self.hover_speeds()
        return x

    def __repr__(self):
        return (
            f"Model({self.vehicle.name!r}, geometry={self.geometry!r}, nx={self.nx}, nu={self.nu})"
        )
