"""Trim points: hover of any vehicle, and a quadrotor's spinning hover after a rotor loss.

Both are checked against the actuator limits (rotor speed range and, where the vehicle
has one, a total-thrust cap). Rotor *numbers* in this module are 1-based, as in the papers
and the vehicle files ("rotor 4"); ``*_index`` attributes are the 0-based positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InfeasibleTrim, ModelError
from ..results import Result, jsonable
from ._frames import wrench_matrix

__all__ = ["Feasibility", "Trim", "trim", "opposite_rotor", "resolve_vehicle", "format_mass"]


def resolve_vehicle(vehicle, geometry: str = "nominal"):
    """Accept a :class:`~workbench.vehicles.Vehicle` or a preset name.

    ``geometry="sil"`` returns the vehicle with its ``sil_rotors`` (e.g. the Bebop 2's
    asymmetric RotorS positions) as its rotors, unchanged when it has none.
    """
    if isinstance(vehicle, str):
        from ..vehicles import load  # vehicles -> linearize is the allowed direction

        vehicle = load(vehicle)
    if geometry not in ("nominal", "sil"):
        raise ModelError(f"geometry = {geometry!r}: expected 'nominal' or 'sil'")
    if geometry == "sil" and getattr(vehicle, "sil_rotors", None):
        vehicle = vehicle.replace(rotors=vehicle.sil_rotors, sil_rotors=None)
    return vehicle


def format_mass(m: float) -> str:
    """'29.3 g' below 1 kg, '1.70 kg' above."""
    return f"{m * 1e3:.1f} g" if m < 1.0 else f"{m:.3g} kg"


def _rotor_list(numbers) -> str:
    numbers = [str(n) for n in numbers]
    if len(numbers) == 1:
        return f"rotor {numbers[0]}"
    return "rotors " + ", ".join(numbers[:-1]) + " and " + numbers[-1]


def opposite_rotor(vehicle, failed_rotor: int) -> int:
    """Number (1-based) of the rotor diagonally opposite ``failed_rotor`` on a quadrotor.

    The opposite rotor is the one whose arm points most nearly against the failed one's.

    Parameters
    ----------
    vehicle : Vehicle
        A quadrotor (another rotor count raises :class:`ModelError`).
    failed_rotor : int
        The failed rotor's number, 1..4.

    Returns
    -------
    int
        The opposite rotor's number, 1..4.

    Examples
    --------
    >>> import workbench as wb
    >>> wb.linearize.opposite_rotor(wb.vehicles.load("bebop2"), 4)
    2
    """
    n = len(vehicle.rotors)
    if n != 4:
        raise ModelError(
            f"vehicle {vehicle.name!r}: the rotor-failure trim needs a quadrotor, "
            f"this vehicle has {n} rotors"
        )
    if not isinstance(failed_rotor, (int, np.integer)) or not 1 <= failed_rotor <= n:
        raise ModelError(f"failed_rotor = {failed_rotor!r}: expected a rotor number 1..{n}")
    pos = np.array([np.asarray(r.position, float)[:2] for r in vehicle.rotors])
    pj = pos[failed_rotor - 1]
    cos = [
        np.dot(pj, p) / (np.linalg.norm(pj) * np.linalg.norm(p))
        if i != failed_rotor - 1
        else np.inf
        for i, p in enumerate(pos)
    ]
    return int(np.argmin(cos)) + 1


@dataclass(frozen=True, eq=False)
class Feasibility(Result):
    """Actuator-limit check of a trim.

    Attributes
    ----------
    verdict : bool
        Feasible: every active rotor inside [omega_min, omega_max] and the total thrust under
        the cap.
    limits_ignored : bool
        The trim was computed with ``ignore_limits=True`` (as in the papers).
    violating : tuple of int
        Rotor numbers (1-based) outside their speed range.
    speed_needed, speed_min, speed_max : (n_rotors,) arrays, rad/s
    thrust_needed, thrust_available : (n_rotors,) arrays, N (available = k_f ω_max²)
    total_thrust : float, N
    thrust_cap : float or None, N
    mass : float, kg
    max_feasible_mass : float, kg
        Largest mass for which the same trim fits the limits (inf if unbounded).
    min_feasible_mass : float, kg
        Smallest such mass (rotors with a minimum speed); nan if no mass works.
    explanation : str
        A sentence for reports, e.g. "rotors 1 and 3 need 2529 rad/s, limit 2500 rad/s;
        largest feasible mass 29.3 g".

    Examples
    --------
    The Crazyflie's spinning hover after a rotor loss needs 2529 rad/s on rotors 1 and 3; the
    limit is 2500 rad/s, and the largest mass that could hover this way is 29.3 g.

    >>> import workbench as wb
    >>> f = wb.linearize.trim("crazyflie21", failed_rotor=4, ignore_limits=True).feasibility
    >>> f.verdict, round(float(f.speed_needed.max()), 1), round(1000 * f.max_feasible_mass, 1)
    (False, 2529.4, 29.3)
    """

    verdict: bool
    limits_ignored: bool
    violating: tuple
    speed_needed: np.ndarray
    speed_min: np.ndarray
    speed_max: np.ndarray
    thrust_needed: np.ndarray
    thrust_available: np.ndarray
    total_thrust: float
    thrust_cap: float | None
    mass: float
    max_feasible_mass: float
    min_feasible_mass: float
    explanation: str

    def to_dict(self) -> dict:
        """JSON-able summary (the per-rotor arrays as lists: they are short)."""
        return jsonable(
            {
                "verdict": bool(self.verdict),
                "limits_ignored": bool(self.limits_ignored),
                "violating": [int(i) for i in self.violating],
                "speed_needed": [float(v) for v in self.speed_needed],
                "speed_min": [float(v) for v in self.speed_min],
                "speed_max": [float(v) for v in self.speed_max],
                "thrust_needed": [float(v) for v in self.thrust_needed],
                "thrust_available": [float(v) for v in self.thrust_available],
                "total_thrust": float(self.total_thrust),
                "thrust_cap": None if self.thrust_cap is None else float(self.thrust_cap),
                "mass": float(self.mass),
                "max_feasible_mass": float(self.max_feasible_mass),
                "min_feasible_mass": float(self.min_feasible_mass),
                "explanation": self.explanation,
            }
        )


@dataclass(frozen=True, eq=False)
class Trim(Result):
    """An equilibrium of the nonlinear model with its inputs.

    Attributes
    ----------
    vehicle : Vehicle
    kind : {"hover", "rotor_failure"}
    state : (nx,) array
        Simulator state layout: position, velocity, quaternion, body rates, rotor speeds,
        flap angles (docs/interfaces.md). Position and yaw are zero.
    input : (nu,) array
        Rotor speed commands (rad/s) then flap commands (rad).
    forces : (n_rotors,) array, N
        Rotor thrusts (the failed rotor's is 0).
    speeds : (n_rotors,) array, rad/s
    rates : (3,) array, rad/s
        Body rates [0, 0, r̄].
    r_bar : float, rad/s
        Spin rate about z_B (0 for the hover).
    wrench : (4,) array
        [f (N), τx, τy, τz (N m)] of the rotors at the trim.
    failed_rotor, opposite_rotor : int or None
        Rotor numbers (1-based) for the rotor-failure trim.
    rotor_effectiveness : (n_rotors,) array
        1 for working rotors, 0 for the lost one (for ``Env``).
    feasibility : Feasibility
    limits_ignored : bool

    Examples
    --------
    >>> import numpy as np
    >>> import workbench as wb
    >>> t = wb.linearize.trim("crazyflie21")
    >>> t.kind, np.round(t.speeds, 1).tolist(), t.feasibility.verdict
    ('hover', [1788.6, 1788.6, 1788.6, 1788.6], True)
    """

    vehicle: object
    kind: str
    state: np.ndarray
    input: np.ndarray
    forces: np.ndarray
    speeds: np.ndarray
    rates: np.ndarray
    r_bar: float
    wrench: np.ndarray
    failed_rotor: int | None
    opposite_rotor: int | None
    rotor_effectiveness: np.ndarray
    feasibility: Feasibility
    limits_ignored: bool = False
    notes: tuple = field(default=())

    @property
    def failed_index(self) -> int | None:
        """0-based index of the failed rotor."""
        return None if self.failed_rotor is None else self.failed_rotor - 1

    @property
    def opposite_index(self) -> int | None:
        """0-based index of the opposite rotor."""
        return None if self.opposite_rotor is None else self.opposite_rotor - 1

    def to_dict(self) -> dict:
        """JSON-able summary (scalars and short lists)."""
        return jsonable(
            {
                "vehicle": getattr(self.vehicle, "name", str(self.vehicle)),
                "kind": self.kind,
                "r_bar": float(self.r_bar),
                "forces": [float(v) for v in self.forces],
                "speeds": [float(v) for v in self.speeds],
                "wrench": [float(v) for v in self.wrench],
                "failed_rotor": self.failed_rotor,
                "opposite_rotor": self.opposite_rotor,
                "limits_ignored": bool(self.limits_ignored),
                "feasibility": self.feasibility.to_dict(),
            }
        )

    def arrays(self) -> dict:
        """Name -> array, for npz."""
        return {
            "state": self.state,
            "input": self.input,
            "forces": self.forces,
            "speeds": self.speeds,
            "rotor_effectiveness": self.rotor_effectiveness,
        }


def _n_flaps(vehicle) -> int:
    flaps = getattr(vehicle, "flaps", None)
    if flaps is None:
        return 0
    for name in ("count", "n", "n_flaps"):
        if hasattr(flaps, name):
            return int(getattr(flaps, name))
    try:
        return len(flaps)
    except TypeError:
        return 0


def _check_limits(vehicle, forces, active, *, context, ignore_limits) -> Feasibility:
    rotors = vehicle.rotors
    k_f = np.array([r.k_f for r in rotors], float)
    w_min = np.array([r.omega_min for r in rotors], float)
    w_max = np.array([r.omega_max for r in rotors], float)
    speeds = np.sqrt(np.maximum(forces, 0.0) / k_f)
    tol = 1e-9
    violating = tuple(
        int(i + 1)
        for i in range(len(rotors))
        if active[i] and (speeds[i] > w_max[i] * (1 + tol) or speeds[i] < w_min[i] * (1 - tol))
    )
    total = float(np.sum(forces))
    cap = getattr(vehicle, "thrust_cap", None)
    cap = None if cap is None or not np.isfinite(cap) else float(cap)
    cap_violated = cap is not None and total > cap * (1 + tol)
    m = float(vehicle.mass)
    # Every trim force scales with the mass: F_i = m f_i.
    f = forces / m
    upper = [k_f[i] * w_max[i] ** 2 / f[i] for i in range(len(rotors)) if active[i] and f[i] > 0]
    if cap is not None and total > 0:
        upper.append(cap / (total / m))
    lower = [k_f[i] * w_min[i] ** 2 / f[i] for i in range(len(rotors)) if active[i] and f[i] > 0]
    zero_below_min = any(active[i] and f[i] <= 0 and w_min[i] > 0 for i in range(len(rotors)))
    m_max = min(upper) if upper else np.inf
    m_min = max(lower) if lower else 0.0
    if zero_below_min or m_min > m_max:
        m_max, m_min = np.nan, np.nan
    feasible = not violating and not cap_violated
    t_avail = k_f * w_max**2
    parts = []
    high = [i for i in violating if speeds[i - 1] > w_max[i - 1]]
    low = [i for i in violating if i not in high]
    if high:
        need = speeds[high[0] - 1]
        parts.append(
            f"{_rotor_list(high)} need {need:.0f} rad/s ({forces[high[0] - 1]:.4g} N), "
            f"limit {w_max[high[0] - 1]:.0f} rad/s ({t_avail[high[0] - 1]:.4g} N)"
        )
    if low:
        parts.append(
            f"{_rotor_list(low)} need {speeds[low[0] - 1]:.0f} rad/s, "
            f"minimum {w_min[low[0] - 1]:.0f} rad/s"
        )
    if cap_violated:
        parts.append(f"total thrust {total:.4g} N exceeds the cap {cap:.4g} N")
    mass_txt = (
        f"largest feasible mass {format_mass(m_max)}"
        if np.isfinite(m_max)
        else ("no mass is feasible" if np.isnan(m_max) else "no upper mass limit")
    )
    if feasible:
        active_idx = [i for i in range(len(rotors)) if active[i] and forces[i] > 0]
        top = max(active_idx, key=lambda i: speeds[i] / w_max[i]) if active_idx else 0
        msg = (
            f"{context}: feasible; highest rotor speed {speeds[top]:.0f} rad/s "
            f"(rotor {top + 1}, limit {w_max[top]:.0f} rad/s, {100 * speeds[top] / w_max[top]:.0f} %), "
            f"total thrust {total:.4g} N"
            + (f" (cap {cap:.4g} N)" if cap is not None else "")
            + f"; {mass_txt} (vehicle {format_mass(m)})"
        )
    else:
        msg = (
            f"{context}: trim infeasible: "
            + "; ".join(parts)
            + f"; {mass_txt} (vehicle {format_mass(m)})"
        )
        if ignore_limits:
            msg += " [limits ignored on request]"
    return Feasibility(
        verdict=feasible,
        limits_ignored=bool(ignore_limits),
        violating=violating,
        speed_needed=speeds,
        speed_min=w_min,
        speed_max=w_max,
        thrust_needed=np.asarray(forces, float),
        thrust_available=t_avail,
        total_thrust=total,
        thrust_cap=cap,
        mass=m,
        max_feasible_mass=float(m_max),
        min_feasible_mass=float(m_min),
        explanation=msg,
    )


def trim(
    vehicle,
    failed_rotor: int | None = None,
    *,
    ignore_limits: bool = False,
    geometry: str = "nominal",
) -> Trim:
    """Hover trim of a vehicle, or a quadrotor's spinning hover after losing one rotor.

    Hover: level attitude, zero rates; rotor thrusts are the minimum-norm solution of
    ``wrench_matrix(vehicle) @ F = [m g, 0, 0, 0]`` (equal thrusts on symmetric vehicles),
    flaps at zero.

    Spinning hover (Lanzon, Freddi and Longhi; docs/studies/crazyflie_wind_and_rotor_failure.md,
    spinning hover and feasibility): rotor ``failed_rotor`` at
    zero speed; the three others satisfy Σ F = m g and zero roll/pitch moment, which on a
    symmetric quadrotor puts the opposite rotor at zero thrust and the other two at m g / 2.
    The reaction moment τ_z = s d m g is balanced by rotational drag, r̄ = τ_z / k_r,z
    (= m g d / k_r for a "+" Crazyflie losing rotor 4).

    Parameters
    ----------
    vehicle : Vehicle or str
        A vehicle or a preset name.
    failed_rotor : int, optional
        Number (1-based) of the lost rotor; quadrotors only.
    ignore_limits : bool
        Return an infeasible trim instead of raising (the papers ignore saturation); the
        result records it in ``limits_ignored`` and ``feasibility``.
    geometry : {"nominal", "sil"}
        Rotor set: the nominal one or ``vehicle.sil_rotors`` (the trim's ``vehicle`` is then
        the vehicle with those rotors).

    Returns
    -------
    Trim

    Raises
    ------
    InfeasibleTrim
        If a rotor needs a speed outside [omega_min, omega_max] or the total thrust exceeds
        the cap; ``details`` holds the numbers (see :class:`Feasibility`).
    ModelError
        For a vehicle that has no such equilibrium.

    Examples
    --------
    >>> from workbench.linearize import trim
    >>> t = trim("bebop2", failed_rotor=1)
    >>> t.feasibility.verdict, round(float(t.speeds[1]), 1)
    (True, 535.6)
    """
    vehicle = resolve_vehicle(vehicle, geometry)
    n = len(vehicle.rotors)
    m, g = float(vehicle.mass), float(vehicle.g)
    M = wrench_matrix(vehicle)
    inertia = np.array(vehicle.inertia, dtype=float)  # (3, 3), checked by Vehicle
    k_r = np.array(vehicle.k_r, dtype=float)  # (3,), checked by Vehicle
    active = np.ones(n, bool)
    notes = []
    if failed_rotor is None:
        kind, opp = "hover", None
        target = np.array([m * g, 0.0, 0.0, 0.0])
        forces, *_ = np.linalg.lstsq(M, target, rcond=None)
        res = M @ forces - target
        if np.linalg.norm(res) > 1e-9 * m * g:
            raise ModelError(
                f"vehicle {vehicle.name!r}: the rotors cannot produce the hover wrench "
                f"[mg, 0, 0, 0] (residual {res})"
            )
        r_bar = 0.0
        context = f"{vehicle.name} hover"
    else:
        opp = opposite_rotor(vehicle, failed_rotor)
        j = failed_rotor - 1
        active[j] = False
        rem = [i for i in range(n) if i != j]
        A = M[:3, rem]
        if abs(np.linalg.det(A)) < 1e-12 * np.abs(A).max() ** 3:
            raise ModelError(
                f"vehicle {vehicle.name!r}: with rotor {failed_rotor} lost the other three "
                "cannot set thrust and both tilting moments independently"
            )
        sol = np.linalg.solve(A, [m * g, 0.0, 0.0])
        forces = np.zeros(n)
        forces[rem] = sol
        forces[np.abs(forces) < 1e-12 * m * g] = 0.0
        if np.any(forces < 0):
            neg = [int(i + 1) for i in np.nonzero(forces < 0)[0]]
            raise InfeasibleTrim(
                f"{vehicle.name}, rotor {failed_rotor} lost (spinning hover): trim infeasible: "
                f"{_rotor_list(neg)} would need {forces[neg[0] - 1]:.4g} N of thrust (a rotor "
                "cannot push down, at any mass or speed limit); this holds even with limits ignored",
                details={
                    "verdict": False,
                    "violating": neg,
                    "thrust_needed": [float(f) for f in forces],
                    "mass": m,
                    "max_feasible_mass": float("nan"),
                },
            )
        tau_z = float(M[3] @ forces)
        if k_r[2] <= 0:
            raise ModelError(
                f"vehicle {vehicle.name!r}: k_r[2] = {k_r[2]!r}; the spinning hover needs yaw "
                "rotational drag k_r,z > 0 to balance the reaction moment"
            )
        r_bar = tau_z / k_r[2]
        ez = inertia[:, 2]
        if np.linalg.norm(ez[:2]) > 1e-12 * ez[2]:
            raise ModelError(
                f"vehicle {vehicle.name!r}: products of inertia I_xz, I_yz = {ez[:2]} make a "
                "steady spin about z_B impossible"
            )
        context = f"{vehicle.name}, rotor {failed_rotor} lost (spinning hover)"
        kind = "rotor_failure"
    feas = _check_limits(vehicle, forces, active, context=context, ignore_limits=ignore_limits)
    if not feas.verdict and not ignore_limits:
        raise InfeasibleTrim(feas.explanation, details=feas.to_dict())
    k_f = np.array([r.k_f for r in vehicle.rotors], float)
    speeds = np.sqrt(np.maximum(forces, 0.0) / k_f)
    n_flaps = _n_flaps(vehicle)
    rates = np.array([0.0, 0.0, r_bar])
    state = np.concatenate([np.zeros(6), [1.0, 0.0, 0.0, 0.0], rates, speeds, np.zeros(n_flaps)])
    u = np.concatenate([speeds, np.zeros(n_flaps)])
    eff = active.astype(float)
    return Trim(
        vehicle=vehicle,
        kind=kind,
        state=state,
        input=u,
        forces=forces,
        speeds=speeds,
        rates=rates,
        r_bar=float(r_bar),
        wrench=M @ forces,
        failed_rotor=failed_rotor,
        opposite_rotor=opp,
        rotor_effectiveness=eff,
        feasibility=feas,
        limits_ignored=bool(ignore_limits),
        notes=tuple(notes),
    )
