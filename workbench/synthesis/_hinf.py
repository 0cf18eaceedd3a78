"""General H∞ output-feedback synthesis with a computed starting bound (private)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from ..errors import ModelError, SynthesisError
from ..results import Result
from . import _lti

__all__ = ["HinfsynResult", "hinfsyn", "ncf_plant"]


@dataclass(frozen=True)
class HinfsynResult(Result):
    """Result of :func:`hinfsyn`.

    Attributes
    ----------
    K : StateSpace (ncon × nmeas)
        Controller for NEGATIVE feedback of the measurement, ``u = −K y``
        (``K = −K_lft``).
    K_lft : StateSpace
        The same controller in the lower-LFT convention ``u = K_lft y``.
    gamma : float
        Achieved γ reported by the γ iteration.
    hinf_norm : float
        ``‖F_l(P, K_lft)‖∞`` computed independently (AB13DD on the closed loop
        formed here); ``≤ gamma`` up to round-off.
    gamma_start : float
        The upper bound the γ search started from: the closed-loop H∞ norm of
        the H2-optimal (LQG) controller.
    closed_loop : StateSpace
        ``w → z`` closed loop.
    closed_loop_poles : ndarray

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> r = synthesis.hinfsyn(synthesis.ncf_plant(G * (s + 2) / s), 1, 1)
    >>> round(r.gamma, 2), bool(r.hinf_norm <= r.gamma * (1 + 1e-6))
    (2.34, True)
    """

    K: control.StateSpace
    K_lft: control.StateSpace
    gamma: float
    hinf_norm: float
    gamma_start: float
    closed_loop: control.StateSpace = field(repr=False)
    closed_loop_poles: np.ndarray = field(repr=False)


def _partition(P, nmeas, ncon):
    A, B, C, D, dt = _lti.ss_data(P, "P")
    if dt:
        raise ModelError("P: hinfsyn supports continuous-time generalised plants only")
    ny, nu = D.shape
    if not (0 < ncon < nu) or not (0 < nmeas < ny):
        raise ModelError(
            f"nmeas/ncon: expected 0 < ncon < {nu} and 0 < nmeas < {ny}, got "
            f"nmeas={nmeas}, ncon={ncon}"
        )
    nw, nz = nu - ncon, ny - nmeas
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    return A, B1, B2, C1, C2, D11, D12, D21, D22


def _lft(parts, K):
    """Lower LFT ``F_l(P, K)`` in state space (``u = K y``)."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = parts
    Ak, Bk, Ck, Dk = K
    n, nk = A.shape[0], Ak.shape[0]
    M = np.eye(D22.shape[0]) - D22 @ Dk
    Mi = np.linalg.inv(M)
    # y = Mi (C2 x + D22 Ck xk + D21 w); u = Ck xk + Dk y
    Yx = Mi @ np.hstack([C2, D22 @ Ck])
    Yw = Mi @ D21
    Ux = np.hstack([np.zeros((Ck.shape[0], n)), Ck]) + Dk @ Yx
    Uw = Dk @ Yw
    Acl = (
        np.block([[A, np.zeros((n, nk))], [np.zeros((nk, n)), Ak]])
        + np.vstack([B2, np.zeros((nk, B2.shape[1]))]) @ Ux
        + np.vstack([np.zeros((n, Bk.shape[1])), Bk]) @ Yx
    )
    Bcl = (
        np.vstack([B1, np.zeros((nk, B1.shape[1]))])
        + np.vstack([B2, np.zeros((nk, B2.shape[1]))]) @ Uw
        + np.vstack([np.zeros((n, Bk.shape[1])), Bk]) @ Yw
    )
    Ccl = np.hstack([C1, np.zeros((C1.shape[0], nk))]) + D12 @ Ux
    Dcl = D11 + D12 @ Uw
    return Acl, Bcl, Ccl, Dcl


