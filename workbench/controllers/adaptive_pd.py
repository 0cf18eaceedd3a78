"""Cascaded PD with Razinkova's adaptive terms for wind (Crazyflie study, eqs. 6–14; see
docs/studies/crazyflie_wind_and_rotor_failure.md, Razinkova adaptive terms and the choice of γ).

Wraps :class:`workbench.controllers.pd.CascadedPD`.  Each sample it advances
Ȧ_{x,y} = γ (r_T − r)_{x,y} and injects A either

* as an acceleration: r̈₁ᵈᵉˢ += A_x, r̈₂ᵈᵉˢ += A_y (``injection="acceleration"``), or
* as a torque: τ_θ += A_x, τ_φ −= A_y (``injection="torque"``, the paper's form).

Both are passed to the PD law through its acceleration feed-forward r̈_T: with the
PD law's small-angle attitude map, a torque δτ on the attitude channel equals a shift
δθ_des = δτ/(I k_p,att) of the desired attitude, i.e. a desired-acceleration shift
g (cψ δθ + sψ δφ, sψ δθ − cψ δφ) — exactly, since the inner law is linear in θ_des.

``gamma="auto"`` takes γ from :func:`workbench.adaptive.analyse_gamma` on the
linearised loop of the PD gains (maximum decay rate in the exact stability region).
"""

from __future__ import annotations

import copy

import numpy as np

from ..adaptive import AxisLoop, RazinkovaTerms, analyse_gamma
from ..errors import ModelError, SpecError
from .pd import CascadedPD, fill_reference11

__all__ = ["AdaptivePD", "axis_loops"]


def axis_loops(pd: CascadedPD) -> tuple:
    """Linearised x and y axis loops (:class:`AxisLoop`) of a CascadedPD about hover.

    x is moved by pitch (inertia I_yy), y by roll (I_xx); drag and rotational damping of
    the vehicle are included.

    Parameters
    ----------
    pd : CascadedPD
        The controller; its position and attitude gains and its vehicle are read.

    Returns
    -------
    (AxisLoop, AxisLoop)
        The x loop (pitch, I_yy) and the y loop (roll, I_xx); drag per unit mass, 1/s,
        and rate damping k_r/I, 1/s.

    Examples
    --------
    >>> import workbench as wb
    >>> pd = wb.controllers.CascadedPD(wb.vehicles.load("crazyflie21"))
    >>> x, y = wb.controllers.axis_loops(pd)
    >>> float(x.kp), float(x.kd), float(x.inertia)  # x is moved by pitch: I_yy
    (4.0, 3.0, 1.43e-05)
    """
    v = pd.vehicle
    J = np.asarray(v.inertia, dtype=float)
    drag = np.asarray(getattr(v, "drag", np.zeros(3)), dtype=float)
    k_r = np.asarray(getattr(v, "k_r", np.zeros(3)), dtype=float)
    lx = AxisLoop(
        kp=pd.kp_pos[0],
        kd=pd.kd_pos[0],
        kp_att=pd.kp_att[1],
        kd_att=pd.kd_att[1],
        inertia=J[1, 1],
        g=float(v.g),
        drag=float(drag[0]) / float(v.mass),
        rate_damping=float(k_r[1]) / J[1, 1],
    )
    ly = AxisLoop(
        kp=pd.kp_pos[1],
        kd=pd.kd_pos[1],
        kp_att=pd.kp_att[0],
        kd_att=pd.kd_att[0],
        inertia=J[0, 0],
        g=float(v.g),
        drag=float(drag[1]) / float(v.mass),
        rate_damping=float(k_r[0]) / J[0, 0],
    )
    return lx, ly


