"""LMI certificates with cvxpy + Clarabel: Lyapunov stability and the bounded-real
lemma, each cross-checked against an eigenvalue / Hamiltonian (Riccati) answer.

Each certificate returns the certificate matrices, a verdict that is decided by
re-checking the matrices numerically (never by the solver status alone), and the
independent answer it was compared with.

References: Boyd, El Ghaoui, Feron & Balakrishnan, *Linear Matrix Inequalities
in System and Control Theory* (SIAM 1994), §2.2 and §2.7.3 (the bounded-real
lemma); Boyd, Balakrishnan & Kabamba (1989) and Bruinsma & Steinbuch (1990) for
the Hamiltonian test of ``‖G‖∞ < γ``.

Examples
--------
>>> import numpy as np
>>> from workbench.certify import lmi
>>> lmi.lyapunov_certificate(np.array([[-1.0, 10.0], [0.0, -2.0]])).verdict
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from ..errors import ModelError, NumericalError
from ._certificate import Certificate, solver_threads

__all__ = [
    "LyapunovCertificate",
    "BoundedRealCertificate",
    "lyapunov_certificate",
    "bounded_real_certificate",
    "hamiltonian_norm_below",
]


def _data(G, name):
    if isinstance(G, control.TransferFunction):
        G = control.ss(G)
    if isinstance(G, control.StateSpace):
        dt = G.dt if G.dt not in (None, True, False) else 0.0
        if G.dt is True:
            raise ModelError(f"{name}: discrete-time system with unspecified sample time")
        return (
            np.asarray(G.A, float),
            np.asarray(G.B, float),
            np.asarray(G.C, float),
            np.asarray(G.D, float),
            float(dt or 0.0),
        )
    raise ModelError(
        f"{name}: expected a python-control StateSpace or TransferFunction, got {type(G).__name__}"
    )


@dataclass(frozen=True)
class LyapunovCertificate(Certificate):
    """Result of :func:`lyapunov_certificate`.

    Attributes
    ----------
    verdict : bool
        True when ``P ⪰ I`` and ``AᵀP + PA ⪯ −εI`` (``AᵀPA − P`` in discrete
        time) hold for the returned ``P`` on a numerical re-check in the
        original coordinates.
    P : ndarray (n, n) or None
        The certificate.
    eps : float
        Decay margin ε: ``AᵀP + PA ⪯ −εI`` with ``P ⪰ I``.
    min_eig_P, max_eig_lmi : float
        Smallest eigenvalue of ``P`` and largest of the Lyapunov matrix.
    eig_stable : bool
        Independent answer: all eigenvalues of ``A`` strictly stable.
    agrees : bool
        ``verdict == eig_stable`` (a failure to certify a stable matrix with
        a too large ε counts as disagreement only when ε is feasible).
    status : str
        Solver status.
    explanation : str
        One sentence: what was certified, or why not.

    Examples
    --------
    A stable matrix has a Lyapunov certificate P ≻ 0, and it agrees with the eigenvalues.

    >>> import numpy as np
    >>> from workbench.certify import lyapunov_certificate
    >>> c = lyapunov_certificate(np.array([[-1.0, 10.0], [0.0, -2.0]]))
    >>> c.verdict, c.eig_stable, c.agrees, bool(c.min_eig_P > 0)
    (True, True, True, True)
    """

    verdict: bool
    P: np.ndarray | None = field(repr=False)
    eps: float = 0.0
    min_eig_P: float = math.nan
    max_eig_lmi: float = math.nan
    eig_stable: bool = False
    agrees: bool = False
    status: str = ""
    explanation: str = ""

    def to_dict(self) -> dict:
        """The scalars (``P`` is in :meth:`arrays`, and absent when no certificate was found)."""
        d = super().to_dict()
        d.pop("P", None)
        return d


@dataclass(frozen=True)
class BoundedRealCertificate(Certificate):
    """Result of :func:`bounded_real_certificate`.

    Attributes
    ----------
    verdict : bool
        True when the returned ``P ≻ 0`` satisfies the bounded-real LMI at
        ``gamma`` strictly on a numerical re-check, which proves ``‖G‖∞ < gamma``.
    gamma : float
        The level certified (the given one, or the LMI minimum when none was given).
    P : ndarray (n, n) or None
    max_eig_lmi : float
        Largest eigenvalue of the LMI matrix at ``(P, gamma)`` (negative).
    hinf_norm : float
        Independent answer: ``‖G‖∞`` from the Hamiltonian level-set method
        (SLICOT AB13DD), ``inf`` for an unstable system.
    hamiltonian_below : bool
        Independent answer: the Hamiltonian at ``gamma`` has no imaginary-axis
        eigenvalue (``‖G‖∞ < gamma``); when ``gamma`` was minimised, at
        ``gamma (1 + rtol)``, since the optimum sits on ``‖G‖∞`` itself.
    agrees : bool
        ``verdict == hamiltonian_below``; when ``gamma`` was minimised, also the
        relative difference to ``hinf_norm`` is below ``rtol``.
    rel_error : float
        ``|gamma − hinf_norm| / hinf_norm`` when gamma was minimised, else NaN.
    status : str
    explanation : str
        One sentence: what was certified, or why not.

    Examples
    --------
    1/(s + 1) has H∞ norm 1: the bounded-real LMI and the Hamiltonian test agree.

    >>> import control
    >>> from workbench.certify import bounded_real_certificate
    >>> c = bounded_real_certificate(control.tf(1, [1, 1]))
    >>> round(c.gamma, 4), round(c.hinf_norm, 4), c.agrees
    (1.0, 1.0, True)
    """

    verdict: bool
    gamma: float
    P: np.ndarray | None = field(repr=False)
    max_eig_lmi: float = math.nan
    hinf_norm: float = math.nan
    hamiltonian_below: bool = False
    agrees: bool = False
    rel_error: float = math.nan
    status: str = ""
    explanation: str = ""

    def to_dict(self) -> dict:
        """The scalars (``P`` is in :meth:`arrays`, and absent when no certificate was found)."""
        d = super().to_dict()
        d.pop("P", None)
        return d


def _solve(prob, feas=1e-10):
    """Clarabel with tight tolerances (gap 1e-10, feasibility ``feas``), falling back to
    looser ones (1e-8, then the solver's defaults)."""
    import warnings

    import cvxpy as cp

    last = None
    threads = solver_threads()
    for tol in (1e-10, 1e-8, None):
        opts = (
            {} if tol is None else dict(tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=max(tol, feas))
        )
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=cp.CLARABEL, max_iter=500, max_threads=threads, **opts)
        except cp.SolverError as exc:
            last = exc
            continue
        if prob.status in ("optimal", "infeasible"):
            return prob.status
        last = prob.status
    if isinstance(last, Exception):
        raise NumericalError(f"LMI solver (Clarabel) failed: {last}") from last
    return prob.status


