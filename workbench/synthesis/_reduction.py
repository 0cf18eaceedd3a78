"""Model and controller reduction: Hankel singular values, balanced
truncation / residualisation, normalised-coprime-factor reduction and
certified controller-order selection (private)."""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from ..errors import ModelError, SynthesisError
from ..results import Result
from . import _lti
from ._margins import nugap
from ._ncf import stability_margin

__all__ = [
    "hsvd",
    "balred",
    "ncfmr",
    "reduce_controller",
    "balancing_projections",
    "ReducedModel",
    "NcfmrResult",
    "ReductionRow",
    "ReductionTable",
]


def _gramian_factors(A, B, C, dt):
    """Square-root factors ``Lp Lpᵀ = P``, ``Lq Lqᵀ = Q`` of the Gramians of a
    stable system (symmetric eigen-factorisation, negative round-off clipped,
    so the Hankel singular values can never be NaN)."""
    if dt:
        P = sla.solve_discrete_lyapunov(A, B @ B.T)
        Q = sla.solve_discrete_lyapunov(A.T, C.T @ C)
    else:
        P = sla.solve_continuous_lyapunov(A, -B @ B.T)
        Q = sla.solve_continuous_lyapunov(A.T, -C.T @ C)

    def fac(M):
        w, V = np.linalg.eigh((M + M.T) / 2)
        return V * np.sqrt(np.clip(w, 0.0, None))

    return fac(P), fac(Q)


def balancing_projections(A, B, C, dt: float = 0.0):
    """Balancing projections of a stable system (square-root method).

    Parameters
    ----------
    A, B, C : ndarray
        ``(n, n)``, ``(n, nu)``, ``(ny, n)`` data of a stable system (``A`` Hurwitz, or
        Schur in discrete time: the Gramians must exist).
    dt : float
        Sample time, 0 for continuous time.

    Returns
    -------
    hsv : ndarray (n,)
        Hankel singular values, largest first.
    Tl, Tr : ndarray (k, n), (n, k)
        ``Tl Tr = I`` and ``(Tl A Tr, Tl B, C Tr)`` is balanced (both Gramians
        ``diag(hsv[:k])``), ``k`` the number of numerically nonzero HSVs; ``k = n``
        for a minimal realisation, and then ``Tl = Tr⁻¹`` is a similarity.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> import numpy as np
    >>> sys = control.ss(G)
    >>> hsv, Tl, Tr = synthesis.balancing_projections(sys.A, sys.B, sys.C)
    >>> bool(np.allclose(Tl @ Tr, np.eye(len(hsv)))), np.round(hsv, 4).tolist()
    (True, [100.9781, 1.0366, 0.0585])
    """
    Lp, Lq = _gramian_factors(A, B, C, dt)
    U, s, Vt = np.linalg.svd(Lq.T @ Lp)
    k = int(np.sum(s > s[0] * 1e-14)) if s.size and s[0] > 0 else 0
    sr = s[:k] ** -0.5
    Tl = (sr[:, None] * U[:, :k].T) @ Lq.T
    Tr = Lp @ Vt[:k].T * sr[None, :]
    return s, Tl, Tr


def hsvd(G) -> np.ndarray:
    r"""Hankel singular values of ``G`` (continuous or discrete), largest first.

    Square-root method: the stable part (ordered Schur split) has Gramian
    square-root factors ``Lp``, ``Lq``; the HSVs are the singular values of
    ``Lqᵀ Lp``.  Unstable modes (and modes on the stability boundary) are
    reported as ``inf``, first, as MATLAB's ``hsvd`` does.  Never NaN.

    Parameters
    ----------
    G : LTI (ny × nu) with n states

    Returns
    -------
    ndarray (n,)

    Examples
    --------
    SLICOT AB09AD example (7 states, 2 inputs, 3 outputs):

    >>> import numpy as np, control
    >>> A = np.array([[-0.04165, 0, 4.92, -4.92, 0, 0, 0], [-5.21, -12.5, 0, 0, 0, 0, 0],
    ...               [0, 3.33, -3.33, 0, 0, 0, 0], [0.545, 0, 0, 0, -0.545, 0, 0],
    ...               [0, 0, 0, 4.92, -0.04165, 0, 4.92], [0, 0, 0, 0, -5.21, -12.5, 0],
    ...               [0, 0, 0, 0, 0, 3.33, -3.33]])
    >>> B = np.zeros((7, 2)); B[1, 0] = B[5, 1] = 12.5
    >>> C = np.eye(7)[[0, 3, 4]]
    >>> np.round(hsvd(control.ss(A, B, C, 0)), 4)
    array([2.5139, 2.0846, 1.9178, 0.7666, 0.5473, 0.0253, 0.0246])
    """
    A, B, C, D, dt = _lti.ss_data(G, "G")
    (As, Bs, Cs), (Au, _, _) = _lti.stable_unstable_split(A, B, C, dt)
    s = balancing_projections(As, Bs, Cs, dt)[0] if As.size else np.zeros(0)
    full = np.zeros(As.shape[0])
    full[: s.size] = s
    return np.concatenate([np.full(Au.shape[0], np.inf), full])


