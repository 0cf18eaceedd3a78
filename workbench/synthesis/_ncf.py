"""Glover–McFarlane H∞ loop-shaping design (normalised-coprime-factor robust
stabilisation), continuous and discrete time, ``D ≠ 0`` allowed (private)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from ..errors import ModelError, SynthesisError
from ..results import Result
from . import _lti

__all__ = ["NcfsynResult", "ncfsyn", "ncf_gamma_min", "expand_weight", "stability_margin"]


@dataclass(frozen=True)
class NcfsynResult(Result):
    """Result of :func:`ncfsyn`.

    Attributes
    ----------
    K : StateSpace (nu × ny)
        The controller for the plant ``G``, NEGATIVE feedback ``u = K (r − y)``,
        ``K = W1 Ks W2``.
    Ks : StateSpace (nu × ny)
        The central controller for the shaped plant ``Gs``, in the convention
        named by ``ks_convention`` (always ``"negative"``: ``u_s = −Ks y_s``; the
        Glover–McFarlane positive-feedback controller is ``−Ks``).
    Gs : StateSpace (ny × nu)
        The shaped plant ``W2 G W1``.
    gamma, gamma_min : float
        The γ the controller was built for and the optimum ``sqrt(1 + ρ(XZ))``.
    eps_max : float
        ``1 / gamma_min``: the largest achievable normalised-coprime-factor margin.
    b_achieved : float
        ``b(Gs, Ks)``, computed independently from the closed loop's H∞ norm;
        at least ``1/gamma``.
    b_plant : float
        ``b(G, K)`` of the unshaped plant with the final controller.
    W1, W2 : StateSpace
        Input and output weights (``nu × nu``, ``ny × ny``).
    prefilter : ndarray (ny × ny) or None
        Constant ``Pf`` such that ``u = K (Pf r − y)`` tracks constant references
        with unit DC gain (``T(0) Pf = I``); ``None`` when ``T(0)`` is singular.
    closed_loop_poles : ndarray (complex)
        Poles of ``G`` with ``K`` in negative feedback (all stable).
    dt : float
        Sample time, 0 for continuous time.
    ks_convention : str
        ``"negative"``.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> d = synthesis.ncfsyn(G, (s + 2) / s)
    >>> round(d.gamma_min, 2), d.K.nstates, bool(d.b_achieved >= 1 / d.gamma)
    (2.34, 5, True)
    """

    K: control.StateSpace
    Ks: control.StateSpace
    Gs: control.StateSpace
    gamma: float
    gamma_min: float
    eps_max: float
    b_achieved: float
    b_plant: float
    W1: control.StateSpace
    W2: control.StateSpace
    prefilter: np.ndarray | None
    closed_loop_poles: np.ndarray = field(repr=False)
    dt: float = 0.0
    ks_convention: str = "negative"


def expand_weight(W, n: int, dt: float, name: str):
    """Weight data ``(A, B, C, D)`` of size ``n × n``; a scalar or SISO weight is
    repeated on the diagonal."""
    if W is None:
        W = 1.0
    S = _lti.as_ss(W, name)
    A, B, C, D, wdt = _lti.ss_data(S, name)
    if A.shape[0] and (bool(wdt) != bool(dt) or (dt and abs(wdt - dt) > 1e-12 * dt)):
        raise ModelError(f"{name}: sample time {wdt} does not match the plant's {dt}")
    if D.shape == (1, 1) and n > 1:
        import scipy.linalg as sla

        A = sla.block_diag(*([A] * n)) if A.size else np.zeros((0, 0))
        B = sla.block_diag(*([B] * n)) if A.size else np.zeros((0, n))
        C = sla.block_diag(*([C] * n)) if A.size else np.zeros((n, 0))
        D = float(D[0, 0]) * np.eye(n)
    if D.shape != (n, n):
        raise ModelError(
            f"{name}: expected a {n}x{n} weight (or a scalar), got {D.shape[0]}x{D.shape[1]}"
        )
    # a singular weight removes a channel from the shaped plant: K would not act on it
    w = 1.0 if not dt else complex(np.exp(1j * min(1.0, np.pi / (2 * dt)) * dt))
    s = 1j if not dt else w
    Wjw = D + (C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) if A.size else 0.0)
    sv = np.linalg.svd(np.atleast_2d(Wjw), compute_uv=False)
    if sv.size and sv[-1] <= 1e-12 * max(sv[0], 1e-300):
        raise ModelError(
            f"{name}: the weight is singular (smallest singular value {sv[-1]:.3g} of "
            f"{sv[0]:.3g} at ω = 1 rad/s); a weight must be invertible on every channel"
        )
    return A, B, C, D


def ncf_gamma_min(A, B, C, D, dt=0.0):
    """``γ_min = sqrt(1 + ρ(XZ))`` of the shaped plant (continuous or discrete)."""
    if dt:
        A, B, C, D = _lti.d2c_bilinear(A, B, C, D, 2.0 / dt)
    X, Z, _, _ = _lti.ncf_riccati(A, B, C, D)
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Z)))) if A.size else 0.0
    return math.sqrt(1.0 + rho)


def stability_margin(P, K, dt=0.0):
    """``b(P, K)`` for a NEGATIVE-feedback controller, 0 when the loop is unstable.

    ``P`` and ``K`` are ``(A, B, C, D)`` tuples.  The closed loop is formed once in
    state space from both realisations (no block algebra), so weights with
    integrators leave no phantom modes.  Returns ``(b, closed_loop_poles)``.
    """
    Ak, Bk, Ck, Dk = K
    Acl, Bcl, Ccl, Dcl = _lti.closed_loop_4block(P, (Ak, Bk, -Ck, -Dk))
    poles = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0, complex)
    if poles.size:
        stable = (
            bool(np.max(np.abs(poles)) < 1 - 1e-10)
            if dt
            else bool(np.max(poles.real) < -_lti.stability_tol(Acl))
        )
    else:
        stable = True
    g, _ = _lti.hinfnorm(Acl, Bcl, Ccl, Dcl, dt, stable=stable)
    return (0.0 if not math.isfinite(g) else 1.0 / g), poles


def _check_plant(A, B, C, dt):
    """Name the unstabilisable / undetectable mode of the shaped plant, if any."""
    n = A.shape[0]
    if n == 0:
        return
    ev = np.linalg.eigvals(A)
    for lam in ev:
        bad = abs(lam) >= 1 - 1e-9 if dt else lam.real >= -1e-9 * max(1.0, abs(lam))
        if not bad:
            continue
        M = A - lam * np.eye(n)
        sc = np.linalg.svd(np.hstack([M, B]), compute_uv=False)
        if sc[-1] <= 1e-10 * sc[0]:
            raise SynthesisError(
                f"ncfsyn: the shaped plant is not stabilisable: mode {lam:.6g} is uncontrollable"
            )
        so = np.linalg.svd(np.vstack([M, C]), compute_uv=False)
        if so[-1] <= 1e-10 * so[0]:
            raise SynthesisError(
                f"ncfsyn: the shaped plant is not detectable: mode {lam:.6g} is unobservable"
            )


def _central_controller(A, B, C, D, gamma, X, Z):
    """Glover–McFarlane central controller (positive feedback) for a continuous
    shaped plant, Skogestad & Postlethwaite eqs. 9.78–9.81 (D ≠ 0)."""
    n = A.shape[0]
    S = np.eye(D.shape[1]) + D.T @ D
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    Lc = (1.0 - gamma**2) * np.eye(n) + X @ Z
    LiT_ZCt = np.linalg.solve(Lc.T, Z @ C.T)
    Ak = A + B @ F + gamma**2 * LiT_ZCt @ (C + D @ F)
    Bk = gamma**2 * LiT_ZCt
    Ck = B.T @ X
    Dk = -D.T
    return Ak, Bk, Ck, Dk


def ncfsyn(
    G, W1=1.0, W2=1.0, *, gamma: float | None = None, factor: float = 1.1, tol: float | None = None
) -> NcfsynResult:
    r"""Glover–McFarlane H∞ loop-shaping controller.

    The shaped plant ``Gs = W2 G W1`` is robustly stabilised against
    perturbations of its normalised left coprime factors.  The optimal margin is
    found in closed form, ``γ_min = sqrt(1 + ρ(XZ))`` from the two Riccati
    equations of the normalised-coprime-factor problem, and the central
    controller is built at ``γ > γ_min`` (McFarlane & Glover 1990, 1992;
    Skogestad & Postlethwaite 2005, §9.4, eqs. 9.66–9.81, the ``D ≠ 0`` forms).
    Discrete-time plants are mapped to continuous time by the bilinear
    transform ``z = (α + s)/(α − s)``, ``α = 2/dt``, which preserves H∞ norms,
    Hankel singular values (hence γ_min), coprimeness and internal stability;
    the controller is mapped back.

    Parameters
    ----------
    G : StateSpace or TransferFunction (ny × nu)
        Plant, continuous or discrete time.
    W1 : LTI or scalar, optional
        Input (pre-compensator) weight, ``nu × nu`` (a scalar/SISO weight is
        repeated per channel).
    W2 : LTI or scalar, optional
        Output weight, ``ny × ny``.
    gamma : float, optional
        Absolute γ (must exceed γ_min).
    factor : float, optional
        When ``gamma`` is not given, ``γ = factor · γ_min`` (default 1.1, the
        textbook choice).
    tol : float, optional
        MATLAB-style alternative to ``factor``: ``γ = (1 + tol) γ_min``.

    Returns
    -------
    NcfsynResult
        ``K`` is for negative feedback (``K = W1 Ks W2``).

    Raises
    ------
    SynthesisError
        Shaped plant not stabilisable/detectable, a Riccati equation without a
        stabilising solution, ``gamma ≤ γ_min``, or a returned controller that
        does not stabilise ``G`` / meet ``b(Gs, Ks) ≥ 1/γ``.

    Examples
    --------
    Skogestad & Postlethwaite, Example 9.3:

    >>> import control
    >>> s = control.tf('s')
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> d = ncfsyn(G, (s + 2) / s)
    >>> round(d.gamma_min, 2)
    2.34
    >>> d.b_achieved >= 1 / d.gamma
    True

    MATLAB's ``ncfsyn`` help example:

    >>> d = ncfsyn((s + 5) / (s**2 + 2*s + 10), 1 / s)
    >>> round(d.gamma_min, 4), round(d.b_achieved, 4)
    (1.4506, 0.6325)

    SLICOT SB10ID example (3 × 2, D ≠ 0), at γ = 1.001 γ_min:

    >>> import numpy as np
    >>> A = np.array([[-1, 0, 4, 5, -3, -2], [-2, 4, -7, -2, 0, 3], [-6, 9, -5, 0, 2, -1],
    ...               [-8, 4, 7, -1, -3, 0], [2, 5, 8, -9, 1, -4], [3, -5, 8, 0, 2, -6]])
    >>> B = np.array([[-3, -4], [2, 0], [-5, -7], [4, -6], [-3, 9], [1, -2]])
    >>> C = np.array([[1, -1, 2, -4, 0, -3], [-3, 0, 5, -1, 1, 1], [-7, 5, 0, -8, 2, -2]])
    >>> D = np.array([[1, -2], [0, 4], [5, -3]])
    >>> d = ncfsyn(control.ss(A, B, C, D), tol=1e-3)
    >>> round(d.gamma_min, 4), bool(abs(d.b_achieved - 1 / d.gamma) < 1e-3)
    (3.3209, True)
    """
    A0, B0, C0, D0, dt = _lti.ss_data(G, "G")
    ny, nu = D0.shape
    W1d = expand_weight(W1, nu, dt, "W1")
    W2d = expand_weight(W2, ny, dt, "W2")
    As, Bs, Cs, Ds = _lti.series(_lti.series(W1d, (A0, B0, C0, D0)), W2d)
    if tol is not None:
        if not (tol > 0):
            raise SynthesisError(f"ncfsyn: tol must be > 0, got {tol}")
        factor = 1.0 + tol
    if gamma is None and not (factor > 1):
        raise SynthesisError(f"ncfsyn: factor must be > 1, got {factor}")
    alpha = 2.0 / dt if dt else None
    Ac, Bc, Cc, Dc = _lti.d2c_bilinear(As, Bs, Cs, Ds, alpha) if dt else (As, Bs, Cs, Ds)
    try:
        X, Z, _, _ = _lti.ncf_riccati(Ac, Bc, Cc, Dc)
    except SynthesisError:
        _check_plant(As, Bs, Cs, dt)  # names an unstabilisable / undetectable mode
        raise
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Z)))) if Ac.size else 0.0
    gmin = math.sqrt(1.0 + rho)
    if gamma is None:
        gamma = factor * gmin
    if not gamma > gmin * (1 + 1e-9):
        raise SynthesisError(f"ncfsyn: gamma = {gamma:.6g} must exceed gamma_min = {gmin:.6g}")
    Kp = _central_controller(Ac, Bc, Cc, Dc, gamma, X, Z)
    if dt:
        Kp = _lti.c2d_bilinear(*Kp, alpha)
    Ks = (Kp[0], Kp[1], -Kp[2], -Kp[3])  # negative-feedback convention

    b_s, poles_s = stability_margin((As, Bs, Cs, Ds), Ks, dt)
    if b_s <= 0:
        raise SynthesisError(
            f"ncfsyn: the central controller at gamma = {gamma:.6g} (gamma/gamma_min - 1 = "
            f"{gamma / gmin - 1:.2g}) does not stabilise the shaped plant numerically; "
            "the central formulas are ill-conditioned this close to gamma_min: raise factor/tol"
        )
    if b_s < (1.0 / gamma) * (1 - 1e-6) - 1e-9:
        raise SynthesisError(
            f"ncfsyn: achieved margin b(Gs, Ks) = {b_s:.6g} is below 1/gamma = {1 / gamma:.6g}"
        )
    K = _lti.series(_lti.series(W2d, Ks), W1d)
    identity_weights = all(
        W[0].size == 0 and np.array_equal(W[3], np.eye(W[3].shape[0])) for W in (W1d, W2d)
    )
    if identity_weights:  # G = Gs and K = Ks: the same loop
        b_p, poles = b_s, poles_s
    else:
        b_p, poles = stability_margin((A0, B0, C0, D0), K, dt)
    if b_p <= 0:
        raise SynthesisError("ncfsyn: K = W1 Ks W2 does not stabilise G (check the weights)")
    Pf = _prefilter((A0, B0, C0, D0), K, dt)
    return NcfsynResult(
        K=_lti.make_ss(*K, dt),
        Ks=_lti.make_ss(*Ks, dt),
        Gs=_lti.make_ss(As, Bs, Cs, Ds, dt),
        gamma=float(gamma),
        gamma_min=gmin,
        eps_max=1.0 / gmin,
        b_achieved=float(b_s),
        b_plant=float(b_p),
        W1=_lti.make_ss(*W1d, dt),
        W2=_lti.make_ss(*W2d, dt),
        prefilter=Pf,
        closed_loop_poles=poles,
        dt=dt,
    )


def _prefilter(P, K, dt):
    """Constant ``Pf`` with ``T(0) Pf = I`` for ``u = K (Pf r − y)``."""
    Ak, Bk, Ck, Dk = K
    Acl, Bcl, Ccl, Dcl = _lti.closed_loop_4block(P, (Ak, Bk, -Ck, -Dk))
    ny = P[3].shape[0]
    n = Acl.shape[0]
    lhs = (np.eye(n) - Acl) if dt else -Acl
    S0 = (Ccl @ np.linalg.solve(lhs, Bcl) + Dcl)[:ny, :ny] if n else Dcl[:ny, :ny]
    T0 = np.eye(ny) - S0
    if np.linalg.cond(T0) > 1e10:
        return None
    Pf = np.linalg.inv(T0)
    Pf[np.abs(Pf) < 1e-12 * np.abs(Pf).max()] = 0.0
    return Pf
