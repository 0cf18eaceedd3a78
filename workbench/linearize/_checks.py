"""Structural checks of LTI models: controllability and observability with PBH tests."""

from __future__ import annotations

import numpy as np

from ..errors import ModelError

__all__ = ["pbh_check", "check_minimal"]


def _names(sys, kind, n):
    try:
        names = list(getattr(sys, f"{kind}_labels"))
        if len(names) == n:
            return names
    except (AttributeError, TypeError):
        pass
    return [f"{kind}[{i}]" for i in range(n)]


def pbh_check(A, B, C, *, tol: float = 1e-9) -> dict:
    """Popov–Belevitch–Hautus test at every eigenvalue of A.

    The input and output matrices are scaled to the norm of A first (a scalar scaling,
    so ranks are unchanged; the rotor-failure model has ‖B‖ ≈ 1e5 ‖A‖).

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    C : (p, n) array
    tol : float
        A mode is uncontrollable (unobservable) when the smallest singular value of
        [A − λI, B] ([A − λI; C]) is below ``tol`` times the largest.

    Returns
    -------
    dict
        ``eigenvalues`` (n,), ``ctrb_margin`` and ``obsv_margin`` (n,) (relative smallest
        singular values), ``uncontrollable`` and ``unobservable`` (lists of eigenvalues),
        ``ctrb_rank`` and ``obsv_rank`` (Kalman ranks).

    Examples
    --------
    The Crazyflie's reduced rotor-failure model is controllable and observable at every mode.

    >>> import workbench as wb
    >>> rf = wb.linearize.rotor_failure_model("crazyflie21", failed_rotor=4, ignore_limits=True)
    >>> r = wb.linearize.pbh_check(rf.A, rf.B, rf.C)
    >>> r["uncontrollable"], r["unobservable"], len(r["eigenvalues"])
    ([], [], 5)
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    n = A.shape[0]
    a = max(np.linalg.norm(A, 2), 1.0)
    Bs = B * (a / max(np.linalg.norm(B, 2), 1e-300))
    Cs = C * (a / max(np.linalg.norm(C, 2), 1e-300))
    lam = np.linalg.eigvals(A)
    cm, om = [], []
    for l in lam:
        s = np.linalg.svd(np.hstack([A - l * np.eye(n), Bs]), compute_uv=False)
        cm.append(s[n - 1] / s[0])
        s = np.linalg.svd(np.vstack([A - l * np.eye(n), Cs]), compute_uv=False)
        om.append(s[n - 1] / s[0])
    cm, om = np.array(cm), np.array(om)
    # Kalman ranks on the similarly scaled matrices (A / a keeps powers bounded).
    An = A / a
    K = np.hstack([np.linalg.matrix_power(An, k) @ (Bs / a) for k in range(n)])
    O = np.vstack([(Cs / a) @ np.linalg.matrix_power(An, k) for k in range(n)])
    return {
        "eigenvalues": lam,
        "ctrb_margin": cm,
        "obsv_margin": om,
        "uncontrollable": [complex(l) for l, c in zip(lam, cm) if c < tol],
        "unobservable": [complex(l) for l, o in zip(lam, om) if o < tol],
        "ctrb_rank": int(np.linalg.matrix_rank(K, tol=tol * np.linalg.norm(K, 2))),
        "obsv_rank": int(np.linalg.matrix_rank(O, tol=tol * np.linalg.norm(O, 2))),
    }


def _fmt(l: complex) -> str:
    return f"{l.real:.6g}" if abs(l.imag) < 1e-12 else f"{l.real:.6g}{l.imag:+.6g}j"


def check_minimal(sys, *, tol: float = 1e-9, what: str = "model") -> dict:
    """Raise :class:`~workbench.errors.ModelError` unless ``sys`` is controllable and observable.

    Parameters
    ----------
    sys : control.StateSpace
    tol : float
        See :func:`pbh_check`.
    what : str
        Name of the model in the message.

    Returns
    -------
    dict
        The :func:`pbh_check` record, when the model passes.

    Raises
    ------
    ModelError
        Naming each uncontrollable or unobservable eigenvalue (PBH test).

    Examples
    --------
    >>> import control as ct
    >>> from workbench.linearize import check_minimal
    >>> check_minimal(ct.ss([[-1, 0], [0, -2]], [[1], [0]], [[1, 1]], 0))
    Traceback (most recent call last):
    ...
    workbench.errors.ModelError: model: mode λ = -2 is uncontrollable (PBH ...)
    """
    A, B, C = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C))
    rec = pbh_check(A, B, C, tol=tol)
    msgs = []
    n = A.shape[0]
    for l, c in zip(rec["eigenvalues"], rec["ctrb_margin"]):
        if c < tol:
            msgs.append(
                f"mode λ = {_fmt(l)} is uncontrollable (PBH margin {c:.2g} < {tol:g}, rank < {n})"
            )
    for l, o in zip(rec["eigenvalues"], rec["obsv_margin"]):
        if o < tol:
            msgs.append(
                f"mode λ = {_fmt(l)} is unobservable (PBH margin {o:.2g} < {tol:g}, rank < {n})"
            )
    if msgs:
        raise ModelError(f"{what}: " + "; ".join(msgs))
    return rec
