"""Position hold in wind for a quadrotor that has lost a rotor: an outer position loop with
Razinkova adaptive terms around the rotor-failure inner loop (Lanzon, Freddi and Longhi's
spinning hover; Razinkova's integral wind terms).

The vehicle spins about its body z axis at r ≈ r̄ and can only push along its thrust axis, so
the horizontal force comes from tilting that axis.  A world-fixed thrust direction n_w seen in
the yaw frame of the spinning body rotates at −r: with ZYX Euler angles (the inner loop's
measurement) the yaw-frame horizontal thrust direction is (cφ sθ, −sφ), and holding
n_w needs

    (cφ sθ, −sφ, cφ cθ) = Rz(−ψ) n_w,   i.e.  φ_ref = −asin(n_b,y),  θ_ref = atan2(n_b,x, n_b,z).

These references rotate at the spin rate; the reduced model has its undamped tilt mode
exactly there (φ̇ = p + r θ, θ̇ = q − r φ: a body spinning about a fixed tilted axis, p = q = 0),
so the inner loop's gain is infinite at that frequency and the body-frame reference is tracked
without steady error.  The outer loop, every sample:

1. a_des = −k_p (p − p_ref) − k_d (v − v_ref) + A (horizontal, world frame), limited to
   g tan(tilt_max);
2. n_w = (a_des, g)/‖(a_des, g)‖, rotated by the measured yaw (optionally advanced by
   ``yaw_lead`` samples of the measured spin rate) into (φ_ref, θ_ref);
3. the inner loop (:class:`~workbench.controllers.RotorFailureController`) gets
   [φ_ref, θ_ref, 0, z_ref] and does the rest (its altitude loop divides by cφ cθ, so the
   horizontal acceleration is exactly a_des at rest);
4. Ȧ = γ (p_ref − p) (forward Euler), the adaptive estimate of −F/m, F the constant force.

Analysis (:func:`tilt_response`, :func:`fit_tilt_response`, :func:`outer_loop_matrix`,
:func:`full_loop_matrix`, :func:`analyse_outer_gamma`): the closed inner loop's 2×2 tilt
response T_b(s) written on complex tilts z = θ − jφ is P(s) z + Q(s) z̄; in the world frame
(ψ = r̄ t) the P part becomes the complex-coefficient P_w(s) = P(s − j r̄), and the Q part is
modulated to 2 r̄ (its size is reported).  P_w is fitted by a low-order complex rational model,
which with the double integrator and the PD gives the reduced outer loop on which γ is chosen
(largest decay rate inside its exact stability interval, as for the hover PD).  Because the
outer loop is isotropic, the full linear closed loop (design plant with actuators, the reduced
K, the outer loop) is time-invariant in the frame that spins with the body, and
:func:`full_loop_matrix` gives it for an eigenvalue check.  Check it on every plant the loop
is flown on: a K shaped on the plant with motor lag and delay has phase lead that, flown on
instantaneous motors, lifts P_w above 1 (for the Bebop 2's as-built design |P_w| peaks at 1.5
near −4 rad/s), and outer gains stable on the design plant can be unstable there.  The flown
loop is smooth at the trim only while the rotor opposite the lost one stays off its
zero-thrust floor (with the nominal rotors it trims on the floor and clips on alternate
half-turns of a tilt command, a few percent of the linear response); clipping in a large
transient rotates the loop further, so the rotation margin of :func:`rotation_margin` is
needed on both sides.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from ..adaptive import RazinkovaTerms
from ..dynamics import quat_to_euler
from ..errors import ModelError, SynthesisError
from ..results import Result

__all__ = [
    "RotorFailurePositionController",
    "TiltFit",
    "OuterGammaAnalysis",
    "tilt_response",
    "fit_tilt_response",
    "outer_loop_matrix",
    "full_loop_matrix",
    "analyse_outer_gamma",
    "rotation_margin",
    "pd_static_offset",
]

_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def _cplx(c) -> np.ndarray:
    """The real 2×2 matrix of multiplication by the complex number c on (Re, Im)."""
    return np.array([[c.real, -c.imag], [c.imag, c.real]])


def _embed(M) -> np.ndarray:
    """Real embedding of a complex matrix (n, m) as (2n, 2m), blocks of :func:`_cplx`."""
    M = np.atleast_2d(np.asarray(M, complex))
    out = np.zeros((2 * M.shape[0], 2 * M.shape[1]))
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            out[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = _cplx(M[i, j])
    return out


def _closed_inner(G, K):
    """State matrices of the closed inner loop (negative feedback), input r (3), output y (3)."""
    Ag, Bg, Cg, Dg = (np.atleast_2d(np.asarray(M, float)) for M in (G.A, G.B, G.C, G.D))
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(M, float)) for M in (K.A, K.B, K.C, K.D))
    if np.any(Dg):
        raise ModelError("tilt_response: the design plant must be strictly proper (D = 0)")
    ng, nk = Ag.shape[0], Ak.shape[0]
    Ak = Ak.reshape(nk, nk)
    Bk = Bk.reshape(nk, 3)
    Ck = Ck.reshape(3, nk)
    # u = Ck xk + Dk (r − Cg xg); xk' = Ak xk + Bk (r − Cg xg)
    A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
    B = np.vstack([Bg @ Dk, Bk])
    C = np.hstack([Cg, np.zeros((3, nk))])
    return A, B, C, ng


def tilt_response(G, K, r_bar: float, omega, y_scale=(1.0, 1.0, 1.0)):
    """World-frame tilt response of the closed inner loop, P_w(jω) = P(j(ω − r̄)), and |Q|.

    Parameters
    ----------
    G : control.StateSpace
        Design plant, inputs the (scaled) [u_f, τ_c, τ_r], outputs the scaled
        [φ, θ, r − r̄]; strictly proper.
    K : control.StateSpace
        Continuous controller, negative feedback u = K (r − y) on the scaled signals.
    r_bar : float
        Spin rate of the design plant, rad/s.
    omega : (n,) array
        World-frame frequencies, rad/s, of either sign (the response of a
        complex-coefficient system is not symmetric in ω).
    y_scale : (3,) array, optional
        Output scaling S_y: physical y = S_y · scaled y.

    Returns
    -------
    P : (n,) complex array
        The rotation-invariant part, world commanded tilt → achieved tilt.
    Q : (n,) complex array
        The part acting on the conjugate (rotation-variant; in the world frame modulated
        to 2 r̄), at the same frequencies.

    Examples
    --------
    A loop without the spinning body's tilt mode cannot hold a world-fixed tilt: for the
    integrator plant under unit feedback T(s) = 1/(s + 1), and a constant world tilt is seen by
    the body at −r̄ = 50 rad/s, so P_w(0) = T(50j) ≈ 0.02.

    >>> import control as ct, numpy as np
    >>> G = ct.ss(np.zeros((3, 3)), np.eye(3), np.eye(3), np.zeros((3, 3)))
    >>> K = ct.ss([], [], [], np.eye(3))
    >>> P, Q = tilt_response(G, K, -50.0, [0.0])
    >>> round(float(abs(P[0])), 4), float(abs(Q[0])) < 1e-12
    (0.02, True)
    """
    A, B, C, _ = _closed_inner(G, K)
    S = np.diag(np.asarray(y_scale, float))
    Si = np.diag(1.0 / np.asarray(y_scale, float))
    # (θ, −φ) = V (φ, θ)
    V = np.array([[0.0, 1.0], [-1.0, 0.0]])
    n = A.shape[0]
    P, Q = [], []
    for w in np.atleast_1d(np.asarray(omega, float)):
        s = 1j * (w - r_bar)
        M = (S @ (C @ np.linalg.solve(s * np.eye(n) - A, B)) @ Si)[:2, :2]
        M = V @ M @ V.T
        a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
        P.append(((a + d) + 1j * (c - b)) / 2)
        Q.append(((a - d) + 1j * (c + b)) / 2)
    return np.asarray(P), np.asarray(Q)


@dataclass(frozen=True, eq=False)
class TiltFit(Result):
    """A complex-coefficient rational fit of the world-frame tilt response, unit DC gain.

    P_w(s) ≈ a₀ / (sⁿ + a_{n−1} s^{n−1} + … + a₀) with complex a_k.

    Attributes
    ----------
    order : int
    den : tuple of complex
        [1, a_{n−1}, …, a₀].
    omega : (m,) array
        The fitted frequencies, rad/s.
    max_error : float
        max |P_w − fit| over them.
    poles : tuple of complex
    """

    order: int
    den: tuple
    omega: np.ndarray
    max_error: float
    poles: tuple

    def response(self, omega) -> np.ndarray:
        """The fit at jω (complex array)."""
        s = 1j * np.asarray(omega, float)
        return self.den[-1] / np.polyval(np.asarray(self.den), s)

    def real_system(self):
        """(A, B, C) real 2n-state embedding: input (n_x, n_y) commanded, output achieved.

        Returns
        -------
        tuple of arrays
            A (2n, 2n), B (2n, 2), C (2, 2n) in controllable canonical form, each complex
            coefficient acting on (x, y) as a rotation-scaling.
        """
        n = self.order
        den = np.asarray(self.den, complex)
        Ac = np.zeros((n, n), complex)
        Ac[:-1, 1:] = np.eye(n - 1)
        Ac[-1, :] = -den[::-1][:-1]
        Bc = np.zeros((n, 1), complex)
        Bc[-1, 0] = 1.0
        Cc = np.zeros((1, n), complex)
        Cc[0, 0] = den[-1]
        return _embed(Ac), _embed(Bc), _embed(Cc)


def fit_tilt_response(omega, P, order: int = 2) -> TiltFit:
    """Levy least-squares fit of a unit-DC-gain all-pole model with complex coefficients.

    Parameters
    ----------
    omega : (m,) array
        Frequencies, rad/s (both signs), where P is known.
    P : (m,) complex array
        The response (:func:`tilt_response`), P(0) = 1.
    order : int
        Number of poles n ≥ 1.

    Returns
    -------
    TiltFit

    Raises
    ------
    SynthesisError
        If the fit has a pole in the closed right half-plane.

    Examples
    --------
    A first-order lag with a rotated pole is recovered exactly.

    >>> import numpy as np
    >>> w = np.linspace(-5, 5, 41)
    >>> p = 2.0 - 0.5j
    >>> f = fit_tilt_response(w, p / (1j * w + p), order=1)
    >>> complex(np.round(f.den[-1], 9)), f.max_error < 1e-9
    ((2-0.5j), True)
    """
    w = np.asarray(omega, float)
    P = np.asarray(P, complex)
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise ModelError(f"fit_tilt_response: order = {order!r}; expected an integer >= 1")
    s = 1j * w
    # P (sⁿ + Σ a_k s^k) = a₀  ⇒  Σ_{k≥1} a_k P s^k + a₀ (P − 1) = −P sⁿ
    cols = [P - 1.0] + [P * s**k for k in range(1, order)]
    M = np.column_stack(cols)
    rhs = -P * s**order
    coef, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    den = np.concatenate([[1.0], coef[1:][::-1], [coef[0]]]) if order > 1 else np.r_[1.0, coef]
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        raise SynthesisError(
            f"fit_tilt_response: the order-{order} fit of the tilt response has poles "
            f"{np.round(poles, 3).tolist()} (not all in the left half-plane)"
        )
    fit = den[-1] / np.polyval(den, s)
    return TiltFit(
        order=int(order),
        den=tuple(complex(c) for c in den),
        omega=w,
        max_error=float(np.max(np.abs(fit - P))),
        poles=tuple(complex(p) for p in poles),
    )


def outer_loop_matrix(fit: TiltFit, kp: float, kd: float, gamma: float, drag: float = 0.0):
    """State matrix of the reduced outer loop (world frame, both horizontal axes).

    States [x, y, ẋ, ẏ, fit states (2n), A_x, A_y]; ẍ = g n − drag ẋ + F/m, with the
    achieved tilt n = P_w (a_des/g), a_des = −k_p x − k_d ẋ + A, Ȧ = −γ x (regulation).

    Parameters
    ----------
    fit : TiltFit
    kp, kd : float
        Outer PD gains, 1/s² and 1/s.
    gamma : float
        Adaptation gain, 1/s³.
    drag : float
        Translational drag over mass, 1/s.

    Returns
    -------
    (6 + 2n, 6 + 2n) array
        The state matrix; the force F/m enters the ẋ, ẏ rows (indices 2, 3).

    Examples
    --------
    With an ideal inner loop (a very fast first-order fit) each axis has the hover loop's
    s³ + k_d s² + k_p s + γ = (s + 1)(s² + 2s + 2) for k_p = 4, k_d = 3, γ = 2.

    >>> import numpy as np
    >>> fast = TiltFit(1, (1.0, 1e6), np.zeros(1), 0.0, (-1e6,))
    >>> lam = np.linalg.eigvals(outer_loop_matrix(fast, 4.0, 3.0, 2.0))
    >>> np.round(np.sort(lam.real)[-6:], 3).tolist()
    [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0]
    """
    Af, Bf, Cf = fit.real_system()
    nf = Af.shape[0]
    n = 6 + nf
    A = np.zeros((n, n))
    I2 = np.eye(2)
    ix, iv, i_f, ia = slice(0, 2), slice(2, 4), slice(4, 4 + nf), slice(4 + nf, 6 + nf)
    A[ix, iv] = I2
    A[iv, iv] = -drag * I2
    # ẍ = g C_f ξ with ξ' = A_f ξ + B_f a_des/g; the states are η = g ξ, so ẍ = C_f η and
    # η' = A_f η + B_f a_des
    A[iv, i_f] = Cf
    A[i_f, i_f] = Af
    A[i_f, ix] = -kp * Bf
    A[i_f, iv] = -kd * Bf
    A[i_f, ia] = Bf
    A[ia, ix] = -gamma * I2
    return A


def full_loop_matrix(
    G,
    K,
    r_bar: float,
    kp: float,
    kd: float,
    gamma: float,
    drag: float = 0.0,
    g: float = 9.81,
    y_scale=(1.0, 1.0, 1.0),
    rotation: float = 0.0,
    tilt_feedback: float = 0.0,
):
    """State matrix of the full linear closed loop, in the frame spinning with the body.

    States [G, K, p (2), v (2), A (2)] with p, v, A the horizontal position error, velocity and
    adaptive term in the yaw frame Rz(−r̄ t); ṗ = v − r̄ J p, v̇ = g (θ, −φ) − drag v − r̄ J v,
    Ȧ = −γ p − r̄ J A, the inner loop's reference (φ_ref, θ_ref) = (−b₂, b₁) with
    b = (−k_p p − k_d v + A)/g and the yaw-rate reference 0.  G and K are the unscaled-output
    design plant and controller as in :func:`tilt_response`.

    Parameters
    ----------
    G, K : control.StateSpace
        Design plant and continuous controller (negative feedback).
    r_bar : float
        Spin rate, rad/s.
    kp, kd, gamma : float
        Outer-loop gains (1/s², 1/s, 1/s³).
    drag : float
        Translational drag over mass, 1/s.
    g : float
        m/s².
    y_scale : (3,) array, optional
        Output scaling S_y of G (physical y = S_y · scaled y).
    rotation : float, optional
        The tilt command reaches the inner loop rotated by this angle, rad, about +z (a yaw
        measurement that is late by Δ gives r̄Δ: −0.11 rad for one 2 ms sample at r̄ = −54.5).
    tilt_feedback : float, optional
        k_a of :class:`RotorFailurePositionController`: the command is
        (1 + k_a) b − k_a n, n the achieved tilt (measured with the yaw of the same sample, so
        not rotated).

    Returns
    -------
    (n_G + n_K + 6, n_G + n_K + 6) array
        The state matrix (time-invariant).

    Examples
    --------
    A fast inner loop (T = 100/(s + 100)) without spin: each axis is close to the hover
    loop s³ + k_d s² + k_p s + γ, here s³ + 2s² + s + 0.5 (Routh–Hurwitz: stable, 2 · 1 > 0.5),
    whose slowest roots are at −0.217 ± 0.522j (the fast inner loop moves them to −0.218).

    >>> import control as ct, numpy as np
    >>> G = ct.ss(np.zeros((3, 3)), 100 * np.eye(3), np.eye(3), np.zeros((3, 3)))
    >>> K = ct.ss([], [], [], np.eye(3))
    >>> A = full_loop_matrix(G, K, 0.0, 1.0, 2.0, 0.5)
    >>> round(float(np.max(np.linalg.eigvals(A).real)), 2)
    -0.22
    """
    Acl, Bcl, Ccl, _ = _closed_inner(G, K)
    Sy = np.asarray(y_scale, float)
    Bcl, Ccl = Bcl / Sy[None, :], Sy[:, None] * Ccl
    ni = Acl.shape[0]
    n = ni + 6
    A = np.zeros((n, n))
    A[:ni, :ni] = Acl
    ka = float(tilt_feedback)
    ip, iv, ia = slice(ni, ni + 2), slice(ni + 2, ni + 4), slice(ni + 4, ni + 6)
    V = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (θ, −φ) = V (φ, θ); (φ, θ) = Vᵀ b
    # reference r = [Vᵀ b, 0], b = (−kp p − kd v + A)/g
    c, s = np.cos(rotation), np.sin(rotation)
    Bphith = (1.0 + ka) * Bcl[:, :2] @ V.T @ np.array([[c, -s], [s, c]]) / g
    # − k_a n with n = V (φ, θ): the reference (φ, θ) gets − k_a (φ, θ)
    A[:ni, :ni] -= ka * Bcl[:, :2] @ Ccl[:2]
    A[:ni, ip] = -kp * Bphith
    A[:ni, iv] = -kd * Bphith
    A[:ni, ia] = Bphith
    Rj = -r_bar * _J
    A[ip, iv] = np.eye(2)
    A[ip, ip] = Rj
    A[iv, :ni] = g * V @ Ccl[:2]
    A[iv, iv] = -drag * np.eye(2) + Rj
    A[ia, ip] = -gamma * np.eye(2)
    A[ia, ia] = Rj
    return A


def _abscissa(A) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def rotation_margin(full, limit: float = 1.5) -> tuple:
    """Interval of command rotations δ about 0 for which a loop stays stable.

    Parameters
    ----------
    full : callable
        δ → state matrix (e.g. :func:`full_loop_matrix` with ``rotation=δ``), stable at 0.
    limit : float
        Search up to ±limit rad.

    Returns
    -------
    (float, float)
        (δ_lo, δ_hi), δ_lo < 0 < δ_hi; ±limit when stable up to there.

    Examples
    --------
    Rotating the feedback of ẋ = −x by δ in the plane gives the eigenvalues −cos δ ± j sin δ:
    stable for |δ| < π/2.

    >>> import numpy as np
    >>> A = lambda d: -np.array([[np.cos(d), -np.sin(d)], [np.sin(d), np.cos(d)]])
    >>> lo, hi = rotation_margin(A, limit=3.0)
    >>> round(lo, 4), round(hi, 4)
    (-1.5708, 1.5708)
    """
    from scipy.optimize import brentq

    if _abscissa(full(0.0)) >= 0:
        raise SynthesisError("rotation_margin: the loop is unstable without rotation")
    out = []
    for sgn in (-1.0, 1.0):
        grid = np.linspace(0.0, limit, 61)[1:]
        prev, edge = 0.0, sgn * limit
        for d in grid:
            if _abscissa(full(sgn * d)) >= 0:
                edge = sgn * brentq(lambda x, k=sgn: _abscissa(full(k * x)), prev, d, xtol=1e-6)
                break
            prev = d
        out.append(float(edge))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class OuterGammaAnalysis(Result):
    """The γ analysis of the outer loop on the reduced inner loop, and the full-loop check.

    Attributes
    ----------
    gamma : float
        The γ in use, 1/s³.
    region : tuple of (float, float)
        Stable γ interval(s) of the reduced outer loop.
    decay_rate : float
        −max Re λ of the reduced loop at γ, 1/s.
    gain_margin : float
        γ_max/γ of the interval holding γ.
    full_abscissa : float
        max Re λ of the full linear closed loop at γ (must be < 0).
    full_region : tuple of (float, float)
        Stable γ interval(s) of the full linear loop (scanned), for comparison.
    """

    gamma: float
    region: tuple
    decay_rate: float
    gain_margin: float
    full_abscissa: float
    full_region: tuple

    def contains(self, gamma: float) -> bool:
        """Whether γ lies in the reduced loop's stable region."""
        return any(lo < gamma < hi for lo, hi in self.region)