@dataclass(frozen=True)
class ReducedModel(Result):
    """Result of :func:`balred`.

    Attributes
    ----------
    G : StateSpace
        The reduced model (``order`` states).
    order : int
    n_unstable : int
        Unstable modes kept unchanged.
    hsv : ndarray
        Hankel singular values of the original (``inf`` for unstable modes).
    bound : float
        ``2 Σ_{i>r} σ_i`` over the stable part: the H∞ error bound.
    method : str

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> r = synthesis.balred(control.ss(G), 2)
    >>> r.order, r.method, r.G.nstates, round(r.bound, 4)  # bound: 2 Σ of the dropped HSVs
    (2, 'truncate', 2, 0.1171)
    """

    G: control.StateSpace
    order: int
    n_unstable: int
    hsv: np.ndarray
    bound: float
    method: str


def _reduce_stable(A, B, C, D, r, dt, method):
    s, Tl, Tr = balancing_projections(A, B, C, dt)
    k = Tl.shape[0]
    r = min(r, k)
    Ab, Bb, Cb = Tl @ A @ Tr, Tl @ B, C @ Tr
    if method == "truncate" or r == k:
        return Ab[:r, :r], Bb[:r], Cb[:, :r], D.copy(), s
    A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
    B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
    M = (np.eye(k - r) - A22) if dt else -A22
    # continuous: x2 = −A22⁻¹(A21 x1 + B2 u); discrete: x2 = (I − A22)⁻¹(A21 x1 + B2 u)
    X1 = np.linalg.solve(M, A21)
    X2 = np.linalg.solve(M, B2)
    return A11 + A12 @ X1, B1 + A12 @ X2, C1 + C2 @ X1, D + C2 @ X2, s


def balred(G, order: int, method: str = "truncate") -> ReducedModel:
    r"""Balanced reduction to ``order`` states, continuous or discrete time.

    The stable part is reduced by square-root balanced truncation (Moore 1981;
    ``method="truncate"``) or singular-perturbation balanced residualisation
    (Liu & Anderson 1989; ``method="matchdc"``, exact DC gain, ``z = 1`` in
    discrete time); the unstable part (modes on or beyond the stability
    boundary) is kept unchanged.  Error bound ``‖G − G_r‖∞ ≤ 2 Σ_{i>r} σ_i``
    (Glover 1984; Zhou, Doyle & Glover 1996, §7).

    Parameters
    ----------
    G : LTI
        The model, continuous or discrete.
    order : int
        States of the reduced model, ``n_unstable ≤ order ≤ n``.
    method : {"truncate", "matchdc"}
        Balanced truncation, or residualisation with the exact DC gain.

    Returns
    -------
    ReducedModel
        The reduced model ``G_r``, its order, the number of unstable modes kept, the
        Hankel singular values of ``G`` (``inf`` for the unstable modes) and the error
        bound ``2 Σ_{i>r} σ_i``.

    Raises
    ------
    ModelError
        ``order`` below the number of unstable modes, or out of range.

    Examples
    --------
    >>> import control
    >>> G = control.tf([1, 3], [1, 4, 6, 4, 1])
    >>> r = balred(G, 2)
    >>> r.order, bool(r.bound < 0.2)
    (2, True)
    """
    if method not in ("truncate", "matchdc"):
        raise ModelError(f"method: expected 'truncate' or 'matchdc', got {method!r}")
    A, B, C, D, dt = _lti.ss_data(G, "G")
    n = A.shape[0]
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order <= n:
        raise ModelError(f"order: expected an integer in [0, {n}], got {order!r}")
    (As, Bs, Cs), (Au, Bu, Cu) = _lti.stable_unstable_split(A, B, C, dt)
    nu_ = Au.shape[0]
    if order < nu_:
        raise ModelError(f"order: {order} is below the number of unstable modes ({nu_}) of G")
    rs = order - nu_
    if As.size:
        Ar, Br, Cr, Dr, s = _reduce_stable(As, Bs, Cs, D, rs, dt, method)
    else:
        Ar, Br, Cr, Dr, s = (
            np.zeros((0, 0)),
            np.zeros((0, B.shape[1])),
            np.zeros((C.shape[0], 0)),
            D,
            np.zeros(0),
        )
    hs = np.zeros(As.shape[0])
    hs[: s.size] = s
    hsv = np.concatenate([np.full(nu_, np.inf), hs])
    bound = 2.0 * float(np.sum(s[rs:])) if s.size else 0.0
    Af = sla.block_diag(Ar, Au) if nu_ else Ar
    Bf = np.vstack([Br, Bu])
    Cf = np.hstack([Cr, Cu])
    return ReducedModel(
        G=_lti.make_ss(Af, Bf, Cf, Dr, dt),
        order=int(Af.shape[0]),
        n_unstable=nu_,
        hsv=hsv,
        bound=bound,
        method=method,
    )


