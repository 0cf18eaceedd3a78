"""Numerical Jacobians of the nonlinear simulator model at a trim.

The simulator integrates a quaternion; the linear models use minimal coordinates:

* ``states="full"``: [x, y, z, vx, vy, vz, φ, θ, ψ, p, q, r] (+ rotor speeds and flap
  angles with ``actuators=True``). Euler rates are read from the simulator's quaternion
  derivative, ω = 2 vec(q* ⊗ q̇), then [φ̇, θ̇, ψ̇] = T(φ, θ) ω.
* ``states="reduced"``: [φ, θ, p, q, r − r̄] of the spinning hover (ψ, position and
  velocity do not enter these rows).
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..dynamics import euler_to_quat
from ..errors import ModelError
from ._frames import body_rates_from_quat_rate, euler_rates
from ._trim import Trim, resolve_vehicle, trim as make_trim

__all__ = ["jacobian", "linearize", "named_ss", "FULL_STATES", "REDUCED_STATES"]

FULL_STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
REDUCED_STATES = ("phi", "theta", "p", "q", "dr")
INPUT_SETS = ("rotors", "thrusts", "wrench", "failure")


def jacobian(f, x0, *, steps=None, method: str = "central", lower=None, batched: bool = False):
    """Jacobian ∂f/∂x at x0 by finite differences (per-variable steps) or complex step.

    Parameters
    ----------
    f : callable
        ``f(x) -> (m,)`` for x (n,); with ``batched=True`` ``f(X) -> (k, m)`` for X (k, n).
    x0 : (n,) array
    steps : (n,) array or float, optional
        Step per variable; default ``eps^(1/3) * max(|x0_i|, 1)`` (central) and 1e-20
        (complex).
    method : {"central", "complex"}
        ``"complex"`` needs an ``f`` that accepts complex input (not the numba model).
    lower : (n,) array, optional
        Lower bounds; a variable whose central stencil would cross its bound uses the
        one-sided second-order stencil (−3 f(x) + 4 f(x + h) − f(x + 2h)) / (2h).
    batched : bool

    Returns
    -------
    (m, n) array

    Examples
    --------
    >>> import numpy as np
    >>> J = jacobian(lambda x: np.array([np.sin(x[0]) * x[1]]), np.array([0.0, 2.0]))
    >>> bool(abs(J[0, 0] - 2.0) < 1e-9 and abs(J[0, 1]) < 1e-12)
    True
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    if method == "complex":
        h = np.full(n, 1e-20) if steps is None else np.broadcast_to(np.asarray(steps, float), (n,))
        X = np.tile(x0.astype(complex), (n, 1)) + 1j * np.diag(h)
        F = np.asarray(f(X)) if batched else np.array([f(row) for row in X])
        return (F.imag / h[:, None]).T
    if method != "central":
        raise ModelError(f"method = {method!r}: expected 'central' or 'complex'")
    if steps is None:
        h = np.finfo(float).eps ** (1 / 3) * np.maximum(np.abs(x0), 1.0)
    else:
        h = np.broadcast_to(np.asarray(steps, float), (n,)).copy()
    one_sided = np.zeros(n, bool)
    if lower is not None:
        lo = np.broadcast_to(np.asarray(lower, float), (n,))
        one_sided = x0 - h < lo
    rows = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = h[i]
        rows += [x0, x0 + e, x0 + 2 * e] if one_sided[i] else [x0 + e, x0 - e]
    X = np.array(rows)
    F = np.asarray(f(X)) if batched else np.array([f(row) for row in X])
    J = np.empty((F.shape[1], n))
    k = 0
    for i in range(n):
        if one_sided[i]:
            J[:, i] = (-3 * F[k] + 4 * F[k + 1] - F[k + 2]) / (2 * h[i])
            k += 3
        else:
            J[:, i] = (F[k] - F[k + 1]) / (2 * h[i])
            k += 2
    return J


def _model_for(vehicle_or_model):
    from ..dynamics import Model

    if isinstance(vehicle_or_model, Model):
        return vehicle_or_model
    return Model(resolve_vehicle(vehicle_or_model))


