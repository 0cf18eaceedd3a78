"""State-space helpers shared by the synthesis modules (private).

Everything here works on plain ``(A, B, C, D)`` arrays plus a sample time ``dt``
(``0`` for continuous time), and converts to and from python-control objects at
the boundary.  Nothing here trusts python-control's Gramian or reduction
routines; the H∞ norm comes from SLICOT AB13DD (Bruinsma–Steinbuch level-set
method) with the stability of ``A`` checked separately.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ..errors import ModelError, NumericalError, SynthesisError

__all__ = [
    "as_ss",
    "ss_data",
    "make_ss",
    "is_continuous",
    "stability_tol",
    "is_stable",
    "freqresp",
    "hinfnorm",
    "closed_loop_4block",
    "d2c_bilinear",
    "c2d_bilinear",
    "minreal",
    "stable_unstable_split",
    "nlcf",
    "nrcf",
    "series",
]


# --------------------------------------------------------------------------- conversion
def as_ss(G: Any, name: str = "G") -> control.StateSpace:
    """Return ``G`` as a python-control ``StateSpace``.

    Accepts a ``StateSpace``, a ``TransferFunction``, a scalar or a 2-D array
    (a static gain).  Raises :class:`~workbench.errors.ModelError` naming
    ``name`` for anything else.
    """
    if isinstance(G, control.StateSpace):
        return G
    if isinstance(G, control.TransferFunction):
        return control.ss(G)
    if isinstance(G, (int, float, np.integer, np.floating)):
        return control.ss([], [], [], [[float(G)]])
    if isinstance(G, np.ndarray) and G.ndim <= 2 and np.isrealobj(G):
        D = np.atleast_2d(np.asarray(G, dtype=float))
        return control.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)
    raise ModelError(
        f"{name}: expected a python-control StateSpace/TransferFunction, a scalar or a "
        f"real 2-D array, got {type(G).__name__}"
    )


def ss_data(G: Any, name: str = "G"):
    """``(A, B, C, D, dt)`` of ``G`` as float arrays (``dt = 0`` in continuous time).

    Parameters
    ----------
    G : StateSpace, TransferFunction, scalar or 2-D array
        The system (a scalar or an array is a static gain).
    name : str
        What the error messages call it.

    Returns
    -------
    tuple
        ``(A, B, C, D, dt)``: ``(n, n)``, ``(n, nu)``, ``(ny, n)``, ``(ny, nu)`` float arrays
        (shaped even with no states) and the sample time, 0 for continuous time.

    Raises
    ------
    ModelError
        When ``G`` is none of these, has a NaN or infinite entry, or is discrete with an
        unspecified sample time.

    Examples
    --------
    >>> import control
    >>> A, B, C, D, dt = ss_data(control.tf([2.0], [1.0, 1.0]))
    >>> A.shape, float(C[0, 0] * B[0, 0]), dt
    ((1, 1), 2.0, 0.0)
    """
    S = as_ss(G, name)
    A = np.asarray(S.A, dtype=float).reshape(S.nstates, S.nstates)
    B = np.asarray(S.B, dtype=float).reshape(S.nstates, S.ninputs)
    C = np.asarray(S.C, dtype=float).reshape(S.noutputs, S.nstates)
    D = np.asarray(S.D, dtype=float).reshape(S.noutputs, S.ninputs)
    for k, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise ModelError(f"{name}: its {k} matrix has NaN or infinite entries")
    dt = S.dt
    if dt is None or dt is False:
        dt = 0.0
    if dt is True:
        raise ModelError(f"{name}: discrete-time system with unspecified sample time (dt=True)")
    return A, B, C, D, float(dt)


def make_ss(A, B, C, D, dt=0.0, **names) -> control.StateSpace:
    """Build a ``StateSpace`` (``dt = 0`` means continuous time)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    n = A.shape[0] if A.size else 0
    B = np.asarray(B, dtype=float).reshape(n, D.shape[1])
    C = np.asarray(C, dtype=float).reshape(D.shape[0], n)
    if n == 0:
        A = np.zeros((0, 0))
    return control.ss(A, B, C, D, dt if dt else 0, **names)


def is_continuous(dt: float) -> bool:
    return not dt


def stability_tol(A) -> float:
    """Margin used to decide stability: ``1e-9 * max(1, ‖A‖)``."""
    return 1e-9 * max(1.0, float(np.linalg.norm(A, 1)) if np.size(A) else 1.0)