@dataclass(frozen=True)
class NcfmrResult(Result):
    """Result of :func:`ncfmr`.

    Attributes
    ----------
    K : StateSpace
        Reduced model ``M̃_r⁻¹ Ñ_r``.
    order : int
    hsv : ndarray
        Hankel singular values of ``[Ñ M̃]`` (all < 1).
    bound : float
        ``‖[Ñ − Ñ_r, M̃ − M̃_r]‖∞ ≤ 2 Σ_{i>r} σ_i``.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> K = synthesis.ncfsyn(G, (s + 2) / s).K
    >>> r = synthesis.ncfmr(K, 2)
    >>> r.order, r.K.nstates, bool(r.bound >= r.hsv[2])
    (2, 2, True)
    """

    K: control.StateSpace
    order: int
    hsv: np.ndarray
    bound: float


def ncfmr(K, order: int) -> NcfmrResult:
    r"""Normalised-coprime-factor balanced truncation (Meyer 1988/1990;
    McFarlane & Glover 1990, §5; Zhou, Doyle & Glover 1996, §7).

    ``K = M̃⁻¹Ñ`` with normalised left coprime factors (stable even when ``K``
    is not); ``[Ñ M̃]`` is balanced-truncated to ``order`` states and
    ``K_r = M̃_r⁻¹ Ñ_r``.  The factor error obeys
    ``‖[Ñ − Ñ_r, M̃ − M̃_r]‖∞ ≤ 2 Σ_{i>r} σ_i``; if that is below ``b(P, K)``
    the reduced controller still stabilises ``P``.  Discrete systems are
    handled through the bilinear transform (which preserves both the HSVs and
    the H∞ error).

    Parameters
    ----------
    K : LTI
        The controller (stable or not), continuous or discrete.
    order : int
        States of the reduced controller, ``0 ≤ order ≤ n``.

    Returns
    -------
    NcfmrResult
        The reduced controller ``K_r`` (same sample time as ``K``), its order, the
        Hankel singular values of ``[Ñ M̃]`` ((n,) array) and the factor error bound.

    Examples
    --------
    >>> import control
    >>> s = control.tf('s')
    >>> r = ncfmr((s + 1) * (s + 3) / (s * (s + 2) * (s + 10)), 2)
    >>> r.order, bool(r.bound < 0.2), bool(max(r.hsv) < 1)
    (2, True, True)
    """
    A, B, C, D, dt = _lti.ss_data(K, "K")
    n = A.shape[0]
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order <= n:
        raise ModelError(f"order: expected an integer in [0, {n}], got {order!r}")
    if dt:
        A, B, C, D = _lti.d2c_bilinear(A, B, C, D, 2.0 / dt)
    nu = D.shape[1]
    Af, Bn, Bm, Cf, Dn, Dm = _lti.nlcf(A, B, C, D)
    Bf = np.hstack([Bn, Bm])
    Df = np.hstack([Dn, Dm])
    Ar, Br, Cr, Dr, s = _reduce_stable(Af, Bf, Cf, Df, order, 0.0, "truncate")
    hsv = np.zeros(n)
    hsv[: s.size] = s
    bound = 2.0 * float(np.sum(hsv[order:]))
    Bnr, Bmr = Br[:, :nu], Br[:, nu:]
    Dnr, Dmr = Dr[:, :nu], Dr[:, nu:]
    Dmi = np.linalg.inv(Dmr)
    Ak = Ar - Bmr @ Dmi @ Cr
    Bk = Bnr - Bmr @ Dmi @ Dnr
    Ck = Dmi @ Cr
    Dk = Dmi @ Dnr
    if dt:
        Ak, Bk, Ck, Dk = _lti.c2d_bilinear(Ak, Bk, Ck, Dk, 2.0 / dt)
    return NcfmrResult(
        K=_lti.make_ss(Ak, Bk, Ck, Dk, dt), order=int(Ak.shape[0]), hsv=hsv, bound=bound
    )