class _Evaluator:
    """Batched minimal-coordinate derivative of the simulator at a trim."""

    def __init__(self, model, tr: Trim, states: str, actuators: bool, rotor_gyro: bool):
        from ..dynamics import Env

        self.model = model
        self.trim = tr
        self.states = states
        self.actuators = actuators
        self.nr, self.nf = model.n_rotors, model.n_flaps
        self.Env = Env
        self.rotor_gyro = rotor_gyro

    def env(self, n):
        e = self.Env(
            n,
            self.nr,
            instant_motors=not self.actuators,
            saturate=False,
            rotor_gyro=self.rotor_gyro,
            rotor_accel=self.rotor_gyro,
        )
        e.rotor_effectiveness = np.broadcast_to(self.trim.rotor_effectiveness, (n, self.nr))
        return e

    @property
    def z0(self):
        tr = self.trim
        if self.states == "reduced":
            base = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
        else:
            base = np.concatenate([np.zeros(9), tr.rates])
        if self.actuators:
            base = np.concatenate([base, tr.speeds, np.zeros(self.nf)])
        return base

    def full_state(self, Z):
        n = Z.shape[0]
        X = np.zeros((n, self.model.nx))
        X[:, 6] = 1.0
        if self.states == "reduced":
            eul = np.column_stack([Z[:, 0], Z[:, 1], np.zeros(n)])
            X[:, 6:10] = euler_to_quat(eul)
            X[:, 10] = Z[:, 2]
            X[:, 11] = Z[:, 3]
            X[:, 12] = Z[:, 4] + self.trim.r_bar
            k = 5
        else:
            X[:, 0:6] = Z[:, 0:6]
            X[:, 6:10] = euler_to_quat(Z[:, 6:9])
            X[:, 10:13] = Z[:, 9:12]
            k = 12
        if self.actuators:
            X[:, 13:] = Z[:, k:]
        else:
            X[:, 13 : 13 + self.nr] = self.trim.speeds
        return X

    def derivative(self, Z, U):
        X = self.full_state(Z)
        Xd = self.model.rhs(0.0, X, U, self.env(Z.shape[0]))
        q, qd = X[:, 6:10], Xd[:, 6:10]
        w = body_rates_from_quat_rate(q, qd)
        if self.states == "reduced":
            eul = np.column_stack([Z[:, 0], Z[:, 1], np.zeros(len(Z))])
            er = euler_rates(eul, w)
            out = [er[:, 0:1], er[:, 1:2], Xd[:, 10:13]]
        else:
            er = euler_rates(Z[:, 6:9], w)
            out = [Xd[:, 0:6], er, Xd[:, 10:13]]
        if self.actuators:
            out.append(Xd[:, 13:])
        return np.hstack(out)


