"""Robustness margins: the normalised-coprime-factor stability margin
``b(P, K)``, the ν-gap metric, and classical / disk margins (private)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from ..errors import ModelError
from ..results import Result
from . import _lti
from ._ncf import stability_margin

__all__ = ["ncfmargin", "nugap", "margins", "Margins", "LoopMargins"]


def ncfmargin(P, K) -> float:
    r"""Normalised-coprime-factor stability margin ``b(P, K)``.

    ``b(P, K) = ‖[I; K](I + PK)⁻¹[I, P]‖∞⁻¹`` for a NEGATIVE-feedback controller
    ``K`` (Vinnicombe 2001; McFarlane & Glover 1990), and 0 when the loop is
    not internally stable.  The closed loop is formed once in state space from
    minimal realisations of ``P`` and ``K``, never by block algebra, so
    integrators shared between weights and controller leave no phantom modes.

    Parameters
    ----------
    P : LTI (ny × nu)
        Plant.
    K : LTI (nu × ny)
        Controller, negative feedback ``u = −K y``.

    Returns
    -------
    float
        ``b(P, K)`` in ``[0, 1]``.

    Examples
    --------
    MATLAB ``ncfmargin`` documentation, ``P = 4/(s − 0.001)``:

    >>> import control
    >>> s = control.tf('s')
    >>> round(ncfmargin(4 / (s - 0.001), 1), 4), round(ncfmargin(4 / (s - 0.001), 10), 4)
    (0.7069, 0.0995)
    """
    Pd = _lti.ss_data(P, "P")
    Kd = _lti.ss_data(K, "K")
    if bool(Pd[4]) != bool(Kd[4]) or (Pd[4] and abs(Pd[4] - Kd[4]) > 1e-12 * Pd[4]):
        if Kd[0].shape[0] > 0:
            raise ModelError(f"K: sample time {Kd[4]} does not match the plant's {Pd[4]}")
    ny, nu = Pd[3].shape
    if Kd[3].shape != (nu, ny):
        raise ModelError(
            f"K: expected {nu}x{ny} (nu x ny of P), got {Kd[3].shape[0]}x{Kd[3].shape[1]}"
        )
    b, _ = stability_margin(_lti.minreal(*Pd[:4]), _lti.minreal(*Kd[:4]), Pd[4])
    return float(b)


def _freq_grid(A_list, dt, n=400):
    ev = np.concatenate([np.linalg.eigvals(A) for A in A_list if A.size] or [np.zeros(0)])
    mags = np.abs(ev[np.abs(ev) > 0]) if ev.size else np.zeros(0)
    if dt:
        return np.linspace(0.0, math.pi / dt, 2000)
    lo = max(min(mags.min() if mags.size else 1.0, 1.0) / 100.0, 1e-6)
    hi = max(mags.max() if mags.size else 1.0, 1.0) * 100.0
    w = np.concatenate([[0.0], np.geomspace(lo, hi, n * max(1, int(math.log10(hi / lo))))])
    # add points at the imaginary parts of lightly damped modes
    extra = np.abs(ev.imag[np.abs(ev.imag) > 0]) if ev.size else np.zeros(0)
    return np.unique(np.concatenate([w, extra, extra * (1 - 1e-3), extra * (1 + 1e-3)]))


def _resp(data, w, dt):
    A, B, C, D = data
    return _lti.freqresp(A, B, C, D, w, dt)


#: largest condition number of A's eigenvector matrix for the modal frequency response
_MODAL_COND_MAX = 1e6


def _resp_batched(data, w):
    """Continuous frequency response (len(w), ny, nu) at s = jω, all frequencies at once.

    Modal form when A is diagonalisable with well-conditioned eigenvectors,
    ``G(jω) = (C V) diag(1/(jω − λ)) (V⁻¹ B) + D``; otherwise the Hessenberg form solved
    as one stacked ``numpy.linalg.solve`` per block of frequencies (the same algebra as
    the per-frequency loop of :func:`workbench.synthesis._lti.freqresp`).
    """
    A, B, C, D = data
    w = np.atleast_1d(np.asarray(w, dtype=float))
    n = A.shape[0]
    s = 1j * w
    if n == 0:
        return np.broadcast_to(D.astype(complex), (w.size,) + D.shape).copy()
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < _MODAL_COND_MAX:
        CV = C @ V
        VB = np.linalg.solve(V, B)
        den = 1.0 / (s[:, None] - lam[None, :])  # (nw, n)
        return np.einsum("ik,wk,kj->wij", CV, den, VB, optimize=True) + D
    H, Q = sla.hessenberg(A, calc_q=True)
    Bq = (Q.T @ B).astype(complex)
    Cq = C @ Q
    out = np.empty((w.size,) + D.shape, dtype=complex)
    eye = np.eye(n)
    block = max(1, 2**20 // (n * n))
    for a in range(0, w.size, block):
        sb = s[a : a + block]
        M = sb[:, None, None] * eye - H
        out[a : a + block] = Cq @ np.linalg.solve(M, np.broadcast_to(Bq, (sb.size,) + Bq.shape)) + D
    return out


def _evals_loop(G1, G2, wv):
    """det(G2ᴴ G1) and the chordal distance per frequency, one frequency at a time (the
    reference of the batched :func:`_evals`)."""
    g1 = _resp(G1, wv, 0.0)
    g2 = _resp(G2, wv, 0.0)
    det = np.array([np.linalg.det(g2[k].conj().T @ g1[k]) for k in range(wv.size)])
    # κ(P1, P2) = σ̄(G̃2 G1) = σ̄((I − G2 G2ᴴ) G1) for the normalised graph symbols
    kap = np.array(
        [
            np.linalg.svd(g1[k] - g2[k] @ (g2[k].conj().T @ g1[k]), compute_uv=False)[0]
            for k in range(wv.size)
        ]
    )
    return det, np.clip(kap, 0.0, 1.0)


def _evals(G1, G2, wv):
    """:func:`_evals_loop` over the whole grid at once (stacked products, det and SVD)."""
    g1 = _resp_batched(G1, wv)
    g2 = _resp_batched(G2, wv)
    X = np.conj(np.swapaxes(g2, 1, 2)) @ g1
    det = np.linalg.det(X)
    # σ̄ of the residual, not sqrt(1 − σ_min(X)²): no cancellation when κ is small
    kap = np.linalg.svd(g1 - g2 @ X, compute_uv=False)[:, 0]
    return det, np.clip(kap, 0.0, 1.0)


def _factors(P, dt):
    """Normalised right coprime factors of ``P`` (continuous-time data;
    discrete systems are mapped by the bilinear transform first)."""
    A, B, C, D = P
    if dt:
        A, B, C, D = _lti.d2c_bilinear(A, B, C, D, 2.0 / dt)
    Af, Bf, Cn, Cm, Dn, Dm = _lti.nrcf(A, B, C, D)
    return (Af, Bf, np.vstack([Cn, Cm]), np.vstack([Dn, Dm])), D.shape[0]


def nugap(P1, P2) -> float:
    r"""Vinnicombe's ν-gap metric ``δν(P1, P2)`` in ``[0, 1]``.

    ``δν = max_ω κ(P1(jω), P2(jω))``, with the chordal distance
    ``κ = σ̄((I + P2 P2ᴴ)^{-1/2} (P2 − P1) (I + P1ᴴ P1)^{-1/2})``, when the
    winding-number condition holds: ``det(G2~ G1)`` (normalised right coprime
    graph symbols ``Gi = [Ni; Mi]``) does not vanish on the imaginary axis and
    has winding number 0; otherwise ``δν = 1`` (Vinnicombe 1993, 2001; Zhou,
    Doyle & Glover 1996, §17).  The chordal distance is evaluated as
    ``σ̄(G̃2 G1)`` on a dense grid refined around its peak; discrete systems
    are handled on the unit circle through the bilinear transform.

    Parameters
    ----------
    P1, P2 : LTI
        The two plants, of the same input/output shape.

    Returns
    -------
    float
        δν(P1, P2) in [0, 1]; 1 when the winding-number condition fails.

    Examples
    --------
    >>> import control
    >>> s = control.tf('s')
    >>> round(nugap(1 / (s + 1), 1 / (s + 1)), 6)
    0.0
    >>> nugap(1 / (s + 1), 1 / (s - 1)) > 0.99
    True
    """
    return _nugap(P1, P2, _evals)


def _nugap(P1, P2, evaluate):
    """ν-gap with the per-grid evaluation ``evaluate(G1, G2, w) -> (det, κ)``."""
    d1 = _lti.ss_data(P1, "P1")
    d2 = _lti.ss_data(P2, "P2")
    if d1[3].shape != d2[3].shape:
        raise ModelError(f"P2: expected the shape of P1 {d1[3].shape}, got {d2[3].shape}")
    dt = d1[4]
    G1, ny = _factors(d1[:4], dt)
    G2, _ = _factors(d2[:4], d2[4])
    # in continuous (bilinear) frequency; grid the whole axis via ω ≥ 0 (real systems)
    w = _freq_grid([G1[0], G2[0]], 0.0)
    w = np.concatenate([w, [1e8]])

    def evals(wv):
        return evaluate(G1, G2, wv)

    det, kap = evals(w)
    if np.min(np.abs(det)) < 1e-10:
        return 1.0
    ph = np.unwrap(np.angle(det))
    # refine where the phase moves fast
    for _ in range(3):
        jumps = np.nonzero(np.abs(np.diff(ph)) > 0.5)[0]
        if jumps.size == 0:
            break
        extra = np.concatenate([np.linspace(w[j], w[j + 1], 50)[1:-1] for j in jumps])
        w = np.sort(np.concatenate([w, extra]))
        det, kap = evals(w)
        if np.min(np.abs(det)) < 1e-10:
            return 1.0
        ph = np.unwrap(np.angle(det))
    # det at ∞ is det(D-terms): the total change over ω in (−∞, ∞) is twice that over [0, ∞)
    wno = 2.0 * (ph[-1] - ph[0]) / (2 * math.pi)
    if abs(wno) > 0.5:
        return 1.0
    # refine around the peak: the two grid intervals beside it, then the interval beside the
    # refined maximum again (the maximum of a smooth κ is then located to ~1e-8 relative in ω)
    k = int(np.argmax(kap))
    best = float(kap.max())
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    for _ in range(2):
        wf = np.linspace(lo, hi, 201)
        _, kf = evals(wf)
        j = int(np.argmax(kf))
        best = max(best, float(kf.max()))
        lo, hi = wf[max(j - 1, 0)], wf[min(j + 1, wf.size - 1)]
    return float(min(1.0, best))


@dataclass(frozen=True)
class LoopMargins(Result):
    """Margins of one loop (the others closed).

    Attributes
    ----------
    channel : int
        Loop index.
    gain_margin : float
        Classical gain margin (factor, ``inf`` when no phase crossover).
    phase_margin : float
        Classical phase margin, degrees (``inf`` when no gain crossover).
    gm_frequency, pm_frequency : float
        Phase and gain crossover frequencies, rad/s.
    disk_margin : float
        Symmetric disk margin ``α = 2/‖S − T‖∞`` (Blight et al. 1994; Seiler,
        Packard & Gahinet 2020), 0 when the loop is unstable.
    disk_gain_margin : tuple (low, high)
        Gain interval guaranteed by the disk, ``((2 − α)/(2 + α), (2 + α)/(2 − α))``.
    disk_phase_margin : float
        Phase guaranteed by the disk, degrees, ``2 arctan(α/2)``.

    Examples
    --------
    An integrator loop: infinite gain margin, 90° of phase at 1 rad/s, disk margin 2.

    >>> import control
    >>> from workbench import synthesis
    >>> lm = synthesis.margins(control.tf(1, [1, 0])).loops[0]
    >>> lm.gain_margin, round(lm.phase_margin, 3), round(lm.pm_frequency, 3), round(lm.disk_margin, 6)
    (inf, 90.0, 1.0, 2.0)
    """

    channel: int
    gain_margin: float
    phase_margin: float
    gm_frequency: float
    pm_frequency: float
    disk_margin: float
    disk_gain_margin: tuple
    disk_phase_margin: float


@dataclass(frozen=True)
class Margins(Result):
    """Result of :func:`margins`.

    Attributes
    ----------
    loops : tuple of LoopMargins
        Loop-at-a-time margins, one per channel.
    disk_margin_multiloop : float
        ``2/‖S − T‖∞`` of the MIMO loop: a lower bound on the disk margin for
        simultaneous, independent perturbations in all channels.
    stable : bool
        Whether the closed loop ``(I + L)⁻¹`` is stable.
    closed_loop_poles : ndarray

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> m = synthesis.margins(control.tf(1, [1, 0]))
    >>> len(m.loops), m.stable
    (1, True)
    """

    loops: tuple
    disk_margin_multiloop: float
    stable: bool
    closed_loop_poles: np.ndarray = field(repr=False)

    @property
    def gain_margin(self) -> float:
        """Smallest loop-at-a-time classical gain margin."""
        return min(m.gain_margin for m in self.loops)

    @property
    def phase_margin(self) -> float:
        """Smallest loop-at-a-time classical phase margin, degrees."""
        return min(m.phase_margin for m in self.loops)

    @property
    def disk_margin(self) -> float:
        """Smallest loop-at-a-time disk margin."""
        return min(m.disk_margin for m in self.loops)


def _close_others(A, B, C, D, i):
    """SISO loop seen at channel ``i`` with all other channels closed in negative feedback."""
    n = D.shape[0]
    o = [k for k in range(n) if k != i]
    if not o:
        return A, B, C, D
    Bi, Bo = B[:, [i]], B[:, o]
    Ci, Co = C[[i], :], C[o, :]
    Dii, Dio, Doi, Doo = D[i, i], D[[i]][:, o], D[o][:, [i]], D[np.ix_(o, o)]
    Mi = np.linalg.inv(np.eye(len(o)) + Doo)
    # u_o = −(I + Doo)⁻¹ (Co x + Doi u_i)
    Ux, Uu = -Mi @ Co, -Mi @ Doi
    Al = A + Bo @ Ux
    Bl = Bi + Bo @ Uu
    Cl = Ci + Dio @ Ux
    Dl = np.array([[Dii]]) + Dio @ Uu
    return Al, Bl, Cl, Dl


def _s_minus_t(A, B, C, D):
    """Data of ``S − T = (I − L)(I + L)⁻¹`` for a square loop ``L``; and ``A_cl``."""
    n = D.shape[0]
    M = np.linalg.inv(np.eye(n) + D)
    Acl = A - B @ M @ C
    # (I + L)⁻¹ = (Acl, B M, −M C, M); S − T = 2S − I
    return Acl, B @ M, -2 * M @ C, 2 * M - np.eye(n)


def margins(L) -> Margins:
    r"""Classical (gain, phase) and disk margins of a loop ``L`` (negative feedback).

    For a MIMO loop the margins are loop-at-a-time: each channel in turn is
    broken with all others closed.  The disk margin per loop is the symmetric
    disk margin ``α = 2/‖S − T‖∞``; the multiloop value is the same formula on
    the MIMO ``S − T`` (a lower bound for simultaneous perturbations).

    Parameters
    ----------
    L : LTI (n × n)
        Loop transfer function, e.g. ``G K`` (output) or ``K G`` (input).

    Returns
    -------
    Margins
        Per channel the gain margin (absolute), phase margin (deg), their frequencies
        (rad/s) and disk margins; the multiloop disk margin, whether the closed loop is
        stable, and its poles.

    Examples
    --------
    ``L = 1/s`` has an infinite gain margin, 90° of phase margin and a disk
    margin of 2 (``S − T = (s − 1)/(s + 1)`` has unit peak):

    >>> import control
    >>> m = margins(control.tf(1, [1, 0]))
    >>> round(m.phase_margin, 3), round(m.disk_margin, 6)
    (90.0, 2.0)
    """
    A, B, C, D, dt = _lti.ss_data(L, "L")
    n = D.shape[0]
    if D.shape[1] != n:
        raise ModelError(f"L: expected a square loop, got {D.shape[0]}x{D.shape[1]}")
    Acl, Bst, Cst, Dst = _s_minus_t(A, B, C, D)
    poles = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0, complex)
    stable = _lti.is_stable(Acl, dt)
    g, _ = _lti.hinfnorm(Acl, Bst, Cst, Dst, dt)
    dm_all = 0.0 if not math.isfinite(g) else 2.0 / g
    loops = []
    for i in range(n):
        Al, Bl, Cl, Dl = _close_others(A, B, C, D, i)
        li = _lti.make_ss(Al, Bl, Cl, Dl, dt)
        import warnings

        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pm, _, wpc, wgc, _ = control.stability_margins(li)
        a2 = _s_minus_t(Al, Bl, Cl, Dl)
        gi, _ = _lti.hinfnorm(*a2, dt)
        alpha = 0.0 if not math.isfinite(gi) else 2.0 / gi
        if alpha < 2:
            dgm = ((2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha))
        else:
            dgm = (0.0, math.inf)
        loops.append(
            LoopMargins(
                channel=i,
                gain_margin=float(gm),
                phase_margin=float(pm),
                gm_frequency=float(wpc),
                pm_frequency=float(wgc),
                disk_margin=float(alpha),
                disk_gain_margin=dgm,
                disk_phase_margin=float(math.degrees(2 * math.atan(alpha / 2))),
            )
        )
    return Margins(
        loops=tuple(loops),
        disk_margin_multiloop=float(dm_all),
        stable=bool(stable),
        closed_loop_poles=poles,
    )