@dataclass(frozen=True)
class ReductionRow(Result):
    """One candidate order of :func:`reduce_controller`.

    Attributes
    ----------
    order : int
    bound : float
        Coprime-factor error bound ``2 Σ_{i>r} σ_i``.
    nugap : float
        ``δν(K, K_r)`` (NaN when not computed).
    b_reduced : float
        ``b(P, K_r)`` (0 when the loop is unstable).
    stable : bool
        Closed loop ``(P, K_r)`` internally stable.
    verdict : bool
        The order is certified: ``min(bound, nugap) < b(P, K)``, stable, and
        ``b(P, K_r) ≥ min_fraction · b(P, K)``.
    explanation : str
        The comparison behind the verdict, with the numbers.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> table = synthesis.reduce_controller(G, synthesis.ncfsyn(G, (s + 2) / s).K)
    >>> row = table.rows[0]
    >>> row.order, row.verdict  # order 0 is not certified
    (0, False)
    """

    order: int
    bound: float
    nugap: float
    b_reduced: float
    stable: bool
    verdict: bool
    explanation: str = ""


@dataclass(frozen=True)
class ReductionTable(Result):
    """Result of :func:`reduce_controller`.

    Attributes
    ----------
    rows : tuple of ReductionRow
        Every order from 0 to ``n_K``.
    chosen_order : int
        The smallest certified order.
    K_reduced : StateSpace
        The reduced controller (negative feedback, like ``K``).
    b_full : float
        ``b(P, K)``.
    min_fraction : float
    hsv : ndarray
        Hankel singular values of ``[Ñ M̃]`` of ``K``.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> K = synthesis.ncfsyn(G, (s + 2) / s).K
    >>> table = synthesis.reduce_controller(G, K)
    >>> K.nstates, table.chosen_order, table.K_reduced.nstates, round(table.b_full, 4)
    (5, 3, 3, 0.3953)
    """

    rows: tuple
    chosen_order: int
    K_reduced: control.StateSpace = field(repr=False)
    b_full: float = 0.0
    min_fraction: float = 0.0
    hsv: np.ndarray = field(default=None, repr=False)

    @property
    def chosen(self) -> ReductionRow:
        return next(r for r in self.rows if r.order == self.chosen_order)


def _row_explanation(r, cert, stable, bound, ng, crit, b0, br, min_fraction, keeps) -> str:
    """The sentence of one :class:`ReductionRow`: which conditions hold, with the numbers."""
    what = "bound 2Σσ_i" if math.isnan(ng) or bound <= ng else "ν-gap"
    parts = [
        f"{what} {crit:.4g} {'<' if crit < b0 else '≥'} b(P, K) = {b0:.4g}",
        "closed loop stable" if stable else "closed loop (P, K_r) unstable",
        f"b(P, K_r) = {br:.4g} {'≥' if keeps else '<'} {min_fraction:.3g}·b(P, K) "
        f"= {min_fraction * b0:.4g}",
    ]
    return f"order {r} {'certified' if cert else 'not certified'}: " + "; ".join(parts)


#: Environment variable: BLAS threads for the small dense LTI work (Riccati and Lyapunov
#: solves, frequency responses of systems with tens of states). Default 1: on these sizes
#: a second BLAS thread costs more in synchronisation than it saves (and oversubscribes a
#: machine running several processes); ``auto`` leaves the BLAS library's own setting.
BLAS_THREADS_ENV = "WORKBENCH_BLAS_THREADS"


def blas_threads():
    """A context manager limiting the BLAS threads to ``$WORKBENCH_BLAS_THREADS`` (default 1;
    ``auto``: no limit), through threadpoolctl."""
    value = os.environ.get(BLAS_THREADS_ENV, "1").strip().lower()
    if value in ("", "auto"):
        return contextlib.nullcontext()
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ModelError(
            f"environment {BLAS_THREADS_ENV} = {value!r}: expected a thread count >= 1 or 'auto'"
        )
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=n, user_api="blas")