def _region(Af, hi_guess: float, n: int = 300):
    """Stable intervals of γ > 0 for a family A(γ): a log scan refined by bisection."""
    from scipy.optimize import brentq

    grid = np.geomspace(hi_guess * 1e-6, hi_guess, n)
    vals = np.array([_abscissa(Af(gm)) for gm in grid])
    out, lo = [], 0.0 if vals[0] < 0 else None
    for i in range(1, n):
        if (vals[i - 1] < 0) != (vals[i] < 0):
            x = brentq(lambda gm: _abscissa(Af(gm)), grid[i - 1], grid[i], xtol=1e-12 * grid[i])
            if vals[i] < 0:
                lo = x
            else:
                out.append((float(lo), float(x)))
                lo = None
    if lo is not None:
        out.append((float(lo), float("inf")))
    return tuple(out)


def analyse_outer_gamma(
    fit: TiltFit,
    kp: float,
    kd: float,
    *,
    drag: float = 0.0,
    gamma: float | None = None,
    full=None,
) -> OuterGammaAnalysis:
    """Choose γ on the reduced outer loop (largest decay rate in its stable interval).

    Parameters
    ----------
    fit : TiltFit
        The reduced inner loop.
    kp, kd : float
        Outer PD gains.
    drag : float
        Translational drag over mass, 1/s.
    gamma : float, optional
        Analyse this γ instead of choosing one.
    full : callable, optional
        γ → state matrix of the full linear loop (:func:`full_loop_matrix`); checked at γ
        and scanned for its own interval.

    Returns
    -------
    OuterGammaAnalysis

    Raises
    ------
    SynthesisError
        If no γ > 0 stabilises the reduced loop.

    Examples
    --------
    With an ideal inner loop the region is Routh–Hurwitz's 0 < γ < k_p k_d and the best
    decay rate (k_p = 4, k_d = 3) is 1 at γ = 2.

    >>> import numpy as np
    >>> ideal = TiltFit(1, (1.0, 1e5), np.zeros(1), 0.0, (-1e5,))
    >>> a = analyse_outer_gamma(ideal, 4.0, 3.0)
    >>> round(a.region[0][1], 2), round(a.gamma, 2), round(a.decay_rate, 2)
    (12.0, 2.0, 1.0)
    """
    from scipy.optimize import minimize_scalar

    Af = lambda gm: outer_loop_matrix(fit, kp, kd, gm, drag)  # noqa: E731
    if _abscissa(Af(0.0)) >= 0 and _abscissa(Af(1e-9)) >= 0:
        raise SynthesisError(
            f"outer loop: the PD (kp = {kp:g}, kd = {kd:g}) does not stabilise the reduced "
            f"loop; no γ can"
        )
    region = _region(Af, 10.0 * kp * kd)
    if not region:
        raise SynthesisError(
            f"outer loop: no γ > 0 stabilises the reduced loop (kp = {kp:g}, kd = {kd:g})"
        )
    if gamma is None:
        lo, hi = region[0]
        hi = hi if np.isfinite(hi) else 10.0 * kp * kd
        grid = np.geomspace(max(lo, hi * 1e-6), hi, 200)[1:-1]
        vals = [-_abscissa(Af(gm)) for gm in grid]
        i = int(np.argmax(vals))
        res = minimize_scalar(
            lambda gm: _abscissa(Af(gm)),
            bounds=(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]),
            method="bounded",
            options={"xatol": 1e-10 * hi},
        )
        gamma = float(res.x)
    gamma = float(gamma)
    hold = next(((a, b) for a, b in region if a < gamma < b), None)
    gm = hold[1] / gamma if hold is not None and gamma > 0 else float("nan")
    fa, fr = float("nan"), ()
    if full is not None:
        fa = _abscissa(full(gamma))
        fr = _region(full, 10.0 * kp * kd, n=120)
    return OuterGammaAnalysis(
        gamma=gamma,
        region=region,
        decay_rate=-_abscissa(Af(gamma)),
        gain_margin=float(gm),
        full_abscissa=fa,
        full_region=fr,
    )