def is_stable(A, dt: float = 0.0, tol: float | None = None) -> bool:
    """True when every eigenvalue of ``A`` is strictly inside the stability region."""
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return True
    ev = np.linalg.eigvals(A)
    if dt:
        return bool(np.max(np.abs(ev)) < 1.0 - (1e-10 if tol is None else tol))
    tol = stability_tol(A) if tol is None else tol
    return bool(np.max(ev.real) < -tol)


# --------------------------------------------------------------------------- frequency data
def freqresp(A, B, C, D, w, dt=0.0) -> np.ndarray:
    """Frequency response ``G(jω)`` (or ``G(e^{jωdt})``) on the grid ``w`` (rad/s).

    ``C (s I − A)⁻¹ B + D`` with ``A`` in Hessenberg form, every frequency in one stacked
    solve (the evaluation python-control's ``StateSpace.__call__`` makes one frequency at a
    time, through SLICOT TB05AD).

    Parameters
    ----------
    A, B, C, D : ndarray
        ``(n, n)``, ``(n, nu)``, ``(ny, n)``, ``(ny, nu)`` state-space data.
    w : (W,) array
        Frequencies, rad/s.
    dt : float
        Sample time, 0 for continuous time.

    Returns
    -------
    (W, ny, nu) complex array

    Examples
    --------
    ``1/(s + 1)`` at 1 rad/s is ``(1 − j)/2``:

    >>> import numpy as np
    >>> complex(freqresp(np.array([[-1.0]]), np.eye(1), np.eye(1), np.zeros((1, 1)), [1.0])[0, 0, 0])
    (0.5-0.5j)
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    ny, nu = D.shape
    out = np.empty((w.size, ny, nu), dtype=complex)
    n = A.shape[0]
    if n == 0:
        out[:] = D
        return out
    # Hessenberg reduction makes each solve well conditioned. The solves of all frequencies
    # are one stacked call: LAPACK's gesv on each (s I - H) as the loop over frequencies did,
    # the same bits, without a Python iteration per frequency
    H, Q = sla.hessenberg(A, calc_q=True)
    Bq = Q.T @ B
    Cq = C @ Q
    s = np.exp(1j * w * dt) if dt else 1j * w
    M = np.broadcast_to(-H, (w.size, n, n)).astype(complex)
    diag = np.arange(n)
    M[:, diag, diag] += s[:, None]
    out[:] = Cq @ np.linalg.solve(M, np.broadcast_to(Bq, (w.size, n, nu))) + D
    return out


def hinfnorm(A, B, C, D, dt=0.0, *, stable: bool | None = None) -> tuple[float, float]:
    """H∞ norm and peak frequency (rad/s) of a stable system; ``inf`` if unstable.

    Uses SLICOT AB13DD (the level-set method of Bruinsma and Steinbuch 1990);
    stability of ``A`` is checked first because AB13DD returns the L∞ norm.

    Parameters
    ----------
    A, B, C, D : ndarray
        ``(n, n)``, ``(n, nu)``, ``(ny, n)``, ``(ny, nu)`` state-space data
        (``ss_data`` of a python-control system gives them).
    dt : float
        Sample time, 0 for continuous time.
    stable : bool, optional
        Skip the stability check and take this answer instead.

    Returns
    -------
    (norm, peak_frequency) : (float, float)
        ``(inf, nan)`` when ``A`` is not stable.

    Examples
    --------
    >>> import numpy as np
    >>> g, w = hinfnorm(np.array([[-1.0]]), np.array([[1.0]]), np.array([[2.0]]), np.zeros((1, 1)))
    >>> round(g, 9), w
    (2.0, 0.0)
    """
    A = np.asarray(A, dtype=float)
    D = np.atleast_2d(np.asarray(D, dtype=float))
    n = A.shape[0]
    ny, nu = D.shape
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0, 0.0
    if not (is_stable(A, dt) if stable is None else stable):
        return math.inf, math.nan
    from slycot import ab13dd

    try:
        gpeak, fpeak = ab13dd("D" if dt else "C", "I", "N", "D", n, nu, ny, A, np.eye(n), B, C, D)
    except Exception as exc:  # pragma: no cover - slycot failure is exotic
        raise NumericalError(f"H-infinity norm (SLICOT AB13DD) failed: {exc}") from exc
    g, f = float(gpeak), float(fpeak)
    if dt:
        f = f / dt
    return g, f


# --------------------------------------------------------------------------- interconnection
def closed_loop_4block(P, Kpos):
    """State-space closed loop of plant ``P`` with controller ``Kpos`` in
    positive feedback (``u = Kpos y``), built directly from both realisations.

    Inputs ``[w2; w1]`` (output and input disturbances), outputs ``[e; v]`` with
    ``e = y + w2`` the controller input and ``v = Kpos e`` its output, so the
    transfer matrix is ``[I; K](I − P K)⁻¹ [I, P]``.  Returns
    ``(Acl, Bcl, Ccl, Dcl)``; raises :class:`SynthesisError` when the loop is
    ill-posed (``I − D Dk`` singular).
    """
    A, B, C, D = P
    Ak, Bk, Ck, Dk = Kpos
    n, nk = A.shape[0], Ak.shape[0]
    ny, nu = D.shape
    M = np.eye(ny) - D @ Dk
    if np.linalg.cond(M) > 1e12:
        raise SynthesisError("closed loop is ill-posed: I - D*Dk is singular")
    E = np.linalg.inv(M)
    Ez = E @ np.hstack([C, D @ Ck])
    Ew = E @ np.hstack([np.eye(ny), D])
    Vz = np.hstack([np.zeros((nu, n)), Ck]) + Dk @ Ez
    Vw = Dk @ Ew
    Bx = np.vstack([B, np.zeros((nk, nu))])
    Bxk = np.vstack([np.zeros((n, ny)), Bk])
    Acl = sla.block_diag(A, Ak) + Bx @ Vz + Bxk @ Ez
    Bdir = np.vstack([np.hstack([np.zeros((n, ny)), B]), np.zeros((nk, ny + nu))])
    Bcl = Bdir + Bx @ Vw + Bxk @ Ew
    Ccl = np.vstack([Ez, Vz])
    Dcl = np.vstack([Ew, Vw])
    return Acl, Bcl, Ccl, Dcl


def series(G1, G2):
    """Data of ``G2 * G1`` (G1 first) for ``(A, B, C, D)`` tuples."""
    A1, B1, C1, D1 = G1
    A2, B2, C2, D2 = G2
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


# --------------------------------------------------------------------------- bilinear maps
def d2c_bilinear(A, B, C, D, alpha):
    """Discrete → continuous by ``z = (α + s)/(α − s)``; the map preserves H∞
    norms, Hankel singular values, stability and coprimeness."""
    n = A.shape[0]
    eye = np.eye(n)
    if n and np.linalg.cond(eye + A) > 1e12:
        raise SynthesisError("bilinear transform: the system has a pole at z = -1")
    M = np.linalg.inv(eye + A) if n else np.zeros((0, 0))
    r = math.sqrt(2 * alpha)
    return (alpha * M @ (A - eye), r * M @ B, r * C @ M, D - C @ M @ B)


def c2d_bilinear(A, B, C, D, alpha):
    """Inverse of :func:`d2c_bilinear`."""
    n = A.shape[0]
    eye = np.eye(n)
    if n and np.linalg.cond(alpha * eye - A) > 1e12:
        raise SynthesisError(f"bilinear transform: the system has a pole at s = {alpha}")
    N = np.linalg.inv(alpha * eye - A) if n else np.zeros((0, 0))
    r = math.sqrt(2 * alpha)
    return ((alpha * eye + A) @ N, r * N @ B, r * C @ N, D + C @ N @ B)


# --------------------------------------------------------------------------- structure
def minreal(A, B, C, D, tol=None):
    """A minimal realisation (SLICOT TB01PD, controllable then observable
    staircase); returns the data unchanged when slycot declines."""
    n = A.shape[0]
    if n == 0:
        return A, B, C, D
    from slycot import tb01pd

    ny, nu = D.shape
    if tol is None:
        tol = 0.0  # SLICOT default: a relative tolerance n²·eps on the scaled system
    try:
        Bp = np.zeros((n, max(nu, ny)))
        Bp[:, :nu] = B
        Cp = np.zeros((max(nu, ny), n))
        Cp[:ny, :] = C
        Ar, Br, Cr, nr = tb01pd(n, nu, ny, A, Bp, Cp, job="M", equil="S", tol=tol)
        return Ar[:nr, :nr].copy(), Br[:nr, :nu].copy(), Cr[:ny, :nr].copy(), D.copy()
    except Exception:  # pragma: no cover
        return A, B, C, D


def stable_unstable_split(A, B, C, dt=0.0, tol=None):
    """Additive split ``G = G_s + G_u`` by an ordered Schur form and a Sylvester
    equation.  Returns ``((As, Bs, Cs), (Au, Bu, Cu))``; modes on the stability
    boundary (within ``tol``) go to the unstable part."""
    n = A.shape[0]
    if n == 0:
        z = np.zeros((0, 0))
        return (z, B[:0], C[:, :0]), (z, B[:0], C[:, :0])
    tol = (1e-8 if dt else stability_tol(A) * 10) if tol is None else tol
    if dt:
        T, U, ns = sla.schur(A, output="real", sort=lambda x, y: math.hypot(x, y) < 1 - tol)
    else:
        T, U, ns = sla.schur(A, output="real", sort=lambda x, y: x < -tol)
    A11, A12, A22 = T[:ns, :ns], T[:ns, ns:], T[ns:, ns:]
    # Solve A11 X - X A22 + A12 = 0 to block-diagonalise.
    X = sla.solve_sylvester(A11, -A22, -A12) if ns and n - ns else np.zeros((ns, n - ns))
    Bt = U.T @ B
    Ct = C @ U
    Bs = Bt[:ns] - X @ Bt[ns:]
    Bu = Bt[ns:]
    Cs = Ct[:, :ns]
    Cu = Ct[:, :ns] @ X + Ct[:, ns:]
    return (A11, Bs, Cs), (A22, Bu, Cu)


def _care(a, b, q, r, what):
    """Stabilising solution of ``aᵀX + Xa − XbR⁻¹bᵀX + q = 0`` or SynthesisError."""
    if a.shape[0] == 0:
        return np.zeros((0, 0))
    try:
        X = sla.solve_continuous_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(
            f"{what}: the Riccati equation has no stabilising solution ({exc})"
        ) from exc
    X = (X + X.T) / 2
    Acl = a - b @ np.linalg.solve(r, b.T @ X)
    if not np.all(np.isfinite(X)) or not is_stable(Acl, 0.0, tol=1e-12):
        raise SynthesisError(f"{what}: the Riccati equation has no stabilising solution")
    return X


def ncf_riccati(A, B, C, D):
    """The two Riccati solutions of the normalised-coprime-factor problem
    (Skogestad & Postlethwaite eqs. 9.67–9.68, McFarlane & Glover 1990).

    ``X``: (A − BS⁻¹DᵀC)ᵀX + X(A − BS⁻¹DᵀC) − XBS⁻¹BᵀX + CᵀR⁻¹C = 0 and
    ``Z``: (A − BS⁻¹DᵀC)Z + Z(A − BS⁻¹DᵀC)ᵀ − ZCᵀR⁻¹CZ + BS⁻¹Bᵀ = 0,
    with ``R = I + DDᵀ`` and ``S = I + DᵀD``.  Returns ``(X, Z, R, S)``.
    """
    ny, nu = D.shape
    R = np.eye(ny) + D @ D.T
    S = np.eye(nu) + D.T @ D
    Ar = A - B @ np.linalg.solve(S, D.T @ C)
    X = _care(Ar, B, C.T @ np.linalg.solve(R, C), S, "control Riccati equation (X)")
    Z = _care(Ar.T, C.T, B @ np.linalg.solve(S, B.T), R, "filter Riccati equation (Z)")
    return X, Z, R, S


def _sqrtm_spd(M):
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T


def nlcf(A, B, C, D):
    """Normalised left coprime factors ``G = M̃⁻¹Ñ`` (continuous time).

    Returns ``(Af, Bn, Bm, Cf, Dn, Dm)`` with ``Ñ = (Af, Bn, Cf, Dn)`` and
    ``M̃ = (Af, Bm, Cf, Dm)`` sharing one stable state matrix ``Af = A + HC``.
    """
    ny, nu = D.shape
    R = np.eye(ny) + D @ D.T
    S = np.eye(nu) + D.T @ D
    Ar = A - B @ np.linalg.solve(S, D.T @ C)
    Z = _care(Ar.T, C.T, B @ np.linalg.solve(S, B.T), R, "normalised left coprime factorisation")
    H = -(B @ D.T + Z @ C.T) @ np.linalg.inv(R)
    _, Rmh = _sqrtm_spd(R)
    return A + H @ C, B + H @ D, H, Rmh @ C, Rmh @ D, Rmh


def nrcf(A, B, C, D):
    """Normalised right coprime factors ``G = N M⁻¹`` (continuous time).

    Returns ``(Af, Bf, Cn, Cm, Dn, Dm)`` with ``N = (Af, Bf, Cn, Dn)`` and
    ``M = (Af, Bf, Cm, Dm)``.
    """
    ny, nu = D.shape
    R = np.eye(ny) + D @ D.T
    S = np.eye(nu) + D.T @ D
    Ar = A - B @ np.linalg.solve(S, D.T @ C)
    X = _care(Ar, B, C.T @ np.linalg.solve(R, C), S, "normalised right coprime factorisation")
    F = -np.linalg.solve(S, B.T @ X + D.T @ C)
    _, Smh = _sqrtm_spd(S)
    return A + B @ F, B @ Smh, C + D @ F, F, D @ Smh, Smh