class AdaptivePD:
    """PD + Razinkova adaptive terms, following the controller protocol
    (:class:`workbench.protocols.Controller`).

    Parameters
    ----------
    vehicle : Vehicle
    gamma : float, (2,) array or "auto"
        Adaptation gain per horizontal axis; units N m/(m s) for torque injection,
        1/s³ for acceleration injection.  ``"auto"``: the analysis' choice.
    injection : {"acceleration", "torque"}
    **pd_kwargs
        Gains and options of :class:`CascadedPD` (kp_pos, kd_pos, kp_att, kd_att, rate_hz, ...).

    Attributes
    ----------
    pd : CascadedPD
    terms : RazinkovaTerms
    analysis : tuple of GammaAnalysis
        x- and y-axis analysis at the γ in use.

    Notes
    -----
    ``update(t, y, ref)`` takes ref as for CascadedPD ((N, 3), (N, 4), (N, 11) or None) and
    returns rotor speeds (N, n_rotors).  The adaptive state advances by 1/rate_hz per
    call (forward Euler); ``at_rate`` returns a copy for another rate.

    Examples
    --------
    γ = "auto" takes the largest decay rate inside the exact stability region (Crazyflie:
    γ = 1.77 1/s³, the region ends at 11.97).

    >>> import workbench as wb
    >>> ctl = wb.controllers.AdaptivePD(wb.vehicles.load("crazyflie21"), gamma="auto")
    >>> a = ctl.analysis[0]
    >>> round(float(a.gamma), 2), round(a.region[0][1], 2), a.contains(a.gamma)
    (1.77, 11.97, True)
    """

    def __init__(self, vehicle, *, gamma="auto", injection: str = "acceleration", **pd_kwargs):
        self.pd = CascadedPD(vehicle, **pd_kwargs)
        if np.linalg.norm(np.asarray(vehicle.inertia) - np.diag(np.diag(vehicle.inertia))) > 0:
            raise ModelError(
                f"AdaptivePD: vehicle {vehicle.name!r} has a non-diagonal inertia; "
                "torque-to-attitude mapping assumes a diagonal one"
            )
        self.injection = injection
        loops = axis_loops(self.pd)
        if isinstance(gamma, str):
            if gamma != "auto":
                raise SpecError(
                    "AdaptivePD.gamma", f"expected a number, two numbers or 'auto', got {gamma!r}"
                )
            self.analysis = tuple(analyse_gamma(lp, injection) for lp in loops)
            gam = np.array([a.gamma for a in self.analysis])
        else:
            gam = np.broadcast_to(np.asarray(gamma, dtype=float), (2,)).copy()
            self.analysis = tuple(
                analyse_gamma(lp, injection, gamma=float(g)) for lp, g in zip(loops, gam)
            )
        self.terms = RazinkovaTerms(gam, injection)
        J = np.asarray(vehicle.inertia, dtype=float)
        self._shift_gain = np.array(
            [
                1.0 / (J[1, 1] * self.pd.kp_att[1]),  # δθ per A_x
                1.0 / (J[0, 0] * self.pd.kp_att[0]),
            ]
        )  # −δφ per A_y
        self._g = float(vehicle.g)
        self.rate_hz = self.pd.rate_hz
        self.reset(0)

    @property
    def gamma(self) -> np.ndarray:
        return self.terms.gamma

    @property
    def stable(self) -> bool:
        """Whether γ lies in the exact linear stability region on both axes."""
        return all(a.contains(a.gamma) for a in self.analysis)

    def at_rate(self, hz: float) -> AdaptivePD:
        c = copy.copy(self)
        c.pd = self.pd.at_rate(hz)
        c.terms = copy.deepcopy(self.terms)
        c.rate_hz = float(hz)
        c.reset(0)
        return c

    def reset(self, n: int) -> None:
        self.pd.reset(n)
        self.terms.reset(int(n))
        self._ref11 = np.zeros((int(n), 11))

    def _accel_shift(self, psi):
        A = self.terms.A
        if self.injection == "acceleration":
            return A[:, 0], A[:, 1]
        dth = A[:, 0] * self._shift_gain[0]
        dph = -A[:, 1] * self._shift_gain[1]
        s, c = np.sin(psi), np.cos(psi)
        return self._g * (s * dph + c * dth), self._g * (-c * dph + s * dth)

    def update(self, t: float, y: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
        """Rotor-speed commands (N, n_rotors), rad/s."""
        n = y.shape[0]
        r11 = self._ref11
        if r11.shape[0] != n:
            raise ModelError(
                f"AdaptivePD.update: reset({r11.shape[0]}) was called, got y for N = {n}"
            )
        fill_reference11(ref, r11)
        ax, ay = self._accel_shift(r11[:, 9])
        r11[:, 6] += ax
        r11[:, 7] += ay
        u = self.pd.update(t, y, r11)
        self.terms.step(1.0 / self.rate_hz, r11[:, :2] - y[:, :2])
        return u