def reduce_controller(
    P, K, *, min_fraction: float = 2.0 / 3.0, use_nugap: bool = True, orders=None
) -> ReductionTable:
    r"""The smallest-order controller whose reduction is certified.

    ``K`` is reduced by :func:`ncfmr` to every order ``r``.  Order ``r`` is
    certified when (i) the coprime-factor error bound ``2 Σ_{i>r} σ_i`` or the
    ν-gap ``δν(K, K_r)`` is below ``b(P, K)`` (either guarantees that ``K_r``
    stabilises ``P``: Zhou, Doyle & Glover 1996, §17; Vinnicombe 2001), (ii)
    the closed loop ``(P, K_r)`` is verified internally stable in state space,
    and (iii) ``b(P, K_r) ≥ min_fraction · b(P, K)``.

    Parameters
    ----------
    P : LTI (ny × nu)
        Plant.
    K : LTI (nu × ny)
        Controller, negative feedback.
    min_fraction : float
        Fraction of ``b(P, K)`` the reduced loop must keep (default 2/3).
    use_nugap : bool
        Also compute ``δν(K, K_r)`` (less conservative than the bound).
    orders : iterable of int, optional
        Orders to try (default ``0 … n_K``).

    Returns
    -------
    ReductionTable

    Raises
    ------
    SynthesisError
        ``K`` does not stabilise ``P``.

    Notes
    -----
    Runs with the BLAS threads limited to ``$WORKBENCH_BLAS_THREADS`` (default 1; ``auto``
    leaves the library's setting).

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> table = synthesis.reduce_controller(G, synthesis.ncfsyn(G, (s + 2) / s).K)
    >>> next(r.order for r in table.rows if r.verdict) == table.chosen_order
    True
    """
    with blas_threads():
        return _reduce_controller(P, K, min_fraction, use_nugap, orders)


def _reduce_controller(P, K, min_fraction, use_nugap, orders) -> ReductionTable:
    Pd = _lti.ss_data(P, "P")
    Kd = _lti.ss_data(K, "K")
    if not (0 < min_fraction <= 1):
        raise ModelError(f"min_fraction: expected a number in (0, 1], got {min_fraction}")
    dt = Pd[4]
    Pm = _lti.minreal(*Pd[:4])
    Km = _lti.minreal(*Kd[:4])
    Kmin = _lti.make_ss(*Km, Kd[4])
    b0, _ = stability_margin(Pm, Km, dt)
    if b0 <= 0:
        raise SynthesisError("reduce_controller: K does not stabilise P")
    nk = Km[0].shape[0]
    orders = range(0, nk + 1) if orders is None else sorted(set(int(o) for o in orders))
    rows, chosen, Kbest, hsv = [], None, None, None
    for r in orders:
        if r > nk or r < 0:
            raise ModelError(f"orders: {r} outside [0, {nk}]")
        if r == nk:
            Kr, bound, hsv_r = Kmin, 0.0, None
        else:
            res = ncfmr(Kmin, r)
            Kr, bound, hsv_r = res.K, res.bound, res.hsv
        hsv = hsv_r if hsv_r is not None else hsv
        Krd = _lti.ss_data(Kr)[:4]
        br, _ = stability_margin(Pm, Krd, dt)
        stable = br > 0
        ng = nugap(Kmin, Kr) if (use_nugap and r < nk) else (0.0 if r == nk else math.nan)
        crit = min(bound, ng) if not math.isnan(ng) else bound
        keeps = br >= min_fraction * b0 * (1 - 1e-12)
        cert = bool(stable and crit < b0 and keeps)
        rows.append(
            ReductionRow(
                order=r,
                bound=float(bound),
                nugap=float(ng),
                b_reduced=float(br),
                stable=bool(stable),
                verdict=cert,
                explanation=_row_explanation(
                    r, cert, bool(stable), bound, ng, crit, b0, br, min_fraction, keeps
                ),
            )
        )
        if cert and chosen is None:
            chosen, Kbest = r, Kr
    if chosen is None:
        chosen, Kbest = nk, Kmin
    if hsv is None:
        hsv = ncfmr(Kmin, 0).hsv if nk else np.zeros(0)
    return ReductionTable(
        rows=tuple(rows),
        chosen_order=int(chosen),
        K_reduced=Kbest,
        b_full=float(b0),
        min_fraction=float(min_fraction),
        hsv=hsv,
    )
