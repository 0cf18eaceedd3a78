"""LTI inner loop of a multirotor at hover: altitude and attitude from total thrust and torques.

The design model (:func:`hover_loop_model`) is the analytic hover linearisation of
:func:`workbench.linearize.hover_model` with wrench inputs [T, τx, τy, τz] (deviations from
the trim thrust m g, N and N m) and outputs [z, φ, θ, ψ] (m, rad), cut to the eight states
[z, vz, φ, θ, ψ, p, q, r] that these outputs see: the horizontal position and velocity are
unobservable from them (they integrate the tilt and feed nothing back), so the 12-state model
is not minimal while the 8-state one is (checked with
:func:`workbench.linearize.check_minimal`). The default scaling makes every scaled channel
the same plant, g/s² (up to the small rotational drag): one scaled input is one g of linear
(m/s²) or angular (rad/s²) acceleration, one scaled output is 1 m or 1 rad.

:class:`HoverLoopController` runs a controller K designed on that scaled plant (negative
feedback, u = K (r − y)), in series, every sample:

1. measurement of the model's outputs from the simulator state (ZYX Euler angles from the
   quaternion), error r − y with the yaw (and roll, pitch) errors wrapped to (−π, π];
2. the scaled error through the Tustin discretisation of K at ``rate_hz`` (state per vehicle);
3. unscaling, plus the trim wrench [m g, 0, 0, 0];
4. allocation to rotor speeds with the vehicle's effectiveness matrix (minimum-norm least
   squares for more than four rotors; :class:`workbench.dynamics.Mixer`), the vehicle's
   total-thrust cap, and clipping of the squared speeds to the speed range (a rotor cannot
   push down).

:func:`hover_target_loop` is the integrator-type target used with
:func:`workbench.synthesis.loopsyn` for this plant; :meth:`HoverLoopModel.design_plant` is
the scaled plant in series with the motor lag and a first-order Padé delay per input.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import control as ct
import numpy as np

from ..dynamics import quat_to_euler
from ..dynamics.allocation import Mixer
from ..errors import ModelError, SpecError
from ..linearize import (
    FULL_STATES,
    Scaling,
    actuator_model,
    check_minimal,
    hover_model,
    trim as make_trim,
)
from ..vehicles import Vehicle
from .rotor_failure import tustin_to_continuous

__all__ = [
    "HOVER_LOOP_STATES",
    "HOVER_LOOP_OUTPUTS",
    "HOVER_LOOP_INPUTS",
    "HoverLoopModel",
    "hover_loop_model",
    "hover_target_loop",
    "HoverLoopController",
]

#: States of the minimal hover model seen by [z, φ, θ, ψ].
HOVER_LOOP_STATES = ("z", "vz", "phi", "theta", "psi", "p", "q", "r")
#: Outputs of the hover loop: altitude (m) and ZYX Euler angles (rad).
HOVER_LOOP_OUTPUTS = ("z", "phi", "theta", "psi")
#: Inputs of the hover loop: total thrust (N) and body torques (N m), deviations from trim.
HOVER_LOOP_INPUTS = ("T", "tau_x", "tau_y", "tau_z")

_WRENCH = {"T": 0, "tau_x": 1, "tau_y": 2, "tau_z": 3}
_ANGLES = ("phi", "theta", "psi")


@dataclass(frozen=True, eq=False)
class HoverLoopModel:
    """Minimal hover model of the altitude and attitude loop, with its trim and scaling.

    Attributes
    ----------
    vehicle : Vehicle
        The (nominal) vehicle the model was built from.
    sys : control.StateSpace
        8 states [z, vz, phi, theta, psi, p, q, r] (m, m/s, rad, rad/s), inputs
        [T, tau_x, tau_y, tau_z] (N, N m; deviations from the trim), outputs [z, phi, theta,
        psi] (m, rad), D = 0.
    trim : workbench.linearize.Trim
        The hover trim (speeds, wrench).
    scaling : workbench.linearize.Scaling
        ``u`` (4,): scale of [T (N), τx, τy, τz (N m)]; ``y`` (4,): scale of [z (m), φ, θ,
        ψ (rad)]. The scaled plant is diag(1/y) G diag(u).
    wrench_bar : (4,) array
        Trim wrench [m g, 0, 0, 0], N and N m.
    tau_m : float
        Largest motor time constant of the rotors, s.
    """

    vehicle: Vehicle
    sys: ct.StateSpace
    trim: object
    scaling: Scaling
    wrench_bar: np.ndarray
    tau_m: float

    @property
    def input_labels(self) -> list:
        return list(self.sys.input_labels)

    @property
    def output_labels(self) -> list:
        return list(self.sys.output_labels)

    @property
    def damping(self) -> np.ndarray:
        """(4,) rad/s: the open-loop damping pole of each output's double integrator.

        ``−A[v, v]`` of the rate state v of each output (vz for z, p, q, r for φ, θ, ψ):
        0 for the altitude, k_r/I for the attitude (the rotational drag).
        """
        st = list(self.sys.state_labels)
        A = np.asarray(self.sys.A, float)
        rate = {"z": "vz", "phi": "p", "theta": "q", "psi": "r"}
        return np.array(
            [max(0.0, -A[st.index(rate[o]), st.index(rate[o])]) for o in self.output_labels]
        )

    def target_loop(
        self,
        crossover: float,
        corners=None,
        rolloff_corner: float | None = None,
        *,
        n_rolloff: int = 2,
    ) -> ct.StateSpace:
        """Diagonal target for :func:`workbench.synthesis.loopsyn`: one shape, each channel's damping.

        :func:`hover_target_loop` on every output with its own :attr:`damping`; above a few
        times the damping (a fraction of a rad/s) the four channels have the same target.

        Returns
        -------
        control.StateSpace
            4 × 4 diagonal.
        """
        parts = [
            ct.ss(
                hover_target_loop(
                    crossover, corners, rolloff_corner, n_rolloff=n_rolloff, damping=a
                )
            )
            for a in self.damping
        ]
        return ct.append(*parts)

    def scaled(self) -> ct.StateSpace:
        """The scaled plant diag(1/s_y) G diag(s_u) (inputs and outputs named ``*_s``)."""
        Su, Sy = np.diag(self.scaling.u), np.diag(1.0 / self.scaling.y)
        return ct.ss(
            self.sys.A,
            self.sys.B @ Su,
            Sy @ self.sys.C,
            np.zeros((self.sys.noutputs, self.sys.ninputs)),
            states=list(self.sys.state_labels),
            inputs=[f"{n}_s" for n in self.sys.input_labels],
            outputs=[f"{n}_s" for n in self.sys.output_labels],
            name=f"{self.sys.name}_scaled",
        )

    def design_plant(
        self, rate_hz: float, *, delay_samples: float = 1.5, tau_m: float | None = None
    ) -> ct.StateSpace:
        """The scaled plant in series with the actuator model on each input.

        Per input the motor lag 1/(tau_m s + 1) and a first-order Padé approximation of
        ``delay_samples`` controller samples of delay (1.5: zero-order hold plus the
        one-sample computation delay).

        Parameters
        ----------
        rate_hz : float
            Controller rate, Hz.
        delay_samples : float, default 1.5
            Delay in controller samples (0 leaves the Padé factor out).
        tau_m : float, optional
            Motor time constant, s (default :attr:`tau_m`; 0 leaves the lag out).

        Returns
        -------
        control.StateSpace
            4 × 4; states: the model's 8, then the actuator states of each input in turn
            (``T_act0``, ``T_act1``, ...; up to 2 per input). The controller acts on the same
            scaled inputs and outputs.
        """
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ModelError(f"design_plant: rate_hz = {rate_hz!r}: expected a positive rate in Hz")
        if not delay_samples >= 0:
            raise ModelError(f"design_plant: delay_samples = {delay_samples!r}: expected >= 0")
        tm = self.tau_m if tau_m is None else float(tau_m)
        if not tm >= 0:
            raise ModelError(f"design_plant: tau_m = {tau_m!r}: expected a time constant >= 0 s")
        Gs = self.scaled()
        act = actuator_model(1, tm, float(delay_samples) / float(rate_hz))
        na, nu = act.nstates, Gs.ninputs
        Aa, Ba, Ca, Da = (np.asarray(M, float) for M in (act.A, act.B, act.C, act.D))
        A, B, C = (np.asarray(M, float) for M in (Gs.A, Gs.B, Gs.C))
        n = A.shape[0]
        # x = [plant; actuator of input 0; actuator of input 1; ...], u -> actuator -> plant
        Af = np.zeros((n + na * nu, n + na * nu))
        Bf = np.zeros((n + na * nu, nu))
        Af[:n, :n] = A
        for j in range(nu):
            sl = slice(n + na * j, n + na * (j + 1))
            Af[sl, sl] = Aa
            Af[:n, sl] = B[:, [j]] @ Ca
            Bf[sl, j] = Ba[:, 0]
            Bf[:n, j] = B[:, j] * Da[0, 0]
        Cf = np.hstack([C, np.zeros((C.shape[0], na * nu))])
        names = list(Gs.state_labels) + [
            f"{self.input_labels[j]}_act{k}" for j in range(nu) for k in range(na)
        ]
        return ct.ss(
            Af,
            Bf,
            Cf,
            np.zeros((C.shape[0], nu)),
            states=names,
            inputs=list(Gs.input_labels),
            outputs=list(Gs.output_labels),
            name=f"{self.sys.name}_design",
        )


def _as_vehicle(vehicle, allow_flaps: bool = False) -> Vehicle:
    if isinstance(vehicle, str):
        from ..vehicles import load

        vehicle = load(vehicle)
    if not isinstance(vehicle, Vehicle):
        raise ModelError(
            f"vehicle: expected a Vehicle or a preset name, got {type(vehicle).__name__}"
        )
    if getattr(vehicle, "flaps", None) is not None and not allow_flaps:
        raise ModelError(
            f"vehicle {vehicle.name!r} has flaps: the hover loop allocates [T, τ] to rotors only"
        )
    return vehicle


def _as_scaling(scaling, vehicle) -> Scaling:
    if scaling is None:
        g = float(vehicle.g)
        I = np.asarray(vehicle.inertia, float)
        return Scaling(
            u=np.array([vehicle.mass * g, I[0, 0] * g, I[1, 1] * g, I[2, 2] * g]), y=np.ones(4)
        )
    if isinstance(scaling, Scaling):
        u, y = scaling.u, scaling.y
    elif isinstance(scaling, dict) and set(scaling) == {"u", "y"}:
        u, y = scaling["u"], scaling["y"]
    else:
        raise ModelError(
            f"scaling = {scaling!r}: expected a Scaling, a dict with 'u' and 'y', or None"
        )
    u, y = np.asarray(u, float), np.asarray(y, float)
    if (
        u.shape != (4,)
        or y.shape != (4,)
        or np.any(~(u > 0))
        or np.any(~(y > 0))
        or not np.all(np.isfinite(u))
        or not np.all(np.isfinite(y))
    ):
        raise ModelError(
            f"scaling: expected 4 positive finite input and 4 output scales, got u = {u}, y = {y}"
        )
    return Scaling(u=u, y=y)


def hover_loop_model(
    vehicle, *, scaling=None, rotor_gyro: bool = True, allow_flaps: bool = False
) -> HoverLoopModel:
    """The minimal altitude/attitude hover model of a multirotor.

    :func:`workbench.linearize.hover_model` with ``inputs="wrench"`` and outputs
    [z, phi, theta, psi], restricted to the states [z, vz, phi, theta, psi, p, q, r]; the
    other four (x, y, vx, vy) are unobservable from these outputs. The result is checked
    to be controllable and observable.

    Parameters
    ----------
    vehicle : Vehicle or str
        A multirotor without flaps, nominal rotor geometry.
    scaling : Scaling or dict, optional
        Input scales u (4,) of [T (N), τx, τy, τz (N m)] and output scales y (4,) of [z (m),
        φ, θ, ψ (rad)]. Default u = (m g, Ixx g, Iyy g, Izz g), y = (1, 1, 1): every scaled
        channel is then g/s² apart from the rotational drag k_r/I (a fraction of a rad/s).
    rotor_gyro : bool, default True
        Keep the rotors' gyroscopic coupling (zero for a balanced hover).
    allow_flaps : bool, default False
        Build the model of a flap-vectored vehicle too (τx, τy through the linearised flap
        allocation of :func:`workbench.linearize.hover_model`); the hover loop controller
        itself allocates to rotors only.

    Returns
    -------
    HoverLoopModel

    Raises
    ------
    ModelError
        A vehicle with flaps (unless ``allow_flaps``), bad scales, or a model that is not
        minimal.

    Examples
    --------
    >>> m = hover_loop_model("bebop2")
    >>> m.sys.nstates, m.output_labels, [round(float(v), 3) for v in m.scaling.u]
    (8, ['z', 'phi', 'theta', 'psi'], [4.905, 0.038, 0.038, 0.077])
    """
    veh = _as_vehicle(vehicle, allow_flaps)
    G = hover_model(veh, inputs="wrench", outputs=list(HOVER_LOOP_OUTPUTS), rotor_gyro=rotor_gyro)
    if list(G.input_labels) != list(HOVER_LOOP_INPUTS):
        raise ModelError(
            f"vehicle {veh.name!r}: the hover model has inputs {list(G.input_labels)}; "
            f"the hover loop needs {list(HOVER_LOOP_INPUTS)}"
        )
    idx = [list(G.state_labels).index(s) for s in HOVER_LOOP_STATES]
    A = np.asarray(G.A, float)[np.ix_(idx, idx)]
    B = np.asarray(G.B, float)[idx].copy()
    # the minimum-norm mixer leaves round-off (~1e-14) off the diagonal
    B[np.abs(B) < 1e-12 * np.abs(B).max()] = 0.0
    C = np.asarray(G.C, float)[:, idx]
    sys = ct.ss(
        A,
        B,
        C,
        np.zeros((4, 4)),
        states=list(HOVER_LOOP_STATES),
        inputs=list(HOVER_LOOP_INPUTS),
        outputs=list(HOVER_LOOP_OUTPUTS),
        name=f"{veh.name}_hover_loop",
    )
    check_minimal(sys, what=f"{veh.name} hover loop model")
    t = make_trim(veh, ignore_limits=True)
    wbar = np.array([float(veh.mass * veh.g), 0.0, 0.0, 0.0])
    tau_m = max(float(r.tau_m) for r in veh.rotors)
    return HoverLoopModel(
        vehicle=veh,
        sys=sys,
        trim=t,
        scaling=_as_scaling(scaling, veh),
        wrench_bar=wbar,
        tau_m=tau_m,
    )


def hover_target_loop(
    crossover: float,
    corners=None,
    rolloff_corner: float | None = None,
    *,
    n_rolloff: int = 2,
    damping: float = 0.0,
) -> ct.TransferFunction:
    r"""Integrator-type SISO target loop for a double-integrator plant.

    ``gd(s) = k/(s + a) · ∏_j (s + ω_j)/s · 1/(s/ωr + 1)^{n_rolloff}`` with k such that
    ``|gd(j ωc)| = 1``: −20 dB/decade around the crossover ωc, 20 dB/decade steeper below
    each corner ω_j < ωc, and −20 (1 + n_rolloff) dB/decade above ωr > ωc. ``a`` is the
    plant's own damping pole (k_r/I for an attitude channel, 0 for the altitude): with it
    in the target the loop-shaping weight W = G⁻¹ gd has no zero cancelling that slow
    pole, which would otherwise stay in the response to input (torque) disturbances
    (:meth:`HoverLoopModel.target_loop` puts each channel's own ``a`` on the diagonal).

    For the double integrator g/s² the controller that achieves it is
    ``K = gd s²/g ∝ ∏(s + ω_j)/s^{len(corners) − 1}`` up to the roll-off: one corner is a
    PD (proportional gain from the corner up to the crossover), two corners a PID (an
    integrator: a constant torque or thrust offset leaves no steady error). Each corner
    costs ``atan(ω_j/ωc)`` of phase at the crossover, the roll-off
    ``n_rolloff · atan(ωc/ωr)``.

    Parameters
    ----------
    crossover : float
        ωc, rad/s.
    corners : sequence of float, optional
        ω_j, rad/s, each in (0, ωc); default ``(ωc/3, ωc/5)`` (PID-like, 18° + 11° of
        phase).
    rolloff_corner : float, optional
        ωr, rad/s (default 8 ωc).
    n_rolloff : int, default 2
    damping : float, default 0
        a ≥ 0, rad/s (well below the corners).

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    ModelError
        Corners not in (0, ωc), ωr not above ωc, a bad ``n_rolloff`` or ``damping``.

    Examples
    --------
    Three integrators (the plant's two and the controller's one), unit gain at 15 rad/s:

    >>> gd = hover_target_loop(15.0, (5.0, 3.0), 80.0)
    >>> round(float(abs(gd(15j))), 12), int(np.sum(np.abs(gd.poles()) < 1e-9))
    (1.0, 3)
    """
    wc = float(crossover)
    if not (math.isfinite(wc) and wc > 0):
        raise ModelError(f"hover_target_loop: crossover = {crossover!r}: expected > 0 rad/s")
    ws = (
        (wc / 3.0, wc / 5.0) if corners is None else tuple(float(w) for w in np.atleast_1d(corners))
    )
    wr = 8.0 * wc if rolloff_corner is None else float(rolloff_corner)
    if not all(0 < w < wc for w in ws):
        raise ModelError(
            f"hover_target_loop: corners = {ws}: expected each in (0, crossover = {wc:g}) rad/s"
        )
    if not (math.isfinite(wr) and wr > wc):
        raise ModelError(
            f"hover_target_loop: rolloff_corner = {wr:g}: expected above the crossover {wc:g} rad/s"
        )
    if not (isinstance(n_rolloff, (int, np.integer)) and 0 <= n_rolloff <= 4):
        raise ModelError(
            f"hover_target_loop: n_rolloff = {n_rolloff!r}: expected an integer in 0..4"
        )
    a = float(damping)
    if not (math.isfinite(a) and 0 <= a < min(ws, default=wc)):
        raise ModelError(
            f"hover_target_loop: damping = {damping!r}: expected 0 <= a < the corners (rad/s)"
        )
    num, den = np.array([1.0]), np.array([1.0, a])
    for w in ws:
        num, den = np.polymul(num, [1.0, w]), np.polymul(den, [1.0, 0.0])
    for _ in range(n_rolloff):
        den = np.polymul(den, [1.0 / wr, 1.0])
    k = 1.0 / abs(np.polyval(num, 1j * wc) / np.polyval(den, 1j * wc))
    return ct.tf(k * num, den)


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class HoverLoopController:
    """H∞ (or any LTI) altitude and attitude inner loop at hover, allocated to rotor speeds.

    Follows the controller protocol of docs/interfaces.md (``rate_hz``, ``reset(n)``,
    ``update(t, y, ref) -> u``) and offers ``at_rate(hz)``, which rediscretises the
    continuous K (the simulator calls it at ideal fidelity with the physics rate).

    Parameters
    ----------
    vehicle : Vehicle or str
        The nominal vehicle: mass, trim thrust, effectiveness matrix, speed limits and
        thrust cap for the allocation (the simulated plant may differ, e.g. its
        asymmetric geometry at realistic fidelity).
    model : HoverLoopModel or control.StateSpace
        The linear model K was designed on (:func:`hover_loop_model`). Its output labels
        name the measured states (any of x, y, z, vx, vy, vz, phi, theta, psi, p, q, r),
        its input labels the wrench components (T, tau_x, tau_y, tau_z; the others stay
        at trim). A plain StateSpace (e.g. from ``hover_model(..., inputs="wrench")``)
        has no scaling: K then works on physical units.
    K : control.StateSpace
        ``model.noutputs`` inputs (scaled error r − y), ``model.ninputs`` outputs (scaled
        wrench deviation); negative feedback. Continuous (dt = 0: discretised at
        ``rate_hz`` with ``method`` and kept for :meth:`at_rate`) or discrete with
        dt = 1/``rate_hz``. A static gain is a StateSpace with no states.
    rate_hz : float
        Controller rate, Hz (default 1/K.dt for a discrete K; required for a continuous one).
    clipping : {"naive", "compensate", "none"}
        ``"naive"``: squared speeds clipped to [ω_min², ω_max²] one by one (zero thrust is
        the floor); ``"compensate"``: squared speeds first shifted along the thrust-only
        direction so that the torques are kept (:class:`workbench.dynamics.Mixer`);
        ``"none"``: no floor, signed speeds ``sign(w) √|w|`` limited to ±ω_max (rotors that
        can pull, ``Fidelity(reversible_rotors=True)``; impossible for fixed-pitch rotors).
        The vehicle's total-thrust cap applies to all three.
    scaled : bool, default True
        K works on ``model.scaled()`` (ignored for a plain StateSpace model).
    method : str, default "tustin"
        Discretisation of a continuous K (``control.sample_system``).
    ref_filter : sequence of float, default ()
        Poles ω_k (rad/s) of a reference prefilter ∏ ω_k/(s + ω_k) applied to every
        output's reference (step-invariant discretisation, state per vehicle, started at
        the first reference so a constant reference is not filtered). Empty: the error is
        r − y as designed. Poles at the target's low-frequency corners cancel the
        closed-loop zeros those corners put into the reference response (its overshoot),
        and slow the demand of reference steps; the feedback loop is unchanged.

    Notes
    -----
    ``ref`` in ``update`` is None (hold the origin with ψ = 0) or, per vehicle, (N, 3)
    position ``r_T`` (m), (N, 4) ``[r_T, ψ_T]``, (N, 6) ``[r_T, φ_T, θ_T, ψ_T]`` (an
    attitude reference, e.g. from an outer position loop; rad), or (N, 11)
    ``[r_T, ṙ_T, r̈_T, ψ_T, ψ̇_T]`` (velocities are references of vz-like outputs, ψ̇_T of r;
    the acceleration is not used: the loop is pure error feedback). A 1-D ref is used for
    every vehicle. φ_T, θ_T are 0 except in the 6-column form.

    Examples
    --------
    At the trim with a zero K the rotors turn at their hover speed:

    >>> import control as ct, numpy as np
    >>> from workbench.dynamics import Model
    >>> from workbench.vehicles import load
    >>> v = load("bebop2")
    >>> c = HoverLoopController(v, hover_loop_model(v), ct.ss([], [], [], np.zeros((4, 4))), rate_hz=500.0)
    >>> c.reset(1)
    >>> [round(float(w), 2) for w in c.update(0.0, Model(v).hover_state(1), None)[0]]
    [378.74, 378.74, 378.74, 378.74]
    """

    def __init__(
        self,
        vehicle,
        model,
        K: ct.StateSpace,
        *,
        rate_hz: float | None = None,
        clipping: str = "naive",
        scaled: bool = True,
        method: str = "tustin",
        ref_filter=(),
    ):
        self.vehicle = _as_vehicle(vehicle)
        if isinstance(model, HoverLoopModel):
            sys = model.sys
            sc = model.scaling if scaled else None
        elif isinstance(model, ct.StateSpace):
            sys, sc = model, None
        else:
            raise ModelError(
                f"model: expected a HoverLoopModel or a control.StateSpace, got "
                f"{type(model).__name__}"
            )
        self.model = model
        outs, ins = list(sys.output_labels), list(sys.input_labels)
        bad_o = [o for o in outs if o not in FULL_STATES]
        bad_i = [i for i in ins if i not in _WRENCH]
        if bad_o or len(set(outs)) != len(outs):
            raise ModelError(
                f"model outputs {outs}: expected distinct names among {list(FULL_STATES)}"
            )
        if bad_i or len(set(ins)) != len(ins):
            raise ModelError(f"model inputs {ins}: expected distinct names among {list(_WRENCH)}")
        self.outputs, self.inputs = tuple(outs), tuple(ins)
        if not isinstance(K, ct.StateSpace):
            raise ModelError(f"K: expected a control.StateSpace, got {type(K).__name__}")
        if K.ninputs != len(outs) or K.noutputs != len(ins):
            raise ModelError(
                f"K: expected {len(outs)} inputs and {len(ins)} outputs (the model's "
                f"outputs and inputs), got {K.ninputs} and {K.noutputs}"
            )
        if clipping not in ("naive", "compensate", "none"):
            raise ModelError(f"clipping = {clipping!r}: expected 'naive', 'compensate' or 'none'")
        self.clipping = clipping
        self.method = method
        rf = np.atleast_1d(np.asarray(ref_filter, float)) if np.size(ref_filter) else np.zeros(0)
        if rf.ndim != 1 or np.any(~(rf > 0)) or not np.all(np.isfinite(rf)):
            raise ModelError(f"ref_filter = {ref_filter!r}: expected a sequence of poles > 0 rad/s")
        self.ref_filter = tuple(float(w) for w in rf)
        self._s_y = np.ones(len(outs)) if sc is None else np.asarray(sc.y, float)
        self._s_u = np.ones(len(ins)) if sc is None else np.asarray(sc.u, float)
        self._out_idx = np.array([FULL_STATES.index(o) for o in outs])
        self._wrapped = np.array([o in _ANGLES for o in outs])
        self._in_idx = np.array([_WRENCH[i] for i in ins])
        self._mixer = Mixer(self.vehicle)
        self._w_max = self._mixer.omega_max
        self.wrench_bar = np.array([float(self.vehicle.mass * self.vehicle.g), 0.0, 0.0, 0.0])
        # wrench of every rotor at its top speed: the scale of "delivered" in last_saturated
        self._w_scale = np.abs(self._mixer.M) @ (self._w_max**2)
        self.n_rotors = len(self.vehicle.rotors)

        continuous = K.dt == 0 or K.dt is None
        if continuous:
            if rate_hz is None:
                raise ModelError("rate_hz: a continuous K needs the controller rate (Hz)")
            self.K_continuous = K
        else:
            dt = 1.0 / float(rate_hz) if rate_hz is not None else float(K.dt)
            if K.dt is not True and abs(float(K.dt) - dt) > 1e-12 * dt and K.nstates:
                raise ModelError(
                    f"K.dt = {K.dt!r} s does not match rate_hz = {rate_hz!r} Hz (dt = {dt:g} s)"
                )
            rate_hz = 1.0 / dt
            self.K_continuous = None
        try:
            rate = float(rate_hz)
        except (TypeError, ValueError):
            raise ModelError(f"rate_hz = {rate_hz!r}: expected a positive rate in Hz") from None
        if not (rate > 0 and math.isfinite(rate)):
            raise ModelError(f"rate_hz = {rate_hz!r}: expected a positive rate in Hz")
        self.rate_hz = rate
        self._set_discrete(K)
        self.reset(1)

    # ------------------------------------------------------------------ setup
    def _set_discrete(self, K) -> None:
        dt = 1.0 / self.rate_hz
        if K.nstates == 0:
            self._Ad = np.zeros((0, 0))
            self._Bd = np.zeros((0, K.ninputs))
            self._Cd = np.zeros((K.noutputs, 0))
            self._Dd = np.asarray(K.D, float)
        else:
            Kd = ct.sample_system(K, dt, method=self.method) if (K.dt == 0 or K.dt is None) else K
            self._Ad, self._Bd = np.asarray(Kd.A, float), np.asarray(Kd.B, float)
            self._Cd, self._Dd = np.asarray(Kd.C, float), np.asarray(Kd.D, float)
        #: the discrete controller the samples run (dt = 1/rate_hz)
        self.K = ct.ss(self._Ad, self._Bd, self._Cd, self._Dd, dt)

    def at_rate(self, hz: float) -> HoverLoopController:
        """A copy running at ``hz`` with K rediscretised (state reset).

        A controller built from a discrete K recovers the continuous one by the inverse
        Tustin map, so ``at_rate(rate_hz)`` gives back the same discrete K.

        Raises
        ------
        ModelError
            ``hz`` is not a positive rate, or a discrete K has a pole at z = −1.
        """
        if not (
            isinstance(hz, (int, float, np.floating, np.integer)) and hz > 0 and math.isfinite(hz)
        ):
            raise ModelError(f"at_rate: hz = {hz!r}: expected a positive rate in Hz")
        if self.K_continuous is not None:
            Kc = self.K_continuous
        elif self._Ad.shape[0]:
            Kc = tustin_to_continuous(self._Ad, self._Bd, self._Cd, self._Dd, 1.0 / self.rate_hz)
        else:
            Kc = ct.ss([], [], [], self._Dd)
        new = copy.copy(self)
        new.rate_hz = float(hz)
        new.method = self.method if self.K_continuous is not None else "tustin"
        new._set_discrete(Kc)
        new.K_continuous = Kc
        new.reset(self._n)
        return new

    def reset(self, n: int) -> None:
        """Start a batch of ``n`` vehicles (K state zeroed)."""
        if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
            raise ModelError(f"reset: n: expected an integer >= 1, got {n!r}")
        self._n = int(n)
        self._xk = np.zeros((self._n, self._Ad.shape[0]))
        self._xr = None  # reference prefilter states (n_filter, N, ny), set at the first update
        #: commanded wrench [T, τx, τy, τz] (N, 4) of the last update, before allocation
        self.last_wrench = np.tile(self.wrench_bar, (self._n, 1))
        #: (N,) bool: the last allocation did not deliver the commanded wrench (thrust cap
        #: or speed limits active)
        self.last_saturated = np.zeros(self._n, dtype=bool)

    # ---------------------------------------------------------------- signals
    def measurement(self, y) -> np.ndarray:
        """The model's outputs (N, ny) from simulator states y (N, nx): m, m/s, rad, rad/s."""
        X = np.atleast_2d(np.asarray(y, float))
        if X.ndim != 2 or X.shape[1] < 13:
            raise ModelError(f"y: expected simulator states of shape (N, >= 13), got {np.shape(y)}")
        q = X[:, 6:10]
        full = np.empty((X.shape[0], 12))
        full[:, 0:6] = X[:, 0:6]
        full[:, 6:9] = quat_to_euler(q / np.linalg.norm(q, axis=1, keepdims=True))
        full[:, 9:12] = X[:, 10:13]
        return full[:, self._out_idx]

    def reference(self, ref, n: int) -> np.ndarray:
        """The reference of the model's outputs (n, ny) from a protocol ``ref`` (see Notes)."""
        full = np.zeros((n, 12))
        if ref is not None:
            R = np.asarray(ref, float)
            if R.ndim == 1:
                R = np.broadcast_to(R, (n, R.shape[0]))
            if R.ndim != 2 or R.shape[0] != n or R.shape[1] not in (3, 4, 6, 11):
                raise SpecError(
                    "ref",
                    f"expected shape (N, 3), (N, 4), (N, 6) or (N, 11) with N = {n}, "
                    f"got {np.shape(ref)}",
                )
            full[:, 0:3] = R[:, 0:3]
            if R.shape[1] == 4:
                full[:, 8] = R[:, 3]
            elif R.shape[1] == 6:
                full[:, 6:9] = R[:, 3:6]
            elif R.shape[1] == 11:
                full[:, 3:6] = R[:, 3:6]
                full[:, 8] = R[:, 9]
                full[:, 11] = R[:, 10]
        return full[:, self._out_idx]

    def allocate(self, wrench) -> np.ndarray:
        """Rotor speeds (N, n_rotors), rad/s, for absolute wrenches [T, τx, τy, τz] (N, 4).

        Minimum-norm squared speeds M⁺ W of the effectiveness matrix M, the total-thrust
        cap, then ``clipping``.
        """
        W = np.atleast_2d(np.asarray(wrench, float))
        if self.clipping != "none":
            return self._mixer.allocate(W, self.clipping)
        W = W.copy()
        if self._mixer.thrust_cap is not None:
            W[:, 0] = np.minimum(W[:, 0], self._mixer.thrust_cap)
        w = W @ self._mixer.M_pinv.T
        return np.clip(np.sign(w) * np.sqrt(np.abs(w)), -self._w_max, self._w_max)

    def _prefilter(self, r: np.ndarray) -> np.ndarray:
        """The reference through ``ref_filter`` (angles filtered along the short way)."""
        if not self.ref_filter:
            return r
        if self._xr is None:
            self._xr = np.repeat(r[None], len(self.ref_filter), axis=0)
        dt = 1.0 / self.rate_hz
        u = r
        for k, w in enumerate(self.ref_filter):
            step = u - self._xr[k]
            step[:, self._wrapped] = _wrap(step[:, self._wrapped])
            self._xr[k] = self._xr[k] + (1.0 - math.exp(-w * dt)) * step
            u = self._xr[k]
        return u.copy()

    def update(self, t: float, y, ref) -> np.ndarray:
        """Rotor speed commands (N, n_rotors), rad/s.

        Parameters
        ----------
        t : float, s
        y : (N, nx) array
            Simulator states (possibly noisy): position, velocity (world, m, m/s),
            quaternion (scalar first, body -> world), body rates (rad/s), rotor speeds.
        ref : None or array
            See the class Notes.
        """
        X = np.atleast_2d(np.asarray(y, float))
        n = X.shape[0]
        if n != self._n:
            raise ModelError(f"update: y has {n} rows, the controller was reset for {self._n}")
        r = self._prefilter(self.reference(ref, n))
        e = r - self.measurement(X)
        e[:, self._wrapped] = _wrap(e[:, self._wrapped])
        es = e / self._s_y
        if self._Ad.shape[0]:
            vs = self._xk @ self._Cd.T + es @ self._Dd.T
            self._xk = self._xk @ self._Ad.T + es @ self._Bd.T
        else:
            vs = es @ self._Dd.T
        W = np.tile(self.wrench_bar, (n, 1))
        W[:, self._in_idx] += vs * self._s_u
        self.last_wrench = W
        u = self.allocate(W)
        got = (np.sign(u) * u * u) @ self._mixer.M.T
        self.last_saturated = np.any(np.abs(got - W) > 1e-9 * self._w_scale, axis=1)
        return u