def _balanced(A, B, C, dt):
    """A balancing similarity (square-root method) when the realisation is
    minimal, else the identity: it conditions the LMI without changing γ."""
    n = A.shape[0]
    try:
        from ..synthesis import balancing_projections

        s, Tl, Tr = balancing_projections(A, B, C, dt)
    except Exception:
        return np.eye(n), np.eye(n)
    if Tl.shape[0] != n or np.linalg.cond(Tl) > 1e8:
        return np.eye(n), np.eye(n)
    return Tl, Tr


def lyapunov_certificate(A, *, eps: float = 1e-6, dt: float | None = None) -> LyapunovCertificate:
    r"""Lyapunov certificate of stability: ``P ≻ 0`` with ``AᵀP + PA ⪯ −εI``
    (continuous) or ``AᵀPA − P ⪯ −εI`` (discrete), solved with cvxpy + Clarabel.

    The LMI is solved in balanced, time-scaled coordinates in the well-conditioned
    form ``P ⪰ I``, ``AᵀP + PA ⪯ −I`` (smallest ``trace P``, a linear objective that needs
    no third cone: for the flagship's 22-state discrete loop, spectral radius 0.9996, it
    solves in 15 interior-point iterations and 0.3 s where the smallest ``λ_max(P)``
    needed 99 iterations and 3 s, and ended "inaccurate" at the tight tolerance); since both
    inequalities are homogeneous in ``P``, ``P`` is then mapped back and scaled
    so that ``P ⪰ I`` and the margin ``ε`` hold in the original coordinates.  The
    verdict re-checks the returned ``P`` numerically and is compared with the
    eigenvalues of ``A``.

    Parameters
    ----------
    A : (n, n) array or StateSpace
        State matrix (a ``StateSpace`` also gives ``dt``).
    eps : float
        Decay margin ε > 0 (relative to ``‖A‖`` scale: use small values).
    dt : float, optional
        Sample time for a discrete ``A`` given as an array (0: continuous).

    Returns
    -------
    LyapunovCertificate
        The verdict, ``P`` in the original coordinates, its smallest eigenvalue, the
        LMI's largest eigenvalue and whether the verdict agrees with the eigenvalues of
        ``A``.

    Examples
    --------
    >>> import numpy as np
    >>> c = lyapunov_certificate(np.array([[-1.0, 10.0], [0.0, -2.0]]))
    >>> c.verdict, c.agrees
    (True, True)
    >>> lyapunov_certificate(np.array([[0.1, 1.0], [0.0, -2.0]])).verdict
    False
    """
    import cvxpy as cp

    if isinstance(A, (control.StateSpace, control.TransferFunction)):
        A_, _, _, _, dt_ = _data(A, "A")
        A, dt = A_, dt_ if dt is None else dt
    A = np.atleast_2d(np.asarray(A, dtype=float))
    dt = 0.0 if dt is None else float(dt)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ModelError(f"A: expected a square matrix, got shape {A.shape}")
    if not eps > 0:
        raise ModelError(f"eps: expected a positive decay margin, got {eps}")
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    eig_stable = bool(np.max(np.abs(ev)) < 1) if dt else bool(np.max(ev.real) < 0)
    # Condition the LMI: a diagonal similarity (matrix balancing) and a scaling of
    # time by ‖A‖ in continuous time.  P is mapped back and re-checked in the
    # original coordinates.
    if n:
        Ab, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
    else:
        Ab, sc = A, np.ones(0)
    alpha = 1.0 if dt else max(1.0, float(np.linalg.norm(Ab, 2)) if n else 1.0)
    As = Ab / alpha
    P = cp.Variable((n, n), symmetric=True)
    I = np.eye(n)
    L = (As.T @ P @ As - P) if dt else (As.T @ P + P @ As)
    cons = [P >> I, (L + L.T) / 2 << -I]
    try:
        status = _solve(cp.Problem(cp.Minimize(cp.trace(P)), cons))
    except NumericalError as exc:
        status = f"solver failed ({exc})"
    if P.value is None or status not in ("optimal", "optimal_inaccurate"):
        return LyapunovCertificate(
            False,
            None,
            eps,
            math.nan,
            math.nan,
            eig_stable,
            agrees=not eig_stable,
            status=str(status),
            explanation=f"no Lyapunov certificate found (solver status {status})",
        )
    # x_b = D⁻¹ x with A_b = D⁻¹ A D: P = D⁻¹ P_b D⁻¹
    Di = np.diag(1.0 / sc)
    Pv = Di @ ((P.value + P.value.T) / 2) @ Di
    Pv = (Pv + Pv.T) / 2

    def lyap(Q):
        return (A.T @ Q @ A - Q) if dt else (A.T @ Q + Q @ A)

    ml0 = float(np.linalg.eigvalsh(lyap(Pv)).max())
    if ml0 < 0:
        # both inequalities are homogeneous in P: scale P so the margin is ε exactly
        Pv = Pv * max(1.0, 1.0 / max(np.linalg.eigvalsh(Pv).min(), 1e-300), eps / -ml0)
    mp = float(np.linalg.eigvalsh(Pv).min())
    ml = float(np.linalg.eigvalsh(lyap(Pv)).max())
    verdict = bool(mp > 0 and ml <= -eps * (1 - 1e-9))
    msg = (
        "stable: Lyapunov certificate found"
        if verdict
        else f"no Lyapunov certificate: min eig P = {mp:.3g}, max eig of the Lyapunov matrix = {ml:.3g}"
    )
    return LyapunovCertificate(
        verdict,
        Pv,
        eps,
        mp,
        ml,
        eig_stable,
        agrees=verdict == eig_stable,
        status=str(status),
        explanation=msg,
    )