def _h2_controller(parts):
    """The H2-optimal (LQG) controller, a stabilising starting point (Zhou, Doyle &
    Glover 1996, §14); regularised where D12ᵀD12 or D21D21ᵀ is singular."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = parts
    n = A.shape[0]
    R1 = D12.T @ D12
    R2 = D21 @ D21.T
    eps = 1e-8 * max(1.0, np.linalg.norm(A, 1))
    R1 = R1 + eps * np.eye(R1.shape[0]) if np.linalg.cond(R1) > 1e12 else R1
    R2 = R2 + eps * np.eye(R2.shape[0]) if np.linalg.cond(R2) > 1e12 else R2
    import scipy.linalg as sla

    try:
        X = sla.solve_continuous_are(A, B2, C1.T @ C1 + eps * np.eye(n), R1, s=C1.T @ D12)
        Y = sla.solve_continuous_are(A.T, C2.T, B1 @ B1.T + eps * np.eye(n), R2, s=B1 @ D21.T)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(
            f"hinfsyn: no stabilising H2 controller ((A, B2) not stabilisable or "
            f"(C2, A) not detectable): {exc}"
        ) from exc
    F = -np.linalg.solve(R1, B2.T @ X + D12.T @ C1)
    L = -(Y @ C2.T + B1 @ D21.T) @ np.linalg.inv(R2)
    # observer on y − D22 u:  ẋk = A xk + B2 u + L (C2 xk + D22 u − y), u = F xk
    Ak = A + B2 @ F + L @ C2 + L @ D22 @ F
    return Ak, -L, F, np.zeros((F.shape[0], C2.shape[0]))


def hinfsyn(
    P, nmeas: int, ncon: int, *, gtol: float = 1e-6, gamma_start: float | None = None
) -> HinfsynResult:
    r"""H∞ output-feedback synthesis for a continuous generalised plant.

    ``P`` maps ``[w; u]`` to ``[z; y]`` (the last ``nmeas`` outputs are the
    measurements, the last ``ncon`` inputs the controls).  The γ iteration
    (SLICOT SB10AD, Glover & Doyle 1988 formulas, bisection) starts from an
    upper bound computed here — the closed-loop H∞ norm of the H2-optimal
    controller — instead of python-control's 1e100, which removes some 300
    bisection steps.  The returned controller is verified: the closed loop is
    formed independently, checked stable, and its H∞ norm compared with γ.

    Parameters
    ----------
    P : StateSpace
        Generalised plant.
    nmeas, ncon : int
        Number of measurements and controls.
    gtol : float
        Relative accuracy of γ.
    gamma_start : float, optional
        Override the computed starting bound (must be achievable).

    Returns
    -------
    HinfsynResult
        ``K`` for negative feedback ``u = −K y``; ``K_lft`` for ``u = K_lft y``.

    Raises
    ------
    SynthesisError
        No stabilising controller, SB10AD failure, or a controller that does
        not check.

    Examples
    --------
    The NCF four-block problem of a shaped plant has optimum γ_min of
    :func:`ncfsyn` (S&P Example 9.3, γ_min = 2.34):

    >>> import control
    >>> s = control.tf('s')
    >>> Gs = 200 / ((10*s + 1) * (0.05*s + 1)**2) * (s + 2) / s
    >>> r = hinfsyn(ncf_plant(Gs), 1, 1)
    >>> round(r.gamma, 2)
    2.34
    """
    parts = _partition(P, nmeas, ncon)
    A, B, C, D, _ = _lti.ss_data(P, "P")
    n = A.shape[0]
    if gamma_start is None:
        K2 = _h2_controller(parts)
        cl = _lft(parts, K2)
        g_up, _ = _lti.hinfnorm(*cl)
        if not math.isfinite(g_up):
            raise SynthesisError("hinfsyn: the H2 starting controller does not stabilise P")
        gamma_start = g_up * (1 + 1e-6) + 1e-12
    from slycot import sb10ad

    ny, nu = D.shape
    try:
        out = sb10ad(n, nu, ny, ncon, nmeas, gamma_start, A, B, C, D, job=1, gtol=gtol)
    except Exception as exc:
        raise SynthesisError(f"hinfsyn: SLICOT SB10AD failed: {exc}") from exc
    gam_opt = float(out[0])

    def unpack(o):
        K = tuple(np.atleast_2d(np.asarray(x, dtype=float)) for x in o[1:5])
        return (
            K[0].reshape(n, n),
            K[1].reshape(n, nmeas),
            K[2].reshape(ncon, n),
            K[3].reshape(ncon, nmeas),
        )

    # The controller at the bisection's last γ is nearly optimal and can be
    # numerically fragile; back off γ slightly (job 4: suboptimal controller at
    # a given γ) until the independently formed closed loop checks.
    candidates = [(gam_opt, out)]
    for rel in (1e-5, 1e-4, 1e-3, 1e-2):
        candidates.append((gam_opt * (1 + rel), None))
    for gam, o in candidates:
        if o is None:
            try:
                o = sb10ad(n, nu, ny, ncon, nmeas, gam, A, B, C, D, job=4)
            except Exception:
                continue
        Kl = unpack(o)
        cl = _lft(parts, Kl)
        if not _lti.is_stable(cl[0]):
            continue
        g, _ = _lti.hinfnorm(*cl)
        if g <= gam * (1 + 1e-6) + 1e-12:
            break
    else:
        raise SynthesisError(
            f"hinfsyn: no verified controller near gamma = {gam_opt:.6g} "
            "(closed loop unstable or its norm above gamma)"
        )
    poles = np.linalg.eigvals(cl[0])
    Kneg = (Kl[0], Kl[1], -Kl[2], -Kl[3])
    return HinfsynResult(
        K=_lti.make_ss(*Kneg),
        K_lft=_lti.make_ss(*Kl),
        gamma=gam,
        hinf_norm=float(g),
        gamma_start=float(gamma_start),
        closed_loop=_lti.make_ss(*cl),
        closed_loop_poles=poles,
    )


def ncf_plant(G) -> control.StateSpace:
    r"""Generalised plant of the normalised-coprime-factor robust-stabilisation
    problem of ``G`` (continuous): inputs ``[w; u]``, outputs ``[u; y; y]``
    (performance ``z = [u; y]``, measurement ``y = G u + M̃⁻¹ w``), so that
    ``F_l(P, K) = [K; I](I − G K)⁻¹ M̃⁻¹`` and its optimum is ``γ_min`` of
    :func:`ncfsyn` (McFarlane & Glover 1990).

    Parameters
    ----------
    G : LTI
        The plant (ny outputs, nu inputs), continuous time.

    Returns
    -------
    control.StateSpace
        The generalised plant, inputs ``[w (ny); u (nu)]``, outputs
        ``[z = (u; y) (nu + ny); y (ny)]``, with the states of ``G``.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> P = synthesis.ncf_plant(G)  # inputs [w, u], outputs [z, y]
    >>> P.ninputs, P.noutputs, P.nstates
    (2, 3, 3)
    """
    A, B, C, D, dt = _lti.ss_data(G, "G")
    if dt:
        raise ModelError("G: ncf_plant is for continuous-time plants")
    ny, nu = D.shape
    Af, Bn, Bm, Cf, Dn, Dm = _lti.nlcf(A, B, C, D)
    R = np.eye(ny) + D @ D.T
    w_, V = np.linalg.eigh(R)
    Rh = (V * np.sqrt(w_)) @ V.T
    H = Bm  # the output-injection gain of the factorisation
    B1 = -H @ Rh
    Bp = np.hstack([B1, B])
    Cp = np.vstack([np.zeros((nu, A.shape[0])), C, C])
    Dp = np.block([[np.zeros((nu, ny)), np.eye(nu)], [Rh, D], [Rh, D]])
    return _lti.make_ss(A, Bp, Cp, Dp)
