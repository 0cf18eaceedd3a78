"""Inner-loop controller of a quadrotor that has lost one rotor (Lanzon, Freddi and Longhi).

In series, every sample (docs/studies/crazyflie_wind_and_rotor_failure.md, rotor-failure model
and H∞ loop shaping):

1. measurement y = [φ, θ, r − r̄] from the simulator state (quaternion → ZYX Euler, body rates);
2. an LTI controller K (python-control ``StateSpace``, discrete with dt = 1/rate, or
   continuous and discretised here) in negative feedback, v = S_u K(S_y⁻¹ (r_ref − y)) with
   the model's input/output scalings S_u, S_y;
3. the feedback-linearising law ũ = α(x) + β(x) v (``"rates"`` or ``"exact"``);
4. an altitude loop, PID on z around m g with tilt compensation, added to the thrust
   channel u_f and, by default, also to τ_r by d·δu_f so that the extra thrust goes to the
   two pair rotors and leaves the opposite rotor (hence the roll moment) untouched;
5. allocation to the three remaining rotor forces, F_o = (d u_f − τ_r)/(2d),
   F₁,₃ = (u_f − F_o)/2 ∓ τ_q/(2L) (any quadrotor: the model's G map), clipping to
   [0, F_max], an optional force-rate limit, and conversion to speeds Ω = sqrt(F/k_f); the
   failed rotor is commanded to 0.

The class implements :class:`workbench.protocols.Controller` (``rate_hz``, ``reset(n)``,
``update(t, y, ref) -> u``) and offers ``at_rate(hz)``, which rediscretises the continuous K.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import control as ct
import numpy as np

from ..dynamics import quat_to_euler
from ..errors import ModelError
from ._compiled import CompiledUpdate
from ._rotor_failure_kernel import (
    CLIP_NAIVE,
    CLIP_NONE,
    CLIP_PRIORITY,
    LAW_EXACT,
    LAW_RATES,
    gyro_linearisation,
    rotor_failure_kernel,
)

__all__ = ["AltitudeGains", "RotorFailureController", "tustin_to_continuous"]

_CLIP_CODES = {"priority": CLIP_PRIORITY, "naive": CLIP_NAIVE, "none": CLIP_NONE}


def tustin_to_continuous(Ad, Bd, Cd, Dd, dt: float) -> ct.StateSpace:
    """The continuous system whose bilinear (Tustin) discretisation with step ``dt`` is
    (Ad, Bd, Cd, Dd): the exact inverse of ``control.sample_system(..., method="tustin")``.

    A = (2/dt)(Ad − I)(Ad + I)⁻¹, B = (I − dt A/2) Bd / dt, C = Cd (I − dt A/2),
    D = Dd − C Bd / 2.

    Parameters
    ----------
    Ad : (n, n) array
        Discrete state matrix.
    Bd : (n, nu) array
        Discrete input matrix.
    Cd : (ny, n) array
        Discrete output matrix.
    Dd : (ny, nu) array
        Discrete feedthrough.
    dt : float
        Sample time of the discretisation, s.

    Returns
    -------
    control.StateSpace
        The continuous-time system (A, B, C, D).

    Raises
    ------
    ModelError
        When Ad has an eigenvalue at −1 (no continuous counterpart).

    Examples
    --------
    It undoes a Tustin discretisation exactly.

    >>> import control
    >>> import numpy as np
    >>> from workbench.controllers import tustin_to_continuous
    >>> K = control.ss([[-1.0]], [[1.0]], [[2.0]], [[0.5]])
    >>> Kd = control.sample_system(K, 0.002, method="tustin")
    >>> Kc = tustin_to_continuous(Kd.A, Kd.B, Kd.C, Kd.D, 0.002)
    >>> bool(np.allclose(Kc.A, K.A) and np.allclose(Kc.B @ Kc.C, K.B @ K.C) and np.allclose(Kc.D, K.D))
    True
    """
    Ad, Bd, Cd, Dd = (np.atleast_2d(np.asarray(M, float)) for M in (Ad, Bd, Cd, Dd))
    n = Ad.shape[0]
    I = np.eye(n)
    P = Ad + I
    if np.linalg.cond(P) > 1e12:
        raise ModelError(
            "at_rate: the discrete K has a pole at z = -1; it has no Tustin continuous counterpart"
        )
    A = (2.0 / dt) * (Ad - I) @ np.linalg.inv(P)
    ima = I - 0.5 * dt * A
    B = ima @ Bd / dt
    C = Cd @ ima
    D = Dd - 0.5 * C @ Bd
    return ct.ss(A, B, C, D)


@dataclass(frozen=True)
class AltitudeGains:
    """PID gains of the altitude loop: a_z = −kp (z − z_ref) − kd ż − ki ∫(z − z_ref) dt.

    Attributes
    ----------
    kp : float, 1/s²
    kd : float, 1/s
    ki : float, 1/s³

    Examples
    --------
    >>> from workbench.controllers import AltitudeGains
    >>> g = AltitudeGains()
    >>> g.kp, g.kd, g.ki
    (4.0, 3.0, 0.0)
    """

    kp: float = 4.0
    kd: float = 3.0
    ki: float = 0.0


def _as_gains(altitude):
    if altitude is None or isinstance(altitude, AltitudeGains):
        return altitude
    if isinstance(altitude, dict):
        bad = set(altitude) - {"kp", "kd", "ki"}
        if bad:
            raise ModelError(
                f"altitude = {altitude!r}: unknown keys {sorted(bad)}; expected kp, kd, ki"
            )
        return AltitudeGains(**{k: float(v) for k, v in altitude.items()})
    raise ModelError(
        f"altitude = {altitude!r}: expected AltitudeGains, a dict of kp/kd/ki, or None"
    )


class RotorFailureController:
    """H∞ (or any LTI) inner loop with feedback linearisation for the spinning hover.

    Parameters
    ----------
    model : workbench.linearize.RotorFailureModel
        The reduced model of the vehicle with its failed rotor.
    K : control.StateSpace
        3 inputs (error on [φ, θ, r − r̄]), 3 outputs (v on [du_f, dtau_c, dtau_r]);
        negative feedback v = K (r_ref − y). Continuous (dt = 0; discretised at ``rate_hz``
        with ``method`` and kept for :meth:`at_rate`) or discrete with dt = 1/``rate_hz``.
        A static gain is a StateSpace with no states.
    rate_hz : float, optional
        Controller rate; default 1/K.dt for a discrete K (required for a continuous one).
    scaled : bool, default True
        K works on the scaled plant diag(1/s_y) G diag(s_u) of ``model.scaling``.
    law : {"rates", "exact"}
        Feedback-linearising law (``model.law``).
    altitude : AltitudeGains, dict or None
        Altitude loop (None: u_f is left to K).
    z_ref : float, optional
        Altitude set point, m; default the altitude at the first update.
    decouple_altitude : bool, default True
        Add d·δu_f to τ_r with the altitude thrust δu_f (the opposite rotor is unaffected).
    force_rate_max : float, optional
        Largest |dF/dt| per rotor, N/s (None: unlimited).
    method : str, default "tustin"
        Discretisation of a continuous K (``control.sample_system``).
    clipping : {"priority", "naive", "none"}
        ``"priority"``: when the opposite rotor's force would be negative it is held at 0 and
        the pair rotors keep u_f and τ_c (τ_r, hence r, gives way); ``"naive"``: clip every
        force to [0, F_max] on its own (the total thrust then rises by |F_o|); ``"none"``: no
        zero-thrust floor, only F ≤ F_max (inf when the limits are ignored), and signed speed
        commands ``sign(F) √(|F|/k_f)`` — "as in the paper", for a plant whose rotors can pull
        (``Env(reversible=True)``); physically impossible for fixed-pitch rotors.

    Examples
    --------
    >>> import control as ct, numpy as np
    >>> from workbench.linearize import rotor_failure_model
    >>> rf = rotor_failure_model("bebop2", 1)
    >>> c = RotorFailureController(rf, ct.ss([], [], [], np.zeros((3, 3))), rate_hz=500.0)
    >>> c.reset(1)
    >>> u = c.update(0.0, rf.trim.state[None], None)   # at the trim: the trim speeds
    >>> bool(np.allclose(u, rf.trim.input)), float(u[0, 0])
    (True, 0.0)
    """

    #: run :meth:`update` through the compiled kernel (False: the NumPy reference path)
    _compiled = True

    def __init__(
        self,
        model,
        K: ct.StateSpace,
        *,
        rate_hz: float | None = None,
        scaled: bool = True,
        law: str = "rates",
        altitude=AltitudeGains(),
        z_ref: float | None = None,
        decouple_altitude: bool = True,
        force_rate_max: float | None = None,
        method: str = "tustin",
        clipping: str = "priority",
        force_max=None,
    ):
        if not isinstance(K, ct.StateSpace):
            raise ModelError(f"K: expected a control.StateSpace, got {type(K).__name__}")
        if K.ninputs != 3 or K.noutputs != 3:
            raise ModelError(
                f"K: expected 3 inputs and 3 outputs, got {K.ninputs} and {K.noutputs}"
            )
        if law not in ("rates", "exact"):
            raise ModelError(f"law = {law!r}: expected 'rates' or 'exact'")
        if force_rate_max is not None and not force_rate_max > 0:
            raise ModelError(
                f"force_rate_max = {force_rate_max!r}: expected a rate > 0 N/s or None"
            )
        self.model = model
        self.law = law
        self.scaled = bool(scaled)
        self.altitude = _as_gains(altitude)
        self.z_ref = None if z_ref is None else float(z_ref)
        self.decouple_altitude = bool(decouple_altitude)
        self.force_rate_max = force_rate_max
        self.method = method
        if clipping not in ("priority", "naive", "none"):
            raise ModelError(f"clipping = {clipping!r}: expected 'priority', 'naive' or 'none'")
        self.clipping = clipping
        self._o = model.opposite_rotor - 1
        self._pair_idx = [i - 1 for i in model.pair]
        rem = [i - 1 for i in model.remaining]
        self._G_pair = model.G[:2][:, [rem.index(i) for i in self._pair_idx]]
        self._Gp_inv = np.ascontiguousarray(np.linalg.inv(self._G_pair))
        continuous = K.dt == 0 or K.dt is None
        is_static = K.nstates == 0
        if continuous:
            if rate_hz is None:
                raise ModelError("rate_hz: a continuous K needs the controller rate (Hz)")
            self.K_continuous = K
        else:
            dt = 1.0 / float(rate_hz) if rate_hz is not None else float(K.dt)
            if K.dt is not True and abs(float(K.dt) - dt) > 1e-12 * dt and not is_static:
                raise ModelError(
                    f"K.dt = {K.dt!r} s does not match rate_hz = {rate_hz!r} Hz (dt = {dt:g} s)"
                )
            rate_hz = 1.0 / dt
            self.K_continuous = None
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise ModelError(f"rate_hz = {rate_hz!r}: expected a positive rate in Hz")
        self.rate_hz = float(rate_hz)
        self._set_discrete(K)
        veh = model.vehicle
        self._k_f = np.array([r.k_f for r in veh.rotors])
        if force_max is None:
            self._f_max = self._k_f * np.array([r.omega_max for r in veh.rotors]) ** 2
        else:
            fm = np.broadcast_to(np.asarray(force_max, float), (len(veh.rotors),)).copy()
            if np.any(~(fm > 0)):
                raise ModelError(f"force_max = {force_max!r}: expected forces > 0 N (or inf)")
            self._f_max = fm
        self._nu = len(veh.rotors) + veh.n_flaps
        # input direction of one newton of altitude thrust: shared by the pair rotors
        # (opposite rotor untouched) when decoupled, else on u_f alone
        if self.decouple_altitude:
            dF = np.array([0.5 if i in model.pair else 0.0 for i in model.remaining])
            self._alt_dir = model.G @ dF
        else:
            self._alt_dir = np.array([1.0, 0.0, 0.0])
        self.reset(1)

    # ------------------------------------------------------------------ setup
    def _set_discrete(self, K):
        dt = 1.0 / self.rate_hz
        if K.nstates == 0:
            D = np.asarray(K.D, float)
            self._Ad = np.zeros((0, 0))
            self._Bd = np.zeros((0, 3))
            self._Cd = np.zeros((3, 0))
            self._Dd = D
        else:
            Kd = ct.sample_system(K, dt, method=self.method) if (K.dt == 0 or K.dt is None) else K
            self._Ad, self._Bd = np.asarray(Kd.A, float), np.asarray(Kd.B, float)
            self._Cd, self._Dd = np.asarray(Kd.C, float), np.asarray(Kd.D, float)
        self.K = K if K.dt not in (0, None) else ct.ss(self._Ad, self._Bd, self._Cd, self._Dd, dt)

    def at_rate(self, hz: float) -> RotorFailureController:
        """A copy running at ``hz``, with K rediscretised (state reset).

        The continuous K is kept when one was given. A controller built from a discrete K
        recovers a continuous one by the inverse of the bilinear (Tustin) map (see
        :func:`tustin_to_continuous`), so ``at_rate(rate_hz)`` gives back K exactly.

        Raises
        ------
        ModelError
            If ``hz`` is not a positive rate, or a discrete K has a pole at z = −1.
        """
        if not (hz > 0 and np.isfinite(hz)):
            raise ModelError(f"at_rate: hz = {hz!r}: expected a positive rate in Hz")
        if self.K_continuous is None and self._Ad.shape[0] > 0:
            Kc = tustin_to_continuous(self._Ad, self._Bd, self._Cd, self._Dd, 1.0 / self.rate_hz)
        elif self.K_continuous is None:
            Kc = ct.ss(self._Dd)
        else:
            Kc = self.K_continuous
        new = copy.copy(self)
        new.rate_hz = float(hz)
        new.method = "tustin" if self.K_continuous is None else self.method
        new._set_discrete(Kc)
        new.K_continuous = Kc
        new.reset(self._n)
        return new

    def reset(self, n: int) -> None:
        """Start a batch of ``n`` vehicles: K state, altitude integral and force memory zeroed."""
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise ModelError(f"reset: n: expected an integer >= 1, got {n!r}")
        self._n = int(n)
        self._xk = np.zeros((self._n, self._Ad.shape[0]))
        self._zint = np.zeros(self._n)
        self._zref = None if self.z_ref is None else np.full(self._n, self.z_ref)
        self._F_prev = None
        self._kargs = None  # the kernel's constant arguments, gathered at the first update

    # ---------------------------------------------------------------- signals
    def measurement(self, y_full) -> np.ndarray:
        """y = [φ, θ, r − r̄] (N, 3) from simulator states (N, nx)."""
        x = np.atleast_2d(np.asarray(y_full, float))
        q = x[:, 6:10]
        eul = quat_to_euler(q / np.linalg.norm(q, axis=-1, keepdims=True))
        return np.column_stack([eul[:, 0], eul[:, 1], x[:, 12] - self.model.r_bar])

    def _inputs(self, y, ref):
        """(X, r3, z_ref) of one update: validated state rows, attitude/yaw-rate reference
        and altitude set point (the first update's altitude when none is set)."""
        X = np.atleast_2d(np.asarray(y, float))
        n = X.shape[0]
        if n != self._n:
            raise ModelError(f"update: y has {n} rows, the controller was reset for {self._n}")
        r3, z_ref = self._reference(ref, n)
        if z_ref is None:
            self._zref = z_ref = X[:, 2].copy()
        return X, r3, z_ref

    def _reference(self, ref, n):
        """(r3, z_ref) of ``ref``: the attitude/yaw-rate reference (n, 3) and the altitude
        set point (None when neither ``ref`` nor an earlier update gave one)."""
        r3 = np.zeros((n, 3))
        z_ref = self._zref
        if ref is not None:
            R = np.atleast_2d(np.asarray(ref, float))
            if R.shape[1] in (3, 4):
                r3 = R[:, :3]
            if R.shape[1] in (1, 4):
                z_ref = R[:, -1]
            elif R.shape[1] != 3:
                raise ModelError(f"ref: expected 1, 3 or 4 columns, got shape {R.shape}")
        return r3, z_ref

    def _kernel_constants(self):
        """Arrays the compiled update reads, from the model (built once per model)."""
        rf = self.model
        cached = getattr(self, "_kconst", None)
        if cached is not None and cached[0] is rf:
            return cached[1]
        veh = rf.vehicle
        T = rf.T
        Ti = np.linalg.inv(rf.T_u)
        inertia = np.array(rf.inertia, dtype=float, order="C")  # a copy
        rem = np.array([i - 1 for i in rf.remaining], dtype=np.int64)
        const = dict(
            r_bar=float(rf.r_bar),
            ys=np.ascontiguousarray(np.asarray(rf.scaling.y, float)),
            us=np.ascontiguousarray(np.asarray(rf.scaling.u, float)),
            Ti=np.ascontiguousarray(Ti),
            Iner=inertia,
            Jlin=np.ascontiguousarray(gyro_linearisation(inertia, float(rf.r_bar))),
            Axi=np.ascontiguousarray((T @ rf.A @ np.linalg.inv(T))[2:]),
            Bxi=np.ascontiguousarray((T @ rf.B)[2:]),
            tau_bar=np.ascontiguousarray(np.asarray(rf.trim.wrench[1:4], float)),
            k_r=np.ascontiguousarray(np.broadcast_to(np.asarray(rf.k_r, float), (3,))),
            h_gyro=float(rf.h_bar) if rf.rotor_gyro else 0.0,
            m=float(veh.mass),
            g=float(veh.g),
            u_bar=np.ascontiguousarray(np.asarray(rf.u_bar, float)),
            Ginv=np.ascontiguousarray(np.linalg.inv(rf.G)),
            rem=rem,
        )
        self._kconst = (rf, const)
        return const

    def update(self, t: float, y, ref) -> np.ndarray:
        """Rotor speed commands (N, nu) from the measured state.

        Parameters
        ----------
        t : float, s
        y : (N, nx) array
            Simulator state (possibly noisy).
        ref : None or (N, nref) array
            None: regulate to [0, 0, 0] and the altitude set point. nref = 1: [z_ref];
            3: [φ_ref, θ_ref, (r − r̄)_ref]; 4: those and z_ref.

        Returns
        -------
        (N, nu) array
            Rotor speed commands, rad/s (the failed rotor's 0; flaps, if any, 0).
        """
        if not self._compiled:
            return self._update_reference(t, y, ref)
        X, r3, z_ref = self._inputs(y, ref)
        n = X.shape[0]
        X = np.ascontiguousarray(X)
        r3 = np.ascontiguousarray(r3)
        zr = np.zeros(n) if z_ref is None else np.ascontiguousarray(z_ref, dtype=float)
        has_prev = self.force_rate_max is not None and self._F_prev is not None
        if self._F_prev is None or not self._F_prev.flags.writeable:
            self._F_prev = np.zeros((n, 4))
        if self._kargs is None:
            # read once a flight (reset): a call then passes the same tuple, without the
            # attribute and dict lookups of 40 arguments (about a third of a call at N = 100)
            self._kargs = self._kernel_arguments()
        out = np.empty((n, self._nu))
        rotor_failure_kernel(
            X, r3, zr, self._xk, self._zint, self._F_prev, has_prev, out, *self._kargs
        )  # fmt: skip
        return out

    def compiled_update(self, ref) -> CompiledUpdate | None:
        """:meth:`update` as a kernel the simulator calls from its own compiled loop, for
        ``ref`` held from now on (:class:`~workbench.controllers.kernels.CompiledUpdate`).

        The kernel updates this controller's arrays (K state, altitude integral, force
        memory) in place, as :meth:`update` does, with the same arithmetic. None on the NumPy
        path, before the first :meth:`update` since :meth:`reset` (which sets the altitude
        set point and the force memory), or in a subclass with its own :meth:`update`.
        """
        F = self._F_prev
        if not self._compiled or self._kargs is None or F is None or not F.flags.writeable:
            return None
        if type(self).update is not RotorFailureController.update:
            return None  # a subclass's own update
        r3, z_ref = self._reference(ref, self._n)
        if z_ref is None:
            return None
        state = (  # fresh, writable copies of the held reference: one compiled signature
            np.array(r3, dtype=float, order="C"),
            np.array(z_ref, dtype=float, order="C"),
            self._xk,
            self._zint,
            F,
            self.force_rate_max is not None,
        )
        return CompiledUpdate("rotor_failure", state, self._kargs)

    def _kernel_arguments(self) -> tuple:
        """The compiled update's arguments after the per-call ones, in its order."""
        kc = self._kernel_constants()
        alt = self.altitude
        step = self.force_rate_max / self.rate_hz if self.force_rate_max is not None else 0.0
        return (
            kc["r_bar"],
            kc["ys"],
            kc["us"],
            self.scaled,
            self._Ad,
            self._Bd,
            self._Cd,
            self._Dd,
            LAW_RATES if self.law == "rates" else LAW_EXACT,
            kc["Ti"],
            kc["Iner"],
            kc["Jlin"],
            kc["Axi"],
            kc["Bxi"],
            kc["tau_bar"],
            kc["k_r"],
            kc["h_gyro"],
            alt is not None,
            0.0 if alt is None else float(alt.kp),
            0.0 if alt is None else float(alt.kd),
            0.0 if alt is None else float(alt.ki),
            kc["m"],
            kc["g"],
            self.rate_hz,
            self._alt_dir,
            kc["u_bar"],
            kc["Ginv"],
            kc["rem"],
            _CLIP_CODES[self.clipping],
            self._o,
            self._pair_idx[0],
            self._pair_idx[1],
            self._Gp_inv,
            self._f_max,
            step,
            self.model.failed_rotor - 1,
            self._k_f,
        )

    def _update_reference(self, t: float, y, ref) -> np.ndarray:
        """The NumPy implementation of :meth:`update` (the compiled kernel's reference)."""
        X, r3, z_ref = self._inputs(y, ref)
        n = X.shape[0]
        rf = self.model
        x5 = rf.state_from_full(X)
        ymeas = x5[:, [0, 1, 4]]
        # K in negative feedback on the (scaled) error
        e = r3 - ymeas
        if self.scaled:
            e = e / rf.scaling.y
        if self._Ad.shape[0]:
            vs = self._xk @ self._Cd.T + e @ self._Dd.T
            self._xk = self._xk @ self._Ad.T + e @ self._Bd.T
        else:
            vs = e @ self._Dd.T
        v = vs * rf.scaling.u if self.scaled else vs
        du = rf.law(x5, v, self.law)
        # altitude loop around m g, with tilt compensation
        if self.altitude is not None:
            veh = rf.vehicle
            m, g = veh.mass, veh.g
            ez = X[:, 2] - z_ref
            a = -self.altitude.kp * ez - self.altitude.kd * X[:, 5] - self.altitude.ki * self._zint
            self._zint = self._zint + ez / self.rate_hz
            tilt = np.clip(np.cos(x5[:, 0]) * np.cos(x5[:, 1]), 0.2, 1.0)
            du_alt = m * (g + a) / tilt - m * g
            du += du_alt[:, None] * self._alt_dir
        u_abs = rf.u_bar + du
        F = rf.forces_from_input(u_abs)
        if self.clipping == "priority":
            # the opposite rotor cannot push down: hold it at zero and give the pair the
            # thrust and the free moment, sacrificing τ_r (the yaw rate) only
            low = F[:, self._o] < 0.0
            if np.any(low):
                Fp = np.linalg.solve(self._G_pair, u_abs[low][:, :2].T).T
                F[np.ix_(low, self._pair_idx)] = Fp
                F[low, self._o] = 0.0
        signed = self.clipping == "none"
        F = np.minimum(F, self._f_max) if signed else np.clip(F, 0.0, self._f_max)
        if self.force_rate_max is not None and self._F_prev is not None:
            step = self.force_rate_max / self.rate_hz
            F = np.clip(F, self._F_prev - step, self._F_prev + step)
        F[:, rf.failed_rotor - 1] = 0.0
        self._F_prev = F
        u = np.zeros((n, self._nu))
        if signed:  # rotors that can pull: a negative force is a negative speed
            u[:, : F.shape[1]] = np.sign(F) * np.sqrt(np.abs(F) / self._k_f)
        else:
            u[:, : F.shape[1]] = np.sqrt(F / self._k_f)
        return u
