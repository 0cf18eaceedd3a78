"""Trajectory checks for adaptive laws, and an LMI decay certificate for linear error dynamics.

Each check is a plain function that returns a frozen result with

* ``verdict`` (bool) and the key figures,
* ``explanation``: one or two sentences a designer can read,
* ``to_dict()`` for JSON (the one encoding of :mod:`workbench.results`), ``arrays()``
  for npz, ``require()`` (raises :class:`~workbench.errors.CertificateFailed`), and
  ``plot(ax=None)`` returning matplotlib artists.

Checks
------
projection_invariance    max_t ‖w(t)‖/M over a simulated trajectory, with the worst sample
lyapunov_decrease        V(t) non-increasing to tolerance; analytic V̇ against dV/dt
tracking_convergence     Barbalat-type: e bounded, ∫e² finite, ė bounded, e → 0 in the tail
lmi_decay_certificate    P ≻ 0, AᵀP + PA + 2αP ≼ 0 with cvxpy + Clarabel
pd_integral_lmi          the same for s³ + k_d s² + k_p s + k_i (PD + integral loop per axis)
max_lmi_decay_rate       largest certified α by bisection on the LMI

Examples
--------
>>> import numpy as np
>>> from workbench.certify import trajectory
>>> t = np.linspace(0.0, 10.0, 1001)
>>> trajectory.tracking_convergence(t, np.exp(-t), tol=1e-3).verdict
True
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import MissingDependency, ModelError
from ..results import jsonable
from ._certificate import Certificate, solver_threads

__all__ = [
    "ProjectionInvariance",
    "LyapunovDecrease",
    "TrackingConvergence",
    "LMIDecayCertificate",
    "projection_invariance",
    "lyapunov_decrease",
    "tracking_convergence",
    "lmi_decay_certificate",
    "pd_integral_lmi",
    "max_lmi_decay_rate",
]


def _ax(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _time(t, n, name):
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size != n or t.size < 2:
        raise ModelError(
            f"{name}: t has {t.size} samples but the signal has {n}; expected equal counts >= 2"
        )
    if np.any(np.diff(t) <= 0):
        raise ModelError(f"{name}: t must be strictly increasing")
    return t


# --------------------------------------------------------------------------- projection
@dataclass(frozen=True)
class ProjectionInvariance(Certificate):
    """Result of :func:`projection_invariance`.

    Attributes
    ----------
    verdict : bool
        max ratio ≤ 1 + tol.
    max_ratio : float
        max over time and vectors of ‖w(t)‖/M.
    t_worst : float
        Time of the worst sample, s.
    index_worst : tuple
        Index of the worst vector within a sample (batch, channel ...).
    tol : float
    explanation : str
    t, ratio : arrays
        Time and the largest ratio per sample (for plotting).

    Examples
    --------
    Weights that stay on or inside the ball ‖w‖ ≤ 1 pass.

    >>> import numpy as np
    >>> from workbench.certify import projection_invariance
    >>> r = projection_invariance([0.0, 1.0], np.array([[0.6, 0.8], [1.0, 0.0]]), 1.0)
    >>> r.verdict, r.max_ratio
    (True, 1.0)
    """

    verdict: bool
    max_ratio: float
    t_worst: float
    index_worst: tuple
    tol: float
    explanation: str
    t: np.ndarray = field(repr=False)
    ratio: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        return jsonable(
            {
                "check": "projection_invariance",
                "verdict": self.verdict,
                "max_ratio": self.max_ratio,
                "t_worst": self.t_worst,
                "index_worst": list(self.index_worst),
                "tol": self.tol,
                "explanation": self.explanation,
            }
        )

    def plot(self, ax=None):
        ax = _ax(ax)
        arts = ax.plot(self.t, self.ratio, label="max ‖w‖/M")
        arts.append(ax.axhline(1.0 + self.tol, color="r", ls="--", label="1 + tol"))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("‖w(t)‖ / M")
        return arts


def projection_invariance(t, w, M, tol: float = 1e-6) -> ProjectionInvariance:
    """Check that weights stay in the ball ‖w‖ ≤ M along a trajectory (Theorem 1 of the octorotor study).

    Parameters
    ----------
    t : (T,) array
        Sample times, s.
    w : (T, ..., n) array
        Weight vectors along the last axis.
    M : float or (...,) array
        Radii, broadcast against ``w[0, ..., 0]``.
    tol : float
        Accepted relative excess.

    Returns
    -------
    ProjectionInvariance
        The verdict (max ‖w‖/M ≤ 1 + tol), the largest ratio with its time and vector
        index, and the per-sample largest ratio ``ratio`` (T,).

    Examples
    --------
    >>> import numpy as np
    >>> r = projection_invariance([0.0, 1.0], np.array([[0.6, 0.8], [1.0, 0.0]]), 1.0)
    >>> r.verdict, r.max_ratio, r.t_worst
    (True, 1.0, 0.0)
    """
    w = np.asarray(w, dtype=float)
    if w.ndim < 2:
        raise ModelError(f"projection_invariance: w has shape {w.shape}; expected (T, ..., n)")
    t = _time(t, w.shape[0], "projection_invariance")
    M = np.asarray(M, dtype=float)
    if np.any(M <= 0):
        raise ModelError(f"projection_invariance: M = {M.tolist()!r}; expected radii > 0")
    ratio = np.linalg.norm(w, axis=-1) / M
    flat = ratio.reshape(ratio.shape[0], -1)
    k, j = np.unravel_index(int(np.argmax(flat)), flat.shape)
    worst = float(flat[k, j])
    idx = tuple(int(i) for i in np.unravel_index(j, ratio.shape[1:])) if ratio.ndim > 1 else ()
    ok = bool(worst <= 1.0 + tol)
    expl = f"max ‖w‖/M = {worst:.12g} at t = {t[k]:.4g} s (vector {idx}); " + (
        f"within the bound 1 + {tol:g}."
        if ok
        else f"exceeds the bound 1 + {tol:g} by {worst - 1.0:.3g}."
    )
    return ProjectionInvariance(ok, worst, float(t[k]), idx, float(tol), expl, t, flat.max(axis=1))


# --------------------------------------------------------------------------- Lyapunov
@dataclass(frozen=True)
class LyapunovDecrease(Certificate):
    """Result of :func:`lyapunov_decrease`.

    Attributes
    ----------
    verdict : bool
        V non-increasing to tolerance and (if V̇ was given) analytic V̇ matches dV/dt.
    max_increase : float
        Largest V(t_{k+1}) − V(t_k) (≤ 0 for a strictly decreasing V).
    t_max_increase : float
        Time t_{k+1} of that step, s.
    tol_increase : float
        Accepted increase: atol + rtol·max|V|.
    derivative_error : float or None
        max |V̇_analytic − dV/dt| / max(|V̇|) (None without V̇).
    derivative_rtol : float
    explanation : str

    Examples
    --------
    V = e^(−t) decreases, and its analytic derivative matches the numerical one.

    >>> import numpy as np
    >>> from workbench.certify import lyapunov_decrease
    >>> t = np.linspace(0, 1, 201)
    >>> r = lyapunov_decrease(t, np.exp(-t), -np.exp(-t))
    >>> r.verdict, bool(r.max_increase <= 0), bool(r.derivative_error < 1e-4)
    (True, True, True)
    """

    verdict: bool
    max_increase: float
    t_max_increase: float
    tol_increase: float
    derivative_error: float | None
    derivative_rtol: float
    explanation: str
    t: np.ndarray = field(repr=False)
    V: np.ndarray = field(repr=False)
    Vdot: np.ndarray | None = field(repr=False, default=None)

    def to_dict(self) -> dict:
        return jsonable(
            {
                "check": "lyapunov_decrease",
                "verdict": self.verdict,
                "max_increase": self.max_increase,
                "t_max_increase": self.t_max_increase,
                "tol_increase": self.tol_increase,
                "derivative_error": self.derivative_error,
                "derivative_rtol": self.derivative_rtol,
                "explanation": self.explanation,
            }
        )

    def plot(self, ax=None):
        ax = _ax(ax)
        arts = ax.plot(self.t, self.V, label="V(t)")
        arts.append(ax.axvline(self.t_max_increase, color="r", ls=":", label="largest increase"))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("V")
        return arts


def lyapunov_decrease(
    t, V, Vdot=None, rtol: float = 1e-9, atol: float = 1e-12, derivative_rtol: float = 1e-2
) -> LyapunovDecrease:
    """Check V(t) non-increasing along a trajectory, and the analytic V̇ against dV/dt.

    Parameters
    ----------
    t : (T,) array
        s.
    V : (T,) or (T, N) array
        Lyapunov function samples (each column a trajectory).
    Vdot : same shape as V, optional
        Analytic derivative along the trajectory; compared with a second-order finite
        difference (``numpy.gradient``), relative to max |V̇|.
    rtol, atol : float
        The accepted step increase is atol + rtol·max|V| (integration tolerance).
    derivative_rtol : float
        Accepted error of the analytic V̇ against dV/dt, relative to max |V̇|.

    Returns
    -------
    LyapunovDecrease
        The verdict (non-increasing, and V̇ matching when given), the largest step
        increase and its time, the derivative error (None without ``Vdot``) and the
        samples.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 201)
    >>> r = lyapunov_decrease(t, np.exp(-t), -np.exp(-t))
    >>> r.verdict, r.derivative_error < 1e-4
    (True, True)
    """
    V = np.asarray(V, dtype=float)
    V2 = V.reshape(V.shape[0], -1)
    t = _time(t, V.shape[0], "lyapunov_decrease")
    if not np.all(np.isfinite(V2)):
        raise ModelError("lyapunov_decrease: V contains non-finite values")
    dV = np.diff(V2, axis=0)
    k, j = np.unravel_index(int(np.argmax(dV)), dV.shape)
    inc = float(dV[k, j])
    tol_inc = float(atol + rtol * np.max(np.abs(V2)))
    ok_dec = inc <= tol_inc
    derr = None
    ok_der = True
    if Vdot is not None:
        Vd = np.asarray(Vdot, dtype=float).reshape(V2.shape)
        num = np.gradient(V2, t, axis=0, edge_order=2)
        scale = max(float(np.max(np.abs(Vd))), 1e-300)
        derr = float(np.max(np.abs(Vd - num)) / scale)
        ok_der = derr <= derivative_rtol
    ok = bool(ok_dec and ok_der)
    parts = [
        f"largest step increase of V is {inc:.3g} at t = {t[k + 1]:.4g} s "
        + ("(within" if ok_dec else "(exceeds")
        + f" the tolerance {tol_inc:.3g})"
    ]
    if derr is not None:
        parts.append(
            f"analytic V̇ matches dV/dt to {derr:.3g} of max|V̇| "
            + ("(≤" if ok_der else "(>")
            + f" {derivative_rtol:g})"
        )
    expl = "; ".join(parts) + (
        ": V is non-increasing." if ok else ": the claimed decrease does not hold."
    )
    return LyapunovDecrease(
        ok,
        inc,
        float(t[k + 1]),
        tol_inc,
        derr,
        float(derivative_rtol),
        expl,
        t,
        V,
        None if Vdot is None else np.asarray(Vdot, dtype=float),
    )


# --------------------------------------------------------------------------- convergence
@dataclass(frozen=True)
class TrackingConvergence(Certificate):
    """Result of :func:`tracking_convergence`.

    Attributes
    ----------
    verdict : bool
        e bounded, ė bounded (uniform continuity) and max|e| over the tail ≤ tol.
    tail_error : float
        max ‖e‖ over the final ``tail`` fraction of the horizon.
    peak_error : float
        max ‖e‖ over the whole run.
    ise : float
        ∫‖e‖² dt (trapezoid), finite by construction of a finite run; reported.
    tail_ise_fraction : float
        Share of ∫‖e‖² accumulated in the tail (≈ 0 when ∫e² converges).
    max_rate : float
        max ‖ė‖ from finite differences (bounded ⇒ e uniformly continuous).
    tol : float
    explanation : str

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.certify import tracking_convergence
    >>> t = np.linspace(0, 10, 1001)
    >>> r = tracking_convergence(t, np.exp(-t), tol=1e-3)
    >>> r.verdict, bool(r.tail_error < 1e-3), round(r.peak_error, 6)
    (True, True, 1.0)
    """

    verdict: bool
    tail_error: float
    peak_error: float
    ise: float
    tail_ise_fraction: float
    max_rate: float
    tol: float
    t_tail: float
    explanation: str
    t: np.ndarray = field(repr=False)
    enorm: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        return jsonable(
            {
                "check": "tracking_convergence",
                "verdict": self.verdict,
                "tail_error": self.tail_error,
                "peak_error": self.peak_error,
                "ise": self.ise,
                "tail_ise_fraction": self.tail_ise_fraction,
                "max_rate": self.max_rate,
                "tol": self.tol,
                "t_tail": self.t_tail,
                "explanation": self.explanation,
            }
        )

    def plot(self, ax=None):
        ax = _ax(ax)
        arts = ax.semilogy(self.t, np.maximum(self.enorm, 1e-300), label="‖e(t)‖")
        arts.append(ax.axhline(self.tol, color="r", ls="--", label="tol"))
        arts.append(ax.axvline(self.t_tail, color="k", ls=":", label="tail"))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("‖e‖")
        return arts


def tracking_convergence(
    t, e, tol: float, tail: float = 0.2, bound: float = 1e6
) -> TrackingConvergence:
    """Barbalat-type convergence check of a tracking error.

    Barbalat: if ∫e² is finite and e is uniformly continuous (ė bounded), then e → 0.  On a
    finite run this is read as: ‖e‖ and ‖ė‖ stay below ``bound``, the tail carries a
    negligible share of ∫‖e‖², and max ‖e‖ over the final ``tail`` fraction is ≤ ``tol``.

    Parameters
    ----------
    t : (T,) array
    e : (T,) or (T, m) array
        Error samples (rows: time).
    tol : float
        Accepted final error (units of e).
    tail : float
        Fraction of the horizon taken as "final".
    bound : float
        Divergence threshold on ‖e‖ and ‖ė‖.

    Returns
    -------
    TrackingConvergence
        The verdict, the tail and peak error norms, ∫‖e‖² dt, the tail's share of it,
        max ‖ė‖, the tail's start time (s) and ‖e‖ per sample.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 10, 1001)
    >>> tracking_convergence(t, np.exp(-t), tol=1e-3).verdict
    True
    """
    e = np.asarray(e, dtype=float)
    e2 = e.reshape(e.shape[0], -1)
    t = _time(t, e.shape[0], "tracking_convergence")
    if not (0 < tail < 1):
        raise ModelError(f"tracking_convergence: tail = {tail!r}; expected a fraction in (0, 1)")
    en = np.linalg.norm(e2, axis=1)
    finite = bool(np.all(np.isfinite(en)))
    t_tail = t[0] + (1 - tail) * (t[-1] - t[0])
    mask = t >= t_tail
    tail_err = float(np.max(en[mask])) if finite else np.inf
    peak = float(np.max(en)) if finite else np.inf
    if finite:
        rate = float(np.max(np.linalg.norm(np.gradient(e2, t, axis=0), axis=1)))
        ise = float(np.trapezoid(en**2, t))
        ise_tail = float(np.trapezoid(en[mask] ** 2, t[mask])) if mask.sum() > 1 else 0.0
        frac = ise_tail / ise if ise > 0 else 0.0
    else:
        rate, ise, frac = np.inf, np.inf, 1.0
    ok = bool(finite and peak <= bound and rate <= bound and tail_err <= tol)
    if not finite or peak > bound:
        expl = f"the error diverges (peak ‖e‖ = {peak:.3g} > {bound:g})."
    else:
        expl = (
            f"‖e‖ peaks at {peak:.3g}, ends at max {tail_err:.3g} over t ≥ {t_tail:.4g} s "
            f"(tol {tol:g}); the tail carries {100 * frac:.2g} % of ∫‖e‖²; max ‖ė‖ = {rate:.3g}: "
            + ("the error converges." if ok else "the error does not settle within tol.")
        )
    return TrackingConvergence(
        ok, tail_err, peak, ise, frac, rate, float(tol), float(t_tail), expl, t, en
    )


# --------------------------------------------------------------------------- LMI
@dataclass(frozen=True)
class LMIDecayCertificate(Certificate):
    """Result of :func:`lmi_decay_certificate`.

    Attributes
    ----------
    verdict : bool
        The LMI P ≻ εI, AᵀP + PA + 2αP ≼ −εI is feasible (solver status optimal and the
        returned P re-checked by eigenvalues).
    alpha : float
        Decay rate asked for, 1/s (α = 0: plain Lyapunov stability).
    P : (n, n) array or None
    min_eig_P, max_eig_lhs : float
        λ_min(P̄) and λ_max(ĀᵀP̄ + P̄Ā + 2αP̄) of the solution in balanced coordinates
        (normalised so λ_max(P̄) ≤ 1).
    eig_decay : float
        −max Re λ(A), the exact decay rate (independent cross-check).
    status : str
        Solver status.
    explanation : str

    Examples
    --------
    The eigenvalues −1 and −2 allow any decay rate below 1.

    >>> import numpy as np
    >>> from workbench.certify import lmi_decay_certificate
    >>> A = np.array([[-1.0, 10.0], [0.0, -2.0]])
    >>> lmi_decay_certificate(A, 0.5).verdict, lmi_decay_certificate(A, 1.5).verdict
    (True, False)
    """

    verdict: bool
    alpha: float
    P: np.ndarray | None = field(repr=False)
    min_eig_P: float
    max_eig_lhs: float
    eig_decay: float
    status: str
    explanation: str
    eigenvalues: np.ndarray = field(repr=False, default=None)

    def to_dict(self) -> dict:
        return jsonable(
            {
                "check": "lmi_decay_certificate",
                "verdict": self.verdict,
                "alpha": self.alpha,
                "min_eig_P": self.min_eig_P,
                "max_eig_lhs": self.max_eig_lhs,
                "eig_decay": self.eig_decay,
                "status": self.status,
                "explanation": self.explanation,
            }
        )

    def plot(self, ax=None):
        ax = _ax(ax)
        ev = self.eigenvalues
        arts = [ax.scatter(ev.real, ev.imag, marker="x", label="eig(A)")]
        arts.append(ax.axvline(-self.alpha, color="r", ls="--", label="−α"))
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
        return arts


def _solve_decay_lmi(A, alpha, eps):
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - cvxpy is a core dependency
        raise MissingDependency("cvxpy", "LMI certificate") from exc
    n = A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    lhs = A.T @ P + P @ A + 2 * alpha * P
    cons = [P >> eps * np.eye(n), 0.5 * (lhs + lhs.T) << -eps * np.eye(n), P << np.eye(n)]
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(
                "ignore", UserWarning
            )  # "may be inaccurate": P is re-checked below
            prob.solve(solver=cp.CLARABEL, max_threads=solver_threads())
    except cp.error.SolverError as exc:
        return None, f"solver error: {exc}"
    except BaseException as exc:  # Clarabel's Rust panics surface as pyo3 PanicException
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return None, f"solver failure: {type(exc).__name__}: {exc}"
    if P.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        return None, str(prob.status)
    return 0.5 * (P.value + P.value.T), str(prob.status)


def lmi_decay_certificate(
    A, alpha: float = 0.0, eps: float = 1e-7, balance: bool = True
) -> LMIDecayCertificate:
    """LMI certificate that ẋ = A x decays at least as e^{−αt}: find P with
    εI ≼ P ≼ I and AᵀP + PA + 2αP ≼ −εI (cvxpy, solver Clarabel).

    Parameters
    ----------
    A : (n, n) array
        Error-dynamics matrix.
    alpha : float
        Required decay rate ≥ 0, 1/s (the D-stability region Re s < −α).
    eps : float
        Strictness margin.
    balance : bool
        Solve for the diagonally balanced Ā = T⁻¹AT (``scipy.linalg.matrix_balance``; decay
        rates are invariant under similarity) and map back, P = T⁻ᵀ P̄ T⁻¹.  Needed for
        badly scaled loops (e.g. torque paths with 1/I ≈ 7e4).  The eigenvalue re-check is
        done on the balanced problem.

    Returns
    -------
    LMIDecayCertificate
        The verdict, α, ``P`` (None when the solver finds none), λ_min(P), the largest
        eigenvalue of AᵀP + PA + 2αP, the exact decay rate −max Re λ(A) (1/s), the
        solver status and the eigenvalues of ``A``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-2.0, -3.0]])      # poles −1, −2
    >>> lmi_decay_certificate(A, 0.9).verdict, lmi_decay_certificate(A, 1.1).verdict
    (True, False)
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.all(np.isfinite(A)):
        raise ModelError(
            f"lmi_decay_certificate: A has shape {A.shape}; expected a finite square matrix"
        )
    if not (np.isfinite(alpha) and alpha >= 0):
        raise ModelError(f"lmi_decay_certificate: alpha = {alpha!r}; expected a decay rate >= 0")
    ev = np.linalg.eigvals(A)
    eig_decay = float(-np.max(ev.real))
    if balance:
        from scipy.linalg import matrix_balance

        Ab, (sc, perm) = matrix_balance(A, permute=False, separate=True)
        T = np.diag(sc)
    else:
        Ab, T = A, np.eye(A.shape[0])
    Pb, status = _solve_decay_lmi(Ab, alpha, eps)
    P = None
    if Pb is not None:
        lam = np.linalg.eigvalsh(Pb)
        lhs = Ab.T @ Pb + Pb @ Ab + 2 * alpha * Pb
        mx = float(np.max(np.linalg.eigvalsh(0.5 * (lhs + lhs.T))))
        ok = bool(lam[0] > 0 and mx < 0)
        mn = float(lam[0])
        Ti = np.linalg.inv(T)
        P = Ti.T @ Pb @ Ti
    else:
        ok, mn, mx = False, float("nan"), float("nan")
    if ok:
        expl = (
            f"P ≻ 0 found (λ_min(P) = {mn:.3g}) with AᵀP + PA + 2αP ≼ {mx:.3g}: every solution decays "
            f"at least as e^(−{alpha:g} t); the exact rate from the eigenvalues is {eig_decay:.4g} 1/s."
        )
    else:
        expl = (
            f"no certificate for decay rate {alpha:g} 1/s (solver: {status}); the exact rate from the "
            f"eigenvalues is {eig_decay:.4g} 1/s."
        )
    return LMIDecayCertificate(ok, float(alpha), P, mn, mx, eig_decay, status, expl, ev)


