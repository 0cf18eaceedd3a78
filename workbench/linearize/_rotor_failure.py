"""The reduced model of a quadrotor that has lost one rotor (Lanzon, Freddi and Longhi 2014).

See docs/studies/crazyflie_wind_and_rotor_failure.md, rotor-failure model. States
x = [φ, θ, p, q, r − r̄], inputs u = [u_f − m g, τ_c, τ_r − τ̄_r], outputs y = [φ, θ, r − r̄].
τ_c is the in-plane moment the two rotors of the remaining pair set freely (τ_q on a "+"
quadrotor that lost rotor 2 or 4); the other in-plane moment is fixed by (u_f, τ_r) through the
opposite rotor: τ_p = σ[(L/2) u_f − (L/(2d)) τ_r] on the "+" Crazyflie. Everything is computed
from the rotor geometry, so any quadrotor and any failed rotor work, and the "+"-layout closed
forms of that page come out as special cases.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..errors import ModelError
from ..results import Result, jsonable
from ._frames import euler_from_quat, wrench_matrix
from ._trim import Trim, resolve_vehicle, trim

__all__ = ["Scaling", "RotorFailureModel", "rotor_failure_model"]

STATES = ("phi", "theta", "p", "q", "dr")
OUTPUTS = ("phi", "theta", "dr")


def _skew(v):
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True, eq=False)
class Scaling(Result):
    """Input and output scales for loop shaping: G_s = diag(1/y) G diag(u).

    Attributes
    ----------
    u : (3,) array
        Scale of [u_f − mg (N), τ_c (N m), τ_r − τ̄_r (N m)]; default (m g, m g L, m g d).
    y : (3,) array
        Scale of [φ (rad), θ (rad), r − r̄ (rad/s)]; default (1, 1, 1).

    Examples
    --------
    The default input scales are (m g, m g L, m g d): for the Crazyflie 0.2943 N, ...

    >>> import numpy as np
    >>> import workbench as wb
    >>> rf = wb.linearize.rotor_failure_model("crazyflie21", failed_rotor=4, ignore_limits=True)
    >>> np.round(rf.scaling.u, 6).tolist(), rf.scaling.y.tolist()
    ([0.2943, 0.013538, 0.000998], [1.0, 1.0, 1.0])
    """

    u: np.ndarray
    y: np.ndarray

    def to_dict(self) -> dict:
        return jsonable({"u": self.u, "y": self.y})


@dataclass(frozen=True, eq=False)
class RotorFailureModel(Result):
    """Reduced spinning-hover model of a quadrotor with one rotor lost.

    Attributes
    ----------
    sys : control.StateSpace
        (A_r, B_r, C, 0): 5 states [phi, theta, p, q, dr], inputs [du_f, dtau_c, dtau_r]
        (``dtau_c`` is named ``dtau_q`` or ``dtau_p`` when it lies on a body axis),
        outputs [phi, theta, dr]. Units rad, rad/s, N, N m.
    trim : Trim
        The spinning-hover trim (full simulator state and inputs).
    r_bar : float, rad/s
    sigma : int
        +1 or −1: sign with which the opposite rotor's thrust enters the dependent
        in-plane moment measured about its nearest positive body axis (x on a tie, as on
        an "x" quadrotor): +1 for rotor 4 lost, −1 for rotor 2 lost on the "+" Crazyflie
        (the paper's printed B_r is the rotor-4 case; see the corrections of
        docs/studies/crazyflie_wind_and_rotor_failure.md).
    failed_rotor, opposite_rotor : int
        Rotor numbers (1-based).
    pair : tuple of int
        The two remaining rotors that carry m g / 2 each, (a, b), a < b. In general
        τ_c = ``control_axis`` · Σ r_i × F_i over the pair; on the symmetric "+" Crazyflie that
        is τ_c = τ_q = L (F_b − F_a) with rotor 2 or 4 lost (pair (1, 3)) and
        τ_c = τ_p = L (F_a − F_b) with rotor 1 or 3 lost (pair (2, 4)).
    control_axis, dependent_axis : (3,) arrays
        Unit body vectors of the free moment τ_c and of the dependent one.
    arm : float, m
        Distance of the pair rotors from the centre (L).
    d : float, m
        k_m / k_f.
    u_bar : (3,) array
        Trim of the absolute inputs [u_f, τ_c, τ_r] = [m g, 0, τ̄_r].
    forces_bar, speeds_bar : (4,) arrays
        Trim rotor thrusts (N) and speeds (rad/s); the failed and opposite rotors are 0.
    G : (3, 3) array
        [u_f, τ_c, τ_r] = G @ F_rem, F_rem the thrusts of the remaining rotors (ascending
        numbers).
    T_u : (3, 3) array
        Body moment [τx, τy, τz] = τ̄ + T_u @ ũ for an input deviation ũ.
    inertia : (3, 3) array, kg m²
    k_r : (3,) array, N m s
    rotor_gyro : bool
        Whether A_r holds the rotors' gyroscopic coupling H̄ (q, −p, 0), H̄ = Σ s_i J_i Ω̄_i.
    h_bar : float, N m s
        H̄.
    scaling : Scaling

    Examples
    --------
    The Crazyflie after losing rotor 4 (limits ignored, as the paper did): it spins at
    r̄ = m g d / k_r ≈ 91 rad/s.

    >>> import workbench as wb
    >>> rf = wb.linearize.rotor_failure_model("crazyflie21", failed_rotor=4, ignore_limits=True)
    >>> round(rf.r_bar, 2), rf.A.shape, rf.B.shape, rf.C.shape
    (90.96, (5, 5), (5, 3), (3, 5))
    """

    sys: ct.StateSpace
    trim: Trim
    r_bar: float
    sigma: int
    failed_rotor: int
    opposite_rotor: int
    pair: tuple
    control_axis: np.ndarray
    dependent_axis: np.ndarray
    arm: float
    d: float
    u_bar: np.ndarray
    forces_bar: np.ndarray
    speeds_bar: np.ndarray
    G: np.ndarray
    T_u: np.ndarray
    inertia: np.ndarray
    k_r: np.ndarray
    rotor_gyro: bool
    h_bar: float
    scaling: Scaling

    # ----------------------------------------------------------------- matrices
    @property
    def A(self) -> np.ndarray:
        """A_r, (5, 5)."""
        return np.asarray(self.sys.A)

    @property
    def B(self) -> np.ndarray:
        """B_r, (5, 3)."""
        return np.asarray(self.sys.B)

    @property
    def C(self) -> np.ndarray:
        """C, (3, 5)."""
        return np.asarray(self.sys.C)

    @property
    def vehicle(self):
        return self.trim.vehicle

    @property
    def remaining(self) -> tuple:
        """Numbers (1-based, ascending) of the three working rotors."""
        return tuple(i for i in range(1, 5) if i != self.failed_rotor)

    @property
    def limits_ignored(self) -> bool:
        return self.trim.limits_ignored

    @property
    def feasibility(self):
        return self.trim.feasibility

    def scaled(self) -> ct.StateSpace:
        """The scaled plant diag(1/s_y) G diag(s_u) for loop shaping."""
        Su, Sy = np.diag(self.scaling.u), np.diag(1.0 / self.scaling.y)
        return ct.ss(
            self.A,
            self.B @ Su,
            Sy @ self.C,
            np.zeros((3, 3)),
            states=list(STATES),
            inputs=[f"{n}_s" for n in self.sys.input_labels],
            outputs=[f"{n}_s" for n in OUTPUTS],
            name=f"{self.sys.name}_scaled",
        )

    # ------------------------------------------------------- force / speed maps
    def forces_from_input(self, u) -> np.ndarray:
        """Rotor thrusts (..., 4) in N from absolute inputs u = [u_f, τ_c, τ_r] (..., 3).

        The failed rotor's entry is 0. Negative values are returned as they are (clip
        where the actuators are modelled).
        """
        u = np.asarray(u, float)
        rem = np.linalg.solve(self.G, u.reshape(-1, 3).T).T
        out = np.zeros((rem.shape[0], 4))
        out[:, [i - 1 for i in self.remaining]] = rem
        return out.reshape(u.shape[:-1] + (4,))

    def input_from_forces(self, forces) -> np.ndarray:
        """Absolute inputs [u_f, τ_c, τ_r] (..., 3) from rotor thrusts (..., 4), N."""
        F = np.asarray(forces, float)
        rem = F[..., [i - 1 for i in self.remaining]]
        return rem @ self.G.T

    def speeds_from_forces(self, forces) -> np.ndarray:
        """Rotor speeds Ω = sqrt(max(F, 0) / k_f) (..., 4), rad/s."""
        k_f = np.array([r.k_f for r in self.vehicle.rotors])
        return np.sqrt(np.maximum(np.asarray(forces, float), 0.0) / k_f)

    def forces_from_speeds(self, speeds) -> np.ndarray:
        """Rotor thrusts k_f Ω² (..., 4), N."""
        k_f = np.array([r.k_f for r in self.vehicle.rotors])
        return k_f * np.asarray(speeds, float) ** 2

    def speeds_from_input(self, u) -> np.ndarray:
        """Rotor speeds (..., 4) from absolute inputs (forces clipped at 0)."""
        return self.speeds_from_forces(self.forces_from_input(u))

    def input_from_speeds(self, speeds) -> np.ndarray:
        """Absolute inputs (..., 3) produced by rotor speeds (..., 4)."""
        return self.input_from_forces(self.forces_from_speeds(speeds))

    # ---------------------------------------------------------------- states
    def state_from_full(self, x_full) -> np.ndarray:
        """Reduced state [φ, θ, p, q, r − r̄] (N, 5) from simulator states (N, nx)."""
        x = np.atleast_2d(np.asarray(x_full, float))
        eul = euler_from_quat(x[:, 6:10])
        w = x[:, 10:13]
        return np.column_stack([eul[:, 0], eul[:, 1], w[:, 0], w[:, 1], w[:, 2] - self.r_bar])

    # ------------------------------------------------------ linearising laws
    def _pieces(self, x):
        x = np.atleast_2d(np.asarray(x, float))
        w = x[:, 2:5] + np.array([0.0, 0.0, self.r_bar])
        return x, w

    def _gyro_residual(self, w):
        """ω × Iω minus its linearisation at ω̄ (rows: samples)."""
        I = self.inertia
        wbar = np.array([0.0, 0.0, self.r_bar])
        Jlin = _skew(wbar) @ I - _skew(I @ wbar)
        return np.cross(w, w @ I.T) - (w - wbar) @ Jlin.T

    def alpha(self, x, law: str = "rates") -> np.ndarray:
        """α(x) (N, 3) of the law ũ = α(x) + β(x) v (ũ = u − ū).

        Parameters
        ----------
        x : (N, 5) or (5,) array
            Reduced state.
        law : {"rates", "exact"}
            ``"rates"``: cancel the gyroscopic products so that rows 3–5 are exactly
            linear. ``"exact"``: the robust feedback linearisation, ż = A_r z + B_r v
            exactly with z = T⁻¹ ξ(x) (docs/studies/crazyflie_wind_and_rotor_failure.md,
            feedback-linearising laws).
        """
        return self.law(x, np.zeros((np.atleast_2d(x).shape[0], 3)), law)

    def beta(self, x, law: str = "rates") -> np.ndarray:
        """β(x) (N, 3, 3) of the law (identity for ``"rates"``)."""
        x = np.atleast_2d(np.asarray(x, float))
        n = x.shape[0]
        if law == "rates":
            return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        if law != "exact":
            raise ModelError(f"law = {law!r}: expected 'rates' or 'exact'")
        Ninv = self._Ninv(x)
        Ti = np.linalg.inv(self.T_u)
        I, Iinv = self.inertia, np.linalg.inv(self.inertia)
        return np.einsum("ij,jk,nkl,lm,mo->nio", Ti, I, Ninv, Iinv, self.T_u)

    @staticmethod
    def _Ninv(x):
        phi, th = x[:, 0], x[:, 1]
        sf, cf, tt = np.sin(phi), np.cos(phi), np.tan(th)
        n = x.shape[0]
        out = np.zeros((n, 3, 3))
        out[:, 0, 0] = 1.0
        out[:, 0, 1] = -sf / cf * tt
        out[:, 0, 2] = -tt / cf
        out[:, 1, 1] = 1.0 / cf
        out[:, 1, 2] = sf / cf
        out[:, 2, 2] = 1.0
        return out

    def xi(self, x) -> np.ndarray:
        """ξ(x) = [φ, θ, φ̇, θ̇, r − r̄] (N, 5)."""
        x = np.atleast_2d(np.asarray(x, float))
        phi, th, p, q = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
        r = x[:, 4] + self.r_bar
        sf, cf, tt = np.sin(phi), np.cos(phi), np.tan(th)
        return np.column_stack([phi, th, p + (q * sf + r * cf) * tt, q * cf - r * sf, x[:, 4]])

    @property
    def T(self) -> np.ndarray:
        """T = ∂ξ/∂x at the equilibrium = I₅ + r̄(e₃e₂ᵀ − e₄e₁ᵀ), (5, 5)."""
        T = np.eye(5)
        T[2, 1] = self.r_bar
        T[3, 0] = -self.r_bar
        return T

    def z_from_x(self, x) -> np.ndarray:
        """Linearising coordinates z = T⁻¹ ξ(x) (N, 5) of the exact law."""
        return np.linalg.solve(self.T, self.xi(x).T).T

    def law(self, x, v, law: str = "rates") -> np.ndarray:
        """Input deviation ũ = α(x) + β(x) v (N, 3).

        Parameters
        ----------
        x : (N, 5) array
            Reduced state.
        v : (N, 3) array
            New input (units of ũ: N, N m, N m).
        law : {"rates", "exact"}
        """
        x, w = self._pieces(x)
        v = np.atleast_2d(np.asarray(v, float))
        Ti = np.linalg.inv(self.T_u)
        if law == "rates":
            return v + self._gyro_residual(w) @ Ti.T
        if law != "exact":
            raise ModelError(f"law = {law!r}: expected 'rates' or 'exact'")
        phi, th = x[:, 0], x[:, 1]
        p, q, r = w[:, 0], w[:, 1], w[:, 2]
        sf, cf, tt, ct_ = np.sin(phi), np.cos(phi), np.tan(th), np.cos(th)
        xi = self.xi(x)
        phid, thd = xi[:, 2], xi[:, 3]
        h = np.column_stack(
            [
                (q * cf - r * sf) * phid * tt + (q * sf + r * cf) * thd / ct_**2,
                -(q * sf + r * cf) * phid,
                np.zeros_like(p),
            ]
        )
        T = self.T
        A_xi = T @ self.A @ np.linalg.inv(T)
        B_xi = T @ self.B
        acc = xi @ A_xi[2:].T + v @ B_xi[2:].T - h
        wdot = np.einsum("nij,nj->ni", self._Ninv(x), acc)
        I = self.inertia
        tau_bar = np.asarray(self.trim.wrench[1:4], float)
        gyro = self.h_bar * np.column_stack([q, -p, np.zeros_like(p)]) if self.rotor_gyro else 0.0
        need = wdot @ I.T + np.cross(w, w @ I.T) + w * self.k_r - tau_bar - gyro
        return need @ Ti.T

    # ------------------------------------------------------------- results
    def to_dict(self) -> dict:
        """JSON-able summary (``poles`` complex as ``{"re": [...], "im": [...]}``)."""
        return jsonable(
            {
                "vehicle": getattr(self.vehicle, "name", ""),
                "failed_rotor": self.failed_rotor,
                "opposite_rotor": self.opposite_rotor,
                "pair": list(self.pair),
                "sigma": self.sigma,
                "r_bar": float(self.r_bar),
                "arm": float(self.arm),
                "d": float(self.d),
                "u_bar": [float(v) for v in self.u_bar],
                "forces_bar": [float(v) for v in self.forces_bar],
                "speeds_bar": [float(v) for v in self.speeds_bar],
                "inputs": list(self.sys.input_labels),
                "states": list(STATES),
                "outputs": list(OUTPUTS),
                "A": self.A.tolist(),
                "B": self.B.tolist(),
                "C": self.C.tolist(),
                "poles": np.linalg.eigvals(self.A).astype(complex),
                "rotor_gyro": bool(self.rotor_gyro),
                "scaling": self.scaling.to_dict(),
                "limits_ignored": bool(self.limits_ignored),
                "feasibility": self.feasibility.to_dict(),
            }
        )

    def arrays(self) -> dict:
        """Name -> array, for npz."""
        return {"A_r": self.A, "B_r": self.B, "C": self.C, "G": self.G, "T_u": self.T_u}


def _axis_name(axis) -> str:
    if abs(abs(axis[1]) - 1) < 1e-12:
        return "dtau_q"
    if abs(abs(axis[0]) - 1) < 1e-12:
        return "dtau_p"
    return "dtau_c"


def rotor_failure_model(
    vehicle,
    failed_rotor: int,
    *,
    ignore_limits: bool = False,
    rotor_gyro: bool = True,
    scaling: dict | Scaling | None = None,
    geometry: str = "nominal",
) -> RotorFailureModel:
    """Reduced model (A_r, B_r, C) of a quadrotor spinning in hover after a rotor loss.

    .. math::

        A_r = \\begin{bmatrix} 0 & \\bar r & 1 & 0 & 0\\\\ -\\bar r & 0 & 0 & 1 & 0\\\\
        0&0&-k_r/I_{xx} & (I_{yy}-I_{zz})\\bar r/I_{xx} & 0\\\\
        0&0&(I_{zz}-I_{xx})\\bar r/I_{yy} & -k_r/I_{yy} & 0\\\\ 0&0&0&0&-k_r/I_{zz}\\end{bmatrix},
        \\quad B_r = \\begin{bmatrix} 0\\\\0\\\\ I^{-1} T_u\\end{bmatrix}

    with T_u the map from input deviations to body moments (row 3 of B_r is
    [σL/(2I_xx), 0, −σL/(2dI_xx)] for the "+" Crazyflie losing rotor 2 or 4).

    Parameters
    ----------
    vehicle : Vehicle or str
        A quadrotor (or preset name); inertia must have I e_z ∥ e_z.
    failed_rotor : int
        Number (1-based) of the lost rotor.
    ignore_limits : bool
        Build the model even when the trim violates the actuator limits ("as in the
        paper"); recorded in ``limits_ignored``.
    rotor_gyro : bool
        Include the rotors' gyroscopic coupling (nonzero when the vehicle's rotors have
        inertia; about 13 % of (Ixx − Izz) r̄ on the Crazyflie). ``False`` gives Lanzon's
        model.
    scaling : dict or Scaling, optional
        ``{"u": (3,), "y": (3,)}``; default u = (m g, m g L, m g d), y = (1, 1, 1).
    geometry : {"nominal", "sil"}
        Rotor set (``"sil"``: ``vehicle.sil_rotors``, e.g. the Bebop 2's asymmetric one).

    Returns
    -------
    RotorFailureModel

    Raises
    ------
    InfeasibleTrim
        When the spinning hover exceeds the actuator limits and ``ignore_limits`` is False.

    Examples
    --------
    The paper's printed A_r and B_r (Crazyflie, rotor 4 lost) need k_r = 1.09727e-5 N m s
    (docs/studies/crazyflie_wind_and_rotor_failure.md, findings of the workbench):

    >>> from workbench.vehicles import load
    >>> from workbench.linearize import rotor_failure_model
    >>> cf = load("crazyflie21", k_r=[1.09727e-5] * 3)
    >>> rf = rotor_failure_model(cf, 4, ignore_limits=True, rotor_gyro=False)
    >>> round(rf.r_bar, 3), round(float(rf.A[2, 3]), 3), round(float(rf.B[2, 2]), 1), rf.sigma
    (90.959, -92.867, -474269.3, 1)
    """
    vehicle = resolve_vehicle(vehicle, geometry)
    t = trim(vehicle, failed_rotor, ignore_limits=ignore_limits)
    j, o = failed_rotor - 1, t.opposite_rotor - 1
    rem = [i for i in range(4) if i != j]
    pair = tuple(i + 1 for i in rem if i != o)
    M = wrench_matrix(vehicle)
    po = np.asarray(vehicle.rotors[o].position, float)
    e_d = np.array([po[1], -po[0], 0.0])
    e_d /= np.linalg.norm(e_d)
    e_c = np.array([-e_d[1], e_d[0], 0.0])
    if e_c[1] < -1e-12 or (abs(e_c[1]) <= 1e-12 and e_c[0] < 0):
        e_c = -e_c
    # sigma: sign of e_d on its nearest body axis.
    k = int(np.argmax(np.abs(e_d[:2]))) if abs(abs(e_d[0]) - abs(e_d[1])) > 1e-12 else 0
    sigma = int(np.sign(e_d[k]))
    P = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, e_c[0], e_c[1], 0.0], [0.0, 0.0, 0.0, 1.0]])
    G = P @ M[:, rem]
    Gi = np.linalg.inv(G)
    T_u = M[1:, rem] @ Gi
    T_u[np.abs(T_u) < 1e-12 * np.abs(T_u).max()] = 0.0  # exact zeros of the geometry
    inertia = np.array(vehicle.inertia, dtype=float)  # (3, 3), checked by Vehicle
    Iinv = np.linalg.inv(inertia)
    k_r = np.array(vehicle.k_r, dtype=float)  # (3,), checked by Vehicle
    r_bar = t.r_bar
    wbar = np.array([0.0, 0.0, r_bar])
    h_bar = float(sum(r.spin * r.inertia * w for r, w in zip(vehicle.rotors, t.speeds)))
    Jw = -(_skew(wbar) @ inertia - _skew(inertia @ wbar)) - np.diag(k_r)
    if rotor_gyro:
        Jw = Jw + h_bar * np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    A = np.zeros((5, 5))
    A[0, 1], A[0, 2] = r_bar, 1.0
    A[1, 0], A[1, 3] = -r_bar, 1.0
    A[2:, 2:] = Iinv @ Jw
    B = np.zeros((5, 3))
    B[2:, :] = Iinv @ T_u
    C = np.zeros((3, 5))
    C[0, 0] = C[1, 1] = C[2, 4] = 1.0
    in_names = ["du_f", _axis_name(e_c), "dtau_r"]
    sys = ct.ss(
        A,
        B,
        C,
        np.zeros((3, 3)),
        states=list(STATES),
        inputs=in_names,
        outputs=list(OUTPUTS),
        name=f"{vehicle.name}_rotor{failed_rotor}_lost",
    )
    m, g = float(vehicle.mass), float(vehicle.g)
    arm = float(
        np.mean([np.linalg.norm(np.asarray(vehicle.rotors[i - 1].position)[:2]) for i in pair])
    )
    d = float(vehicle.rotors[pair[0] - 1].k_m / vehicle.rotors[pair[0] - 1].k_f)
    if scaling is None:
        scaling = Scaling(u=np.array([m * g, m * g * arm, m * g * d]), y=np.ones(3))
    elif not isinstance(scaling, Scaling):
        su = np.asarray(scaling.get("u", [m * g, m * g * arm, m * g * d]), float)
        sy = np.asarray(scaling.get("y", np.ones(3)), float)
        if su.shape != (3,) or sy.shape != (3,) or np.any(su <= 0) or np.any(sy <= 0):
            raise ModelError(
                f"scaling = {scaling!r}: expected {{'u': 3 positive scales, 'y': 3 positive scales}}"
            )
        scaling = Scaling(u=su, y=sy)
    u_bar = G @ t.forces[rem]
    u_bar[np.abs(u_bar) < 1e-14 * m * g] = 0.0
    return RotorFailureModel(
        sys=sys,
        trim=t,
        r_bar=r_bar,
        sigma=sigma,
        failed_rotor=failed_rotor,
        opposite_rotor=t.opposite_rotor,
        pair=pair,
        control_axis=e_c,
        dependent_axis=e_d,
        arm=arm,
        d=d,
        u_bar=u_bar,
        forces_bar=t.forces.copy(),
        speeds_bar=t.speeds.copy(),
        G=G,
        T_u=T_u,
        inertia=inertia,
        k_r=k_r,
        rotor_gyro=bool(rotor_gyro),
        h_bar=h_bar,
        scaling=scaling,
    )