def linearize(
    vehicle,
    trim: Trim | None = None,
    *,
    inputs: str = "rotors",
    outputs=None,
    states: str | None = None,
    method: str = "central",
    actuators: bool = False,
    rotor_gyro: bool = True,
    steps=None,
    failure_model=None,
) -> ct.StateSpace:
    """Numerical Jacobian linearisation of the simulator model at a trim.

    Parameters
    ----------
    vehicle : Vehicle, str or workbench.dynamics.Model
    trim : Trim, optional
        Default: the hover trim of ``vehicle`` (limits ignored).
    inputs : {"rotors", "thrusts", "wrench", "failure"}
        ``"rotors"``: rotor speed deviations (rad/s) of the working rotors, then flap
        angles (rad). ``"thrusts"``: rotor thrust deviations (N), then flaps.
        ``"wrench"``: [thrust (N), τx, τy, τz (N m)] through the minimum-norm mixer in the
        squared speeds (rows the rotors cannot produce, e.g. the spherical UAV's τx, τy,
        are dropped), then flaps. ``"failure"``: [du_f, dtau_c, dtau_r] of the
        rotor-failure model (needs a rotor-failure trim).
    outputs : sequence of str, optional
        State names to output (default every state).
    states : {"full", "reduced"}, optional
        Default "full" for a hover trim, "reduced" for a rotor-failure trim.
    method : {"central"}
        Central differences with per-variable steps; thrust-like inputs sitting at zero
        use a one-sided second-order stencil. (Complex step is available through
        :func:`jacobian` for functions that accept complex input; the numba simulator
        kernel does not.)
    actuators : bool
        Keep the rotor-speed (and flap) lags as states, inputs are then commands
        (``inputs="rotors"`` only).
    rotor_gyro : bool
        Simulator's rotor inertia terms on or off: the gyroscopic torque and the reaction to
        rotor acceleration (the latter only with ``actuators``).
    steps : float or array, optional
        Relative step (default eps^(1/3)).
    failure_model : RotorFailureModel, optional
        For ``inputs="failure"``; built from the trim when omitted.

    Returns
    -------
    control.StateSpace
        Named states, inputs and outputs.

    Examples
    --------
    The Crazyflie at hover: 12 states, the four rotor speeds in, the full state out.

    >>> import workbench as wb
    >>> t = wb.linearize.trim("crazyflie21")
    >>> G = wb.linearize.linearize("crazyflie21", t)
    >>> G.nstates, G.ninputs, G.noutputs
    (12, 4, 12)
    """
    model = _model_for(vehicle)
    veh = model.vehicle
    if trim is None:
        trim = make_trim(veh, ignore_limits=True)
    if inputs not in INPUT_SETS:
        raise ModelError(f"inputs = {inputs!r}: expected one of {INPUT_SETS}")
    if method != "central":
        raise ModelError(
            f"method = {method!r}: the simulator kernel is compiled for float64, only "
            "'central' differences apply to it"
        )
    if states is None:
        states = "reduced" if trim.kind == "rotor_failure" else "full"
    if states not in ("full", "reduced"):
        raise ModelError(f"states = {states!r}: expected 'full' or 'reduced'")
    if actuators and inputs != "rotors":
        raise ModelError(f"actuators=True needs inputs='rotors', got inputs={inputs!r}")
    ev = _Evaluator(model, trim, states, actuators, rotor_gyro)
    nr, nf = model.n_rotors, model.n_flaps
    active = [i for i in range(nr) if trim.rotor_effectiveness[i] > 0]
    u0 = trim.input.copy()
    z0 = ev.z0
    rel = np.finfo(float).eps ** (1 / 3) if steps is None else float(steps)

    # --- state Jacobian
    scale = np.ones_like(z0)
    if actuators:
        k = len(z0) - nr - nf
        scale[k : k + nr] = np.maximum(trim.speeds, 1.0)
    hz = rel * np.maximum(np.abs(z0), scale)
    A = jacobian(
        lambda Z: ev.derivative(Z, np.broadcast_to(u0, (len(Z), len(u0)))),
        z0,
        steps=hz,
        batched=True,
    )

    # --- input Jacobian
    k_f = np.array([r.k_f for r in model.rotors])
    w2_0 = trim.speeds**2
    if inputs == "rotors":
        v0 = np.concatenate([trim.speeds[active], np.zeros(nf)])
        hv = rel * np.concatenate([np.maximum(trim.speeds[active], 1.0), np.ones(nf)])

        def to_u(V):
            U = np.tile(u0, (len(V), 1))
            U[:, active] = V[:, : len(active)]
            U[:, nr:] = V[:, len(active) :]
            return U

        B = jacobian(
            lambda V: ev.derivative(np.tile(z0, (len(V), 1)), to_u(V)), v0, steps=hv, batched=True
        )
        in_names = [f"Omega{i + 1}" for i in active] + [f"alpha{j + 1}" for j in range(nf)]
    else:
        # Jacobian in the squared speeds of the working rotors (the rhs is affine in them),
        # one-sided where a rotor sits at zero; then exact linear maps.
        v0 = np.concatenate([w2_0[active], np.zeros(nf)])
        wscale = max(float(np.max(w2_0)), 1.0)
        hv = rel * np.concatenate([np.full(len(active), wscale), np.ones(nf)])
        lower = np.concatenate([np.zeros(len(active)), np.full(nf, -np.inf)])

        def to_u(V):
            U = np.tile(u0, (len(V), 1))
            U[:, active] = np.sqrt(np.maximum(V[:, : len(active)], 0.0))
            U[:, nr:] = V[:, len(active) :]
            return U

        Bw = jacobian(
            lambda V: ev.derivative(np.tile(z0, (len(V), 1)), to_u(V)),
            v0,
            steps=hv,
            lower=lower,
            batched=True,
        )
        Bw2, Bfl = Bw[:, : len(active)], Bw[:, len(active) :]
        flap_names = [f"alpha{j + 1}" for j in range(nf)]
        if inputs == "thrusts":
            B = np.hstack([Bw2 / k_f[active], Bfl])
            in_names = [f"F{i + 1}" for i in active] + flap_names
        elif inputs == "wrench" and nf == 0:
            Mw = model.M[:, active]  # squared speeds of the model's rotors -> wrench
            rows = [i for i in range(4) if np.linalg.norm(Mw[i]) > 1e-12 * np.abs(Mw).max()]
            Mw = Mw[rows]
            B = Bw2 @ np.linalg.pinv(Mw)
            in_names = [["T", "tau_x", "tau_y", "tau_z"][i] for i in rows]
        elif inputs == "wrench":
            # rotors give [F, tau]; the flap allocation (Matassini et al. eq. (46)) inverts the
            # Jacobian of the dynamics room's flap wrench map at the trim.
            from ..dynamics.allocation import flap_wrench

            Mw = model.M[:, active][[0, 3]]
            B_uR = np.hstack([Bw2 @ np.linalg.pinv(Mw), Bfl])
            d_V = float(veh.flaps.d_V)
            uR0 = np.array([float(np.sum(trim.forces)), float(trim.wrench[3]), 0.0, 0.0])
            Jf = jacobian(
                lambda r: flap_wrench(r[0], r[1], r[2], r[3], d_V),
                uR0,
                steps=rel * np.maximum(np.abs(uR0), 1.0),
            )
            B = B_uR @ np.linalg.inv(Jf)
            in_names = ["T", "tau_x", "tau_y", "tau_z"]
        else:
            if trim.kind != "rotor_failure":
                raise ModelError(
                    "inputs='failure' needs a rotor-failure trim (trim(vehicle, failed_rotor))"
                )
            if failure_model is None:
                from ._rotor_failure import rotor_failure_model

                failure_model = rotor_failure_model(veh, trim.failed_rotor, ignore_limits=True)
            Gi = np.linalg.inv(failure_model.G)
            B = (Bw2 / k_f[active]) @ Gi
            in_names = list(failure_model.sys.input_labels)
    st_names = list(REDUCED_STATES if states == "reduced" else FULL_STATES)
    if actuators:
        st_names += [f"Omega{i + 1}" for i in range(nr)] + [f"alpha{j + 1}" for j in range(nf)]
    return named_ss(A, B, st_names, in_names, outputs, f"{veh.name}_{trim.kind}_numerical")


def named_ss(A, B, st_names, in_names, outputs, name: str) -> ct.StateSpace:
    """``StateSpace(A, B, C, 0)`` whose outputs are the named states ``outputs``.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    st_names : sequence of str
        The n state names.
    in_names : sequence of str
        The m input names.
    outputs : sequence of str or None
        State names to output, in order (None: every state).
    name : str
        System name.

    Returns
    -------
    control.StateSpace
        C selects the ``outputs`` rows of the identity, D = 0.
    """
    st_names = list(st_names)
    if outputs is None:
        outputs = st_names
    outputs = list(outputs)
    bad = [o for o in outputs if o not in st_names]
    if bad:
        raise ModelError(
            f"outputs = {outputs!r}: unknown names {bad}; expected state names {st_names}"
        )
    C = np.zeros((len(outputs), len(st_names)))
    for i, o in enumerate(outputs):
        C[i, st_names.index(o)] = 1.0
    return ct.ss(
        A,
        B,
        C,
        np.zeros((len(outputs), B.shape[1])),
        states=st_names,
        inputs=in_names,
        outputs=outputs,
        name=name,
    )