def pd_integral_lmi(kp: float, kd: float, ki: float, alpha: float = 0.0) -> LMIDecayCertificate:
    """LMI certificate for the per-axis error dynamics of a PD + integral loop,
    e⃛ + k_d ë + k_p ė + k_i e = 0 (companion form of s³ + k_d s² + k_p s + k_i).

    With an ideal inner loop and acceleration injection, k_i is Razinkova's γ; with torque
    injection k_i = γ g/(I k_p,att).  Routh–Hurwitz: stable iff k_p, k_d, k_i > 0 and k_i < k_p k_d.

    Parameters
    ----------
    kp : float
        Coefficient of ė, 1/s².
    kd : float
        Coefficient of ë, 1/s.
    ki : float
        Coefficient of e, 1/s³.
    alpha : float, optional
        Required decay rate ≥ 0, 1/s.

    Returns
    -------
    LMIDecayCertificate
        :func:`lmi_decay_certificate` of the 3 × 3 companion matrix.

    Examples
    --------
    >>> pd_integral_lmi(4.0, 3.0, 2.0).verdict, pd_integral_lmi(4.0, 3.0, 13.0).verdict
    (True, False)
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]], dtype=float)
    return lmi_decay_certificate(A, alpha)


def max_lmi_decay_rate(A, tol: float = 1e-4, hi: float | None = None) -> float:
    """Largest α (to ``tol``) for which :func:`lmi_decay_certificate` succeeds (bisection).

    Parameters
    ----------
    A : (n, n) array
        Error-dynamics matrix.
    tol : float, optional
        Bisection tolerance, relative to max(1, α).
    hi : float, optional
        Upper end of the bisection, 1/s; by default max |λ(A)| + 1.

    Returns
    -------
    float
        The largest certified decay rate α, 1/s; 0.0 if even α = 0 cannot be certified.

    Examples
    --------
    The largest certified decay rate is the slowest eigenvalue's, 1/s.

    >>> import numpy as np
    >>> from workbench.certify import max_lmi_decay_rate
    >>> round(max_lmi_decay_rate(np.array([[-1.0, 10.0], [0.0, -2.0]])), 3)
    1.0
    """
    A = np.asarray(A, dtype=float)
    if not lmi_decay_certificate(A, 0.0).verdict:
        return 0.0
    lo = 0.0
    hi = float(np.max(np.abs(np.linalg.eigvals(A)))) + 1.0 if hi is None else float(hi)
    while hi - lo > tol * max(1.0, lo):
        mid = 0.5 * (lo + hi)
        if lmi_decay_certificate(A, mid).verdict:
            lo = mid
        else:
            hi = mid
    return lo