def pd_static_offset(force, mass: float, kp: float) -> np.ndarray:
    """Steady horizontal position offset of the PD outer loop under a constant force.

    At rest a_des = −k_p e must cancel F/m (the tilt gives exactly a_des), so e = F/(m k_p).

    Parameters
    ----------
    force : (2,) or (3,) array
        Constant force, N, world frame (x, y used).
    mass : float
        kg.
    kp : float
        Outer P gain, 1/s².

    Returns
    -------
    (2,) array
        Offset p − p_ref, m.

    Examples
    --------
    >>> pd_static_offset([0.2, 0.0, 0.0], 0.5, 2.0).tolist()
    [0.2, 0.0]
    """
    f = np.asarray(force, float)[:2]
    return f / (float(mass) * float(kp))


class RotorFailurePositionController:
    """Outer position loop (PD, optional Razinkova adaptive terms) around a rotor-failure
    inner loop, following :class:`workbench.protocols.Controller`.

    Parameters
    ----------
    inner : RotorFailureController
        The inner loop; it receives [φ_ref, θ_ref, 0, z_ref] each sample.
    kp, kd : float
        Horizontal position gains, 1/s² and 1/s.
    gamma : float
        Adaptation gain, 1/s³ (0: PD only).
    tilt_max : float
        Largest commanded tilt, rad.
    hold : (3,) array, optional
        Position to hold when the reference carries none; default the position at the first
        update after ``reset``.
    yaw_lead : float
        Controller samples by which the measured yaw is advanced, ψ + r·yaw_lead/rate_hz,
        before it rotates the tilt command (a one-sample computation delay leaves the command
        r̄/rate_hz rad behind the spinning body; 1 makes up for it).  Default 0: at the
        physics rate the sampled loop matches the continuous linear loop with no lead.
    tilt_feedback : float
        k_a ≥ 0: the tilt command is a_des + k_a (a_des − a_meas), a_meas = g n_xy/n_z the
        horizontal acceleration of the measured thrust axis, so the world-frame tilt follows
        a_des with the loop (1 + k_a) P_w/(1 + k_a P_w) instead of P_w (faster, and it pulls
        back an initial tilt before the position has moved).  Default 0.

    Notes
    -----
    ``update(t, y, ref)``: ref None (hold), (N, 1) or (N, 4) (z_ref in the last column,
    horizontal hold) or (N, 11) (position, velocity, acceleration, ψ, ψ̇; the acceleration is
    fed forward).  ``log()`` gives the adaptive term ``A`` (N, 2), m/s², whose steady value
    is −F/m for a constant horizontal force F.

    Examples
    --------
    At the trim, with no error, the inner loop's trim speeds come out.

    >>> import control as ct, numpy as np
    >>> from workbench.controllers import RotorFailureController
    >>> from workbench.linearize import rotor_failure_model
    >>> rf = rotor_failure_model("bebop2", 4)
    >>> inner = RotorFailureController(rf, ct.ss([], [], [], np.zeros((3, 3))), rate_hz=500.0)
    >>> c = RotorFailurePositionController(inner, kp=1.0, kd=1.5, gamma=0.3)
    >>> c.reset(1)
    >>> u = c.update(0.0, rf.trim.state[None], None)
    >>> bool(np.allclose(u, rf.trim.input)), c.log()["A"].shape
    (True, (1, 2))
    """

    def __init__(
        self,
        inner,
        *,
        kp: float,
        kd: float,
        gamma: float = 0.0,
        tilt_max: float = 0.35,
        hold=None,
        yaw_lead: float = 0.0,
        tilt_feedback: float = 0.0,
    ):
        for name, v in (("kp", kp), ("kd", kd)):
            if not (np.isfinite(v) and v > 0):
                raise ModelError(f"RotorFailurePositionController: {name} = {v!r}; expected > 0")
        if not (np.isfinite(gamma) and gamma >= 0):
            raise ModelError(f"RotorFailurePositionController: gamma = {gamma!r}; expected >= 0")
        if not (0 < tilt_max < np.pi / 2):
            raise ModelError(
                f"RotorFailurePositionController: tilt_max = {tilt_max!r} rad; expected in (0, π/2)"
            )
        if not (np.isfinite(yaw_lead) and yaw_lead >= 0):
            raise ModelError(
                f"RotorFailurePositionController: yaw_lead = {yaw_lead!r}; expected samples >= 0"
            )
        if not (np.isfinite(tilt_feedback) and tilt_feedback >= 0):
            raise ModelError(
                f"RotorFailurePositionController: tilt_feedback = {tilt_feedback!r}; expected >= 0"
            )
        self.yaw_lead = float(yaw_lead)
        self.tilt_feedback = float(tilt_feedback)
        self.inner = inner
        self.kp, self.kd, self.gamma = float(kp), float(kd), float(gamma)
        self.tilt_max = float(tilt_max)
        self.hold = None if hold is None else np.asarray(hold, float).reshape(3)
        self._g = float(inner.model.vehicle.g)
        self.terms = RazinkovaTerms(self.gamma, "acceleration")
        self.rate_hz = inner.rate_hz
        self.reset(1)

    def at_rate(self, hz: float) -> RotorFailurePositionController:
        """A copy at ``hz`` (the inner loop rediscretised; state reset)."""
        new = copy.copy(self)
        new.inner = self.inner.at_rate(hz)
        new.terms = copy.deepcopy(self.terms)
        new.rate_hz = new.inner.rate_hz
        new.reset(self._n)
        return new

    def reset(self, n: int) -> None:
        """Start a batch of ``n`` vehicles (inner loop, adaptive terms, hold position)."""
        self.inner.reset(n)
        self._n = int(n)
        self.terms.reset(self._n)
        self._p_hold = None if self.hold is None else np.tile(self.hold, (self._n, 1))

    def log(self) -> dict:
        """{"A": (N, 2)} the adaptive terms, m/s² (world x, y)."""
        return {"A": self.terms.A.copy()}

    def tilt_reference(self, a_xy, psi) -> np.ndarray:
        """(φ_ref, θ_ref) (N, 2) that point the thrust along (a_x, a_y, g) at yaw ψ.

        Parameters
        ----------
        a_xy : (N, 2) array
            Desired horizontal acceleration, world frame, m/s².
        psi : (N,) array
            Measured yaw (ZYX), rad.

        Returns
        -------
        (N, 2) array
            Roll and pitch references, rad.
        """
        c, s = np.cos(psi), np.sin(psi)
        ax, ay = a_xy[:, 0], a_xy[:, 1]
        bx, by = c * ax + s * ay, -s * ax + c * ay  # Rz(−ψ) a
        nrm = np.sqrt(bx**2 + by**2 + self._g**2)
        return np.column_stack([-np.arcsin(by / nrm), np.arctan2(bx, self._g)])

    def update(self, t: float, y, ref) -> np.ndarray:
        """Rotor speed commands (N, nu), rad/s."""
        X = np.atleast_2d(np.asarray(y, float))
        n = X.shape[0]
        if n != self._n:
            raise ModelError(f"update: y has {n} rows, the controller was reset for {self._n}")
        if self._p_hold is None:
            self._p_hold = X[:, :3].copy()
        p_ref, v_ref, a_ref = self._p_hold.copy(), np.zeros((n, 3)), np.zeros((n, 3))
        if ref is not None:
            R = np.atleast_2d(np.asarray(ref, float))
            if R.shape[1] == 11:
                p_ref, v_ref, a_ref = R[:, :3], R[:, 3:6], R[:, 6:9]
            elif R.shape[1] in (1, 4):
                p_ref[:, 2] = R[:, -1]
            else:
                raise ModelError(f"ref: expected 1, 4 or 11 columns, got shape {R.shape}")
            p_ref = np.broadcast_to(p_ref, (n, 3))
        e = X[:, :2] - p_ref[:, :2]
        a = a_ref[:, :2] - self.kp * e - self.kd * (X[:, 3:5] - v_ref[:, :2]) + self.terms.A
        a_lim = self._g * np.tan(self.tilt_max)
        norm = np.linalg.norm(a, axis=1, keepdims=True)
        a = a * np.minimum(1.0, a_lim / np.maximum(norm, 1e-300))
        q = X[:, 6:10]
        psi = quat_to_euler(q / np.linalg.norm(q, axis=-1, keepdims=True))[:, 2]
        psi = psi + X[:, 12] * (self.yaw_lead / self.rate_hz)
        if self.tilt_feedback:
            # the achieved horizontal acceleration g n_xy/n_z of the measured thrust axis
            qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
            w, qx, qy, qz = qn.T
            nz = 1.0 - 2.0 * (qx * qx + qy * qy)
            n_xy = np.column_stack([2.0 * (qx * qz + w * qy), 2.0 * (qy * qz - w * qx)])
            a_meas = self._g * n_xy / np.maximum(nz, 1e-3)[:, None]
            a = a + self.tilt_feedback * (a - a_meas)
            norm = np.linalg.norm(a, axis=1, keepdims=True)
            a = a * np.minimum(1.0, a_lim / np.maximum(norm, 1e-300))
        att = self.tilt_reference(a, psi)
        r4 = np.column_stack([att, np.zeros(n), p_ref[:, 2]])
        u = self.inner.update(t, X, r4)
        self.terms.step(1.0 / self.rate_hz, -e)
        return u