def hamiltonian_norm_below(A, B, C, D, gamma, dt=0.0) -> bool:
    r"""Independent test of ``‖G‖∞ < γ`` for a stable ``G``: ``σ̄(D) < γ`` and the
    Hamiltonian (continuous) or symplectic pencil (discrete, via the bilinear
    map) has no eigenvalue on the imaginary axis (Boyd, Balakrishnan & Kabamba 1989).

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    B : (n, nu) array
        Input matrix.
    C : (ny, n) array
        Output matrix.
    D : (ny, nu) array
        Feedthrough matrix.
    gamma : float
        The level γ > 0.
    dt : float, optional
        Sample time, s (0: continuous).

    Returns
    -------
    bool
        Whether ``‖G‖∞ < γ``; False as well when ``G`` is unstable.

    Examples
    --------
    ‖1/(s + 1)‖∞ = 1: below 1.01, not below 0.99.

    >>> import numpy as np
    >>> from workbench.certify import hamiltonian_norm_below
    >>> A, B, C, D = np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1))
    >>> hamiltonian_norm_below(A, B, C, D, 1.01), hamiltonian_norm_below(A, B, C, D, 0.99)
    (True, False)
    """
    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
    n = A.shape[0]
    if n and dt:
        M = np.linalg.inv(np.eye(n) + A)
        A, B, C, D = (
            M @ (A - np.eye(n)),
            math.sqrt(2) * M @ B,
            math.sqrt(2) * C @ M,
            D - C @ M @ B,
        )
    if n and np.max(np.linalg.eigvals(A).real) >= 0:
        return False
    sd = np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0
    if sd >= gamma:
        return False
    if n == 0:
        return True
    R = gamma**2 * np.eye(D.shape[1]) - D.T @ D
    Ri = np.linalg.inv(R)
    Ah = A + B @ Ri @ D.T @ C
    H = np.block([[Ah, B @ Ri @ B.T], [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
    ev = np.linalg.eigvals(H)
    tol = 1e-8 * max(1.0, np.linalg.norm(H, 1))
    return not bool(np.any(np.abs(ev.real) < tol))


def bounded_real_certificate(
    G, gamma: float | None = None, *, rtol: float = 1e-5
) -> BoundedRealCertificate:
    r"""Bounded-real certificate ``‖G‖∞ < γ`` (the KYP / bounded-real lemma).

    Continuous time: ``P ≻ 0`` and

    .. math::
        \begin{bmatrix} A^TP + PA & PB & C^T \\ B^TP & -\gamma I & D^T \\
        C & D & -\gamma I \end{bmatrix} \prec 0,

    discrete time: the same with ``AᵀPA − P``, ``AᵀPB`` and ``BᵀPB − γI``.
    With ``gamma=None`` the smallest γ is found (linear objective) and
    compared with the H∞ norm from the Hamiltonian method; with a given γ the
    LMI is a feasibility problem.  The verdict re-checks ``P`` numerically.

    Parameters
    ----------
    G : StateSpace or TransferFunction
        The system, continuous or discrete.
    gamma : float, optional
        Level to certify; default: minimise.
    rtol : float
        Agreement tolerance between the LMI γ and the Hamiltonian norm.

    Returns
    -------
    BoundedRealCertificate
        The verdict, γ (certified or smallest found), ``P``, the LMI's largest
        eigenvalue, the Hamiltonian H∞ norm and whether the two agree within ``rtol``.

    Examples
    --------
    ``1/(s + 1)`` has ``‖G‖∞ = 1``:

    >>> import control
    >>> c = bounded_real_certificate(control.tf(1, [1, 1]))
    >>> round(c.gamma, 5), c.agrees
    (1.0, True)
    >>> bounded_real_certificate(control.tf(1, [1, 1]), 0.9).verdict
    False
    """
    import cvxpy as cp

    A, B, C, D, dt = _data(G, "G")
    n, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    from ..synthesis import hinfnorm

    hn, _ = hinfnorm(A, B, C, D, dt)
    scale = max(1.0, hn if math.isfinite(hn) else 1.0)
    stable = math.isfinite(hn)
    # work in balanced coordinates (x_b = Tl x); P = Tlᵀ P_b Tl in the original ones
    Tl, Tr = _balanced(A, B, C, dt) if (stable and n) else (np.eye(n), np.eye(n))
    Ab, Bb, Cb = Tl @ A @ Tr, Tl @ B, C @ Tr

    def solve_at(gfix):
        P = cp.Variable((n, n), symmetric=True)
        g = cp.Variable() if gfix is None else float(gfix)
        Inu, Iny = np.eye(nu), np.eye(ny)
        if dt:
            M11, M12, M22 = Ab.T @ P @ Ab - P, Ab.T @ P @ Bb, Bb.T @ P @ Bb - g * Inu
        else:
            M11, M12, M22 = Ab.T @ P + P @ Ab, P @ Bb, -g * Inu
        M = cp.bmat([[M11, M12, Cb.T], [M12.T, M22, D.T], [Cb, D, -g * Iny]])
        margin = 1e-9 * scale
        cons = [P >> margin * np.eye(n), (M + M.T) / 2 << -margin * np.eye(n + nu + ny)]
        prob = cp.Problem(cp.Minimize(g) if gfix is None else cp.Minimize(0), cons)
        # the gap to 1e-10 (γ is the objective), the residuals to 1e-8: P is re-checked
        # below with a strict margin. On the flagship's sensitivity (22 states) the dual
        # residual stalls near 1e-9 while the gap reaches 3e-11, so a feasibility tolerance
        # of 1e-10 ended "inaccurate" after 18 iterations and a second solve at 1e-8 was
        # needed; now one solve of 14 iterations, with γ 5e-11 closer to the Hamiltonian norm
        st = _solve(prob, feas=1e-8)
        if P.value is None or st not in ("optimal", "optimal_inaccurate"):
            return None, None, st
        return (P.value + P.value.T) / 2, (float(g.value) if gfix is None else float(gfix)), st

    def check(Pb, gam):
        Inu, Iny = np.eye(nu), np.eye(ny)
        if dt:
            N11, N12, N22 = Ab.T @ Pb @ Ab - Pb, Ab.T @ Pb @ Bb, Bb.T @ Pb @ Bb - gam * Inu
        else:
            N11, N12, N22 = Ab.T @ Pb + Pb @ Ab, Pb @ Bb, -gam * Inu
        Mv = np.block([[N11, N12, Cb.T], [N12.T, N22, D.T], [Cb, D, -gam * Iny]])
        ml = float(np.linalg.eigvalsh((Mv + Mv.T) / 2).max())
        mp = float(np.linalg.eigvalsh(Pb).min()) if n else 1.0
        return ml, mp

    if not stable:
        gam = float(gamma) if gamma is not None else math.inf
        return BoundedRealCertificate(
            False,
            gam,
            None,
            math.nan,
            hn,
            False,
            agrees=True,
            rel_error=math.nan,
            status="not solved",
            explanation="G is not stable: no bounded-real certificate exists",
        )
    # the feasibility problem at a level just above the Hamiltonian norm: the fallback when
    # the minimisation fails or its optimum does not re-check (ill-conditioned, large norms)
    g_above = hn * (1 + rtol / 2) if hn > 0 else rtol
    try:
        Pb, gam, status = solve_at(gamma)
    except NumericalError:
        if gamma is not None:
            raise
        Pb, gam, status = solve_at(g_above)
    if Pb is None:
        gam = float(gamma) if gamma is not None else math.inf
        hb = hamiltonian_norm_below(A, B, C, D, gam, dt) if math.isfinite(gam) else False
        return BoundedRealCertificate(
            False,
            gam,
            None,
            math.nan,
            hn,
            hb,
            agrees=not hb,
            rel_error=math.nan,
            status=str(status),
            explanation=f"bounded-real LMI infeasible (solver status {status})",
        )
    ml, mp = check(Pb, gam)
    if gamma is None and not (ml < 0 and mp > 0):
        # the optimum sits on the boundary: certify strictly just above it
        for g_try in (gam * (1 + rtol / 4), g_above):
            try:
                P2, g2, st2 = solve_at(g_try)
            except NumericalError:
                continue
            if P2 is not None:
                ml2, mp2 = check(P2, g2)
                if ml2 < 0 and mp2 > 0:
                    Pb, gam, status, ml, mp = P2, g2, st2, ml2, mp2
                    break
    verdict = bool(ml < 0 and mp > 0)
    Pv = Tl.T @ Pb @ Tl
    if gamma is None:
        # a minimised gamma sits on ‖G‖∞ itself, where the Hamiltonian has imaginary-axis
        # eigenvalues by definition: check it just above, at gamma (1 + rtol)
        hb = hamiltonian_norm_below(A, B, C, D, gam * (1 + rtol), dt)
        rel = abs(gam - hn) / hn if hn > 0 else abs(gam)
        agrees = bool(rel <= rtol and verdict == hb)
    else:
        hb = hamiltonian_norm_below(A, B, C, D, gam, dt)
        rel = math.nan
        agrees = verdict == hb
    msg = (
        f"||G||inf < {gam:.6g} certified"
        if verdict
        else f"bounded-real certificate at gamma = {gam:.6g} does not check (max eig {ml:.3g})"
    )
    return BoundedRealCertificate(
        verdict,
        gam,
        Pv,
        ml,
        hn,
        hb,
        agrees=agrees,
        rel_error=rel,
        status=str(status),
        explanation=msg,
    )
