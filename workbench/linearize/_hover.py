"""Analytic 12-state hover linearisation of any preset (rotors, and flaps where present).

States [x, y, z, vx, vy, vz, φ, θ, ψ, p, q, r] (world position and velocity, ZYX Euler
angles, body rates), optionally followed by the rotor speeds and flap angles when the
actuator lags are kept. At hover (R = I, ω = 0, total thrust T̄ = m g):

* ṗ = v;  v̇ = (T̄/m)[θ, −φ, 0] − (c/m) v + δF_B / m;
* [φ̇, θ̇, ψ̇] = ω;
* I ω̇ = −k_r ω + H̄ (q, −p, 0) + δτ, with H̄ = Σ s_i J_i Ω̄_i (rotor gyroscopic term).

Rotor i changes thrust by 2 k_f Ω̄_i δΩ_i and reaction by 2 s_i k_m Ω̄_i δΩ_i; flaps
(Matassini et al. eqs. (3)–(4), body z up) tilt the thrust: δF_B = T̄ (−δα₂, −δα₁, 0) acting d_V
below the centre, δτ = d_V T̄ (−δα₁, δα₂, 0).
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..dynamics.allocation import effectiveness
from ..errors import ModelError
from ._jacobian import FULL_STATES, linearize, named_ss
from ._trim import resolve_vehicle, trim as make_trim

__all__ = ["hover_model", "flap_jacobian"]


def flap_jacobian(thrust: float, d_V: float) -> np.ndarray:
    """∂[F_z, L, M, N]/∂[F, τ, α₁, α₂] at zero flap angles (Matassini et al. eq. (45), body z up).

    Parameters
    ----------
    thrust : float
        Total rotor thrust F̄, N.
    d_V : float
        Offset of the vectored force below the centre, m.

    Returns
    -------
    (4, 4) array
        Invertible for F̄ d_V ≠ 0 (det = −F̄² d_V²).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.linearize import flap_jacobian
    >>> J = flap_jacobian(10.0, 0.01)
    >>> J.shape, round(float(np.linalg.det(J)), 6)  # det = −F̄² d_V²
    ((4, 4), -0.01)
    """
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, -d_V * thrust, 0.0],
            [0.0, 0.0, 0.0, d_V * thrust],
            [0.0, 1.0, 0.0, 0.0],
        ]
    )


def hover_model(
    vehicle,
    *,
    inputs: str = "rotors",
    outputs=None,
    actuators: bool = False,
    rotor_gyro: bool = True,
    method: str = "analytic",
    geometry: str = "nominal",
) -> ct.StateSpace:
    """12-state hover linearisation of a vehicle.

    Parameters
    ----------
    vehicle : Vehicle or str
    inputs : {"rotors", "wrench"}
        ``"rotors"``: rotor speed deviations δΩ (rad/s), then flap angles (rad).
        ``"wrench"``: [T (N), τx, τy, τz (N m)] through the minimum-norm mixer; for the
        flap-vectored vehicle τx, τy come from the flaps through the linearised flap
        allocation (docs/studies/spherical_uav_nndob.md, eq. (46)).
    outputs : sequence of str, optional
        State names to output (default every state).
    actuators : bool
        Append rotor speeds (and flap angles) as states with their first-order lags;
        inputs are then the commands (``inputs="rotors"`` only).
    rotor_gyro : bool
        Include the rotor inertia terms: the gyroscopic coupling (zero for balanced hover
        spins) and, with ``actuators``, the reaction to rotor acceleration on the yaw rate.
    method : {"analytic", "numerical"}
        ``"numerical"`` returns :func:`linearize` of the simulator at the hover trim.
    geometry : {"nominal", "sil"}
        Rotor set (``"sil"``: ``vehicle.sil_rotors`` where the vehicle has them).

    Returns
    -------
    control.StateSpace
        Named states [x, y, z, vx, vy, vz, phi, theta, psi, p, q, r, (Omega1.., alpha1..)].

    Examples
    --------
    Bebop 2 (docs/studies/bebop2_sil.md, vehicle data): v̇x = g θ, and 1/m on the thrust channel.

    >>> from workbench.linearize import hover_model
    >>> G = hover_model("bebop2", inputs="wrench")
    >>> [round(float(v), 2) for v in (G.A[3, 7], G.B[5, 0], G.B[9, 1])]
    [9.81, 2.0, 257.07]
    """
    veh = resolve_vehicle(vehicle, geometry)
    if method == "numerical":
        return linearize(
            veh,
            make_trim(veh, ignore_limits=True),
            inputs=inputs,
            outputs=outputs,
            actuators=actuators,
            rotor_gyro=rotor_gyro,
        )
    if method != "analytic":
        raise ModelError(f"method = {method!r}: expected 'analytic' or 'numerical'")
    if inputs not in ("rotors", "wrench"):
        raise ModelError(f"inputs = {inputs!r}: expected 'rotors' or 'wrench'")
    if actuators and inputs != "rotors":
        raise ModelError(f"actuators=True needs inputs='rotors', got inputs={inputs!r}")
    t = make_trim(veh, ignore_limits=True)
    m = veh.mass
    I = np.array(veh.inertia, dtype=float)  # (3, 3), checked by Vehicle
    Iinv = np.linalg.inv(I)
    k_r = np.array(veh.k_r, dtype=float)  # (3,), checked by Vehicle
    drag = np.asarray(getattr(veh, "drag", np.zeros(3)), float)
    rotors = veh.rotors
    nr = len(rotors)
    flaps = getattr(veh, "flaps", None)
    nf = 0 if flaps is None else int(flaps.count)
    T_bar = float(np.sum(t.forces))
    Om = t.speeds

    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 3:6] = -np.diag(drag) / m
    A[3, 7] = T_bar / m
    A[4, 6] = -T_bar / m
    A[6:9, 9:12] = np.eye(3)
    Jw = -np.diag(k_r)
    if rotor_gyro:
        H = float(sum(r.spin * r.inertia * w for r, w in zip(rotors, Om)))
        Jw = Jw + H * np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    A[9:12, 9:12] = Iinv @ Jw

    # effect of the actuators (rotor speeds, flap angles) on the 12 rows
    Mw = effectiveness(rotors)  # squared speeds -> [T, tx, ty, tz], (4, nr)
    W = Mw * (2 * Om)  # d[T, tx, ty, tz]/dOmega, (4, nr)
    if nf:
        W[1:3] = 0.0  # the simulator takes in-plane moments of a flapped vehicle from the flaps
    Bact = np.zeros((12, nr + nf))
    Bact[5, :nr] = W[0] / m
    Bact[9:12, :nr] = Iinv @ W[1:4]
    names_act = [f"Omega{i + 1}" for i in range(nr)]
    if nf:
        d_V = float(flaps.d_V)
        Bact[3, nr + 1] = -T_bar / m
        Bact[4, nr + 0] = -T_bar / m
        Bact[9:12, nr + 0] = Iinv @ np.array([-d_V * T_bar, 0.0, 0.0])
        Bact[9:12, nr + 1] = Iinv @ np.array([0.0, d_V * T_bar, 0.0])
        names_act += [f"alpha{j + 1}" for j in range(nf)]

    st_names = list(FULL_STATES)
    if actuators:
        taus = [r.tau_m for r in rotors] + ([float(flaps.tau)] * nf if nf else [])
        if min(taus) <= 0:
            raise ModelError(
                f"vehicle {veh.name!r}: actuators=True needs actuator time constants > 0, got {taus}"
            )
        n = 12 + nr + nf
        Af = np.zeros((n, n))
        Af[:12, :12] = A
        Af[:12, 12:] = Bact
        Af[12:, 12:] = -np.diag(1.0 / np.array(taus))
        B = np.zeros((n, nr + nf))
        B[12:, :] = np.diag(1.0 / np.array(taus))
        if rotor_gyro:
            # reaction to rotor acceleration: s_i J_r dOmega_i/dt about z_B, dOmega_i/dt =
            # (Omega_cmd,i - Omega_i) / tau_i
            for i, r in enumerate(rotors):
                react = Iinv[:, 2] * (r.spin * r.inertia / r.tau_m)
                Af[9:12, 12 + i] -= react
                B[9:12, i] += react
        A = Af
        st_names += names_act
        in_names = names_act
    elif inputs == "rotors":
        B = Bact
        in_names = names_act
    else:
        if nf == 0:
            rows = [i for i in range(4) if np.linalg.norm(Mw[i]) > 1e-12 * np.abs(Mw).max()]
            mix = np.diag(1.0 / (2 * Om)) @ np.linalg.pinv(Mw[rows])
            B = Bact @ mix
            in_names = [["T", "tau_x", "tau_y", "tau_z"][i] for i in rows]
        else:
            # [F, tau] from the rotors, [alpha1, alpha2] from the flaps, then the flap allocation
            mix_r = np.diag(1.0 / (2 * Om)) @ np.linalg.pinv(Mw[[0, 3]])
            B_uR = np.hstack([Bact[:, :nr] @ mix_r, Bact[:, nr:]])
            B = B_uR @ np.linalg.inv(flap_jacobian(T_bar, float(flaps.d_V)))
            in_names = ["T", "tau_x", "tau_y", "tau_z"]
    return named_ss(A, B, st_names, in_names, outputs, f"{veh.name}_hover")
