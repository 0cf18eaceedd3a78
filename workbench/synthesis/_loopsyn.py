"""Target loop shapes and automatic loop-shaping design (private)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize as so

from ..errors import ModelError, SynthesisError
from ..results import Result
from . import _lti
from ._margins import Margins, margins
from ._ncf import NcfsynResult, ncfsyn

__all__ = ["target_loop", "loopsyn", "LoopsynResult", "FitRow"]


def target_loop(
    dc_gain_db: float = 60.0,
    crossover: float = 100.0,
    slope: float = -20.0,
    rolloff: float | None = None,
    rolloff_corner: float | None = None,
) -> control.TransferFunction:
    r"""A SISO target loop shape from its features.

    ``gd(s) = g0 / (s/ωb + 1)^k · 1/(s/ωr + 1)^m`` with ``g0 = 10^(dc_gain_db/20)``,
    ``k = −slope/20`` poles at ``ωb`` giving the slope at crossover, and ``m``
    extra poles at ``ωr`` (``rolloff_corner``, default ``10·crossover``) giving
    the high-frequency roll-off ``rolloff`` (dB/decade, ``≤ slope``).  ``ωb`` is
    solved so that ``|gd(j·crossover)| = 1`` exactly.

    Parameters
    ----------
    dc_gain_db : float
        Low-frequency gain, dB (> 0).
    crossover : float
        Gain-crossover frequency, rad/s.
    slope : float
        Slope at crossover, dB/decade: −20 or −40.
    rolloff : float, optional
        High-frequency slope, dB/decade (a multiple of 20, ``≤ slope``);
        default: equal to ``slope``.
    rolloff_corner : float, optional
        Corner of the extra roll-off, rad/s (default ``10·crossover``).

    Returns
    -------
    control.TransferFunction
        The SISO target ``gd(s)``, continuous time, with ``|gd(j·crossover)| = 1``.

    Examples
    --------
    The Crazyflie study's target (60 dB, 100 rad/s, −20 dB/dec) is ``1000/(10 s + 1)``:

    >>> gd = target_loop(60, 100, -20)
    >>> num, den = gd.num[0][0], gd.den[0][0]
    >>> round(float(num[0] / den[-1]), 6), round(float(den[0] / den[-1]), 4)
    (1000.0, 10.0)
    """
    if not dc_gain_db > 0:
        raise ModelError(f"target_loop: dc_gain_db must be > 0 dB, got {dc_gain_db}")
    if not crossover > 0:
        raise ModelError(f"target_loop: crossover must be > 0 rad/s, got {crossover}")
    k = -slope / 20.0
    if k not in (1.0, 2.0):
        raise ModelError(f"target_loop: slope must be -20 or -40 dB/decade, got {slope}")
    k = int(k)
    rolloff = slope if rolloff is None else rolloff
    m = -rolloff / 20.0 - k
    if m < 0 or abs(m - round(m)) > 1e-12:
        raise ModelError(
            f"target_loop: rolloff must be a multiple of -20 dB/decade not above slope {slope}, got {rolloff}"
        )
    m = int(round(m))
    wr = 10.0 * crossover if rolloff_corner is None else float(rolloff_corner)
    g0 = 10 ** (dc_gain_db / 20.0)

    def mag(wb):
        return g0 / (1 + (crossover / wb) ** 2) ** (k / 2) / (1 + (crossover / wr) ** 2) ** (m / 2)

    wb0 = crossover / math.sqrt(g0 ** (2.0 / k) - 1.0)
    if m:
        wb = so.brentq(
            lambda lw: math.log(mag(math.exp(lw))), math.log(wb0) - 10, math.log(crossover)
        )
        wb = math.exp(wb)
    else:
        wb = wb0
    den = np.array([1.0])
    for _ in range(k):
        den = np.polymul(den, [1.0 / wb, 1.0])
    for _ in range(m):
        den = np.polymul(den, [1.0 / wr, 1.0])
    return control.tf([g0], den)


@dataclass(frozen=True)
class FitRow(Result):
    """How far a loop sits from the target in one frequency band.

    Attributes
    ----------
    band : str
        ``"low"`` (≤ ωc/10), ``"below"`` (ωc/10 … ωc), ``"above"`` (ωc … 10ωc),
        ``"high"`` (≥ 10ωc).
    w_lo, w_hi : float
        Band edges, rad/s.
    shortfall_db : float
        Below crossover: ``max(|gd| − σ_min(L))`` in dB (≤ 0 means met).
        Above crossover: 0.
    excess_db : float
        Above crossover: ``max(σ_max(L) − |gd|)`` in dB (≤ 0 means met).
        Below crossover: 0.
    mean_dev_db : float
        Mean of ``|20 log10(σ_geo(L)/|gd|)|`` over the band (σ_geo: geometric
        mean of the singular values).

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> r = synthesis.loopsyn(G, synthesis.target_loop(40, 10, -20))
    >>> [row.band for row in r.fit_shaped]
    ['low', 'below', 'above', 'high']
    """

    band: str
    w_lo: float
    w_hi: float
    shortfall_db: float
    excess_db: float
    mean_dev_db: float


@dataclass(frozen=True)
class LoopsynResult(Result):
    """Result of :func:`loopsyn`.

    Attributes
    ----------
    K : StateSpace (nu × ny)
        Controller, negative feedback ``u = K (r − y)``: ``K = W Ks``.
    W : StateSpace (nu × ny)
        The stable, minimum-phase pre-compensator (``W1`` of the NCF design).
    Gd : TransferFunction
        The target loop.
    gamma, gamma_min : float
    b : float
        ``b(G, K)`` of the final loop.
    design : NcfsynResult
        The underlying :func:`ncfsyn` result (``Gs = G W``, ``Ks`` …).
    fit_shaped : tuple of FitRow
        Distance of the shaped loop ``G W`` from the target, by band.
    fit_achieved : tuple of FitRow
        Distance of the achieved loop ``G K`` from the target, by band.
    margins_output, margins_input : Margins
        Loop-at-a-time and disk margins at the plant output (``G K``) and input
        (``K G``).
    crossover : float
        Target crossover, rad/s.
    order : int
        Number of states of ``K``.

    Examples
    --------
    >>> import control
    >>> from workbench import synthesis
    >>> s = control.tf("s")
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> r = synthesis.loopsyn(G, synthesis.target_loop(40, 10, -20))
    >>> bool(r.gamma < 2), r.K.nstates == r.order
    (True, True)
    """

    K: control.StateSpace
    W: control.StateSpace
    Gd: control.TransferFunction
    gamma: float
    gamma_min: float
    b: float
    design: NcfsynResult = field(repr=False)
    fit_shaped: tuple = field(repr=False)
    fit_achieved: tuple = field(repr=False)
    margins_output: Margins = field(repr=False)
    margins_input: Margins = field(repr=False)
    crossover: float = 0.0
    order: int = 0


def _crossover(gd, dt):
    """Gain-crossover frequency of the SISO target, rad/s."""
    A, B, C, D, _ = _lti.ss_data(gd)

    def f(lw):
        return abs(_lti.freqresp(A, B, C, D, [math.exp(lw)], dt)[0, 0, 0]) - 1.0

    lo, hi = math.log(1e-8), math.log(math.pi / dt if dt else 1e8)
    if f(lo) <= 0:
        raise ModelError("Gd: the target loop has no gain crossover (|Gd| < 1 at low frequency)")
    if f(hi) >= 0:
        raise ModelError("Gd: the target loop does not fall below 1 at high frequency")
    return math.exp(so.brentq(f, lo, hi))


def _align(G0: np.ndarray) -> np.ndarray:
    """Real ``Ka`` (nu × ny) with ``G0 Ka ≈ diag(e^{jθ})`` (alternating least squares;
    the 'align' idea of Kouvaritakis, used in Skogestad & Postlethwaite §9.4.2)."""
    ny, nu = G0.shape
    Gs = np.vstack([G0.real, G0.imag])
    best, bestK = math.inf, None
    for th0 in np.linspace(0, -math.pi, 9):
        th = np.full(ny, th0)
        for _ in range(50):
            Phi = np.diag(np.exp(1j * th))
            K = np.linalg.lstsq(Gs, np.vstack([Phi.real, Phi.imag]), rcond=None)[0]
            th = np.angle(np.diag(G0 @ K))
        res = np.linalg.norm(G0 @ K - np.diag(np.exp(1j * th)))
        if res < best:
            best, bestK = res, K
    return bestK


def _smooth_log(y, half_width):
    """Running median over ±half_width samples (removes narrow resonance spikes); the
    windows are cut at the ends. The full windows' medians come in one call: the same
    values as one window at a time (a window of odd length has its middle element)."""
    y = np.asarray(y)
    out = np.empty_like(y)
    h, n = int(half_width), y.size
    if h >= 0 and n >= 2 * h + 1:
        windows = np.lib.stride_tricks.sliding_window_view(y, 2 * h + 1)
        out[h : n - h] = np.median(windows, axis=1)
        ends = [*range(h), *range(n - h, n)]
    else:
        ends = range(n)
    for i in ends:
        out[i] = np.median(y[max(0, i - h) : i + h + 1])
    return out


def _fit_minphase(w, target_db, weight, max_order):
    """Stable, minimum-phase, proper scalar ``k ∏(s+z)/∏(s+p)`` (real z, p > 0)
    whose magnitude matches ``target_db`` in weighted least squares (log scale)."""
    lw = np.log10(w)
    lo, hi = lw[0] - 0.5, lw[-1] + 0.5
    w2 = w[:, None] ** 2
    best = None
    for npl in range(0, max_order + 1):
        for nz in range(0, npl + 1):
            sign = np.concatenate([np.ones(nz), -np.ones(npl)])

            def fun(x, sign=sign):
                q = w2 / (10 ** x[1:])[None, :] ** 2  # (w/c)²
                m = 20 * x[0] + (10 * np.log10(1 + q)) @ sign
                return (m - target_db) * weight

            def jac(x, sign=sign):
                q = w2 / (10 ** x[1:])[None, :] ** 2
                J = np.empty((w.size, x.size))
                J[:, 0] = 20.0
                J[:, 1:] = -20.0 * q / (1 + q) * sign[None, :]
                return J * weight[:, None]

            pts = np.linspace(lo, hi, npl + nz + 2)[1:-1]
            x0 = np.concatenate([[np.median(target_db[:5]) / 20], pts[1::2][:nz], pts[0::2][:npl]])
            if x0.size != 1 + nz + npl:
                x0 = np.concatenate(
                    [
                        [target_db[0] / 20],
                        np.linspace(lo, hi, nz + 2)[1:-1],
                        np.linspace(lo, hi, npl + 2)[1:-1],
                    ]
                )
            lb = np.concatenate([[-np.inf], np.full(nz + npl, lo)])
            ub = np.concatenate([[np.inf], np.full(nz + npl, hi)])
            x0 = np.clip(x0, lb + 1e-9, ub - 1e-9)
            r = so.least_squares(fun, x0, jac=jac, bounds=(lb, ub), max_nfev=400)
            rms = math.sqrt(np.mean(r.fun**2))
            # prefer lower orders unless the fit improves by more than 0.25 dB or 10 % rms
            if best is None or rms < min(best[0] - 0.25, 0.9 * best[0]):
                best = (rms, r.x, nz, npl)
    _, x, nz, npl = best
    z, p = 10 ** x[1 : 1 + nz], 10 ** x[1 + nz :]
    # DC gain 10^(x0): k ∏(s+z)/∏(s+p) with k = 10^x0 ∏p/∏z
    k = 10 ** x[0] * np.prod(p) / np.prod(z)
    num = k * np.poly(-z) if nz else np.array([k])
    den = np.poly(-p) if npl else np.array([1.0])
    return control.tf(num, den)


def _svals(resp):
    return np.array([np.linalg.svd(M, compute_uv=False) for M in resp])


def _fit_table(L, gd_resp, w, wc, dt):
    A, B, C, D = L
    sv = _svals(_lti.freqresp(A, B, C, D, w, dt))
    gsv = _svals(gd_resp)
    gmin, gmax = gsv[:, -1], gsv[:, 0]
    rows = []
    bands = [
        ("low", w[0], wc / 10),
        ("below", wc / 10, wc),
        ("above", wc, wc * 10),
        ("high", wc * 10, w[-1]),
    ]
    for name, a, b in bands:
        sel = (w >= a) & (w <= b)
        if not sel.any():
            continue
        geo = np.exp(np.mean(np.log(np.maximum(sv[sel], 1e-300)), axis=1))
        dev = np.mean(np.abs(20 * np.log10(geo / np.sqrt(gmin[sel] * gmax[sel]))))
        if b <= wc:
            short = float(np.max(20 * np.log10(gmin[sel] / np.maximum(sv[sel, -1], 1e-300))))
            exc = 0.0
        else:
            short = 0.0
            exc = float(np.max(20 * np.log10(sv[sel, 0] / gmax[sel])))
        rows.append(
            FitRow(
                band=name,
                w_lo=float(a),
                w_hi=float(b),
                shortfall_db=short,
                excess_db=exc,
                mean_dev_db=float(dev),
            )
        )
    return tuple(rows)


def loopsyn(
    G,
    Gd,
    *,
    W=None,
    factor: float = 1.1,
    tol: float | None = None,
    fit_order: int = 3,
    band_decades: tuple = (3.0, 2.0),
) -> LoopsynResult:
    r"""H∞ loop-shaping design to a target loop ``Gd`` (square plants, or ``ny ≤ nu``).

    Method (this workbench's own construction, after the shaping procedure of
    Skogestad & Postlethwaite §9.4.2 and McFarlane & Glover 1992):

    1. **Align.** A real constant ``Ka`` (``nu × ny``) makes ``G(jωc) Ka``
       as close as possible to a diagonal matrix of unit-modulus entries at the
       target crossover ``ωc`` (alternating least squares over ``Ka`` and the
       phases), so the aligned plant is decoupled and unit-gain at crossover.
    2. **Shape per channel.** For each aligned channel ``i`` the magnitude the
       weight must supply is ``r_i(ω) = |gd_i(jω)| / ‖G(jω) Ka e_i‖`` on a
       logarithmic grid from ``ωc/10^a`` to ``ωc·10^b`` (``band_decades``),
       median-smoothed over ±0.1 decade so that narrow resonances do not
       distort it.  A stable, minimum-phase, proper scalar filter
       ``w_i(s) = k ∏(s + z)/∏(s + p)`` (real ``z, p > 0``, at most
       ``fit_order`` poles) is fitted to ``r_i`` in log-magnitude least
       squares, weighted toward the crossover decade.
    3. ``W = Ka · diag(w_i)`` is stable and minimum phase; ``Gs = G W`` is
       robustified by :func:`ncfsyn` (``K = W Ks``, negative feedback).
    4. The result reports, per band, how far ``σ(G W)`` and ``σ(G K)`` sit
       from ``|Gd|`` (shortfall of σ_min below crossover, excess of σ_max above
       it), ``γ``, ``b(G, K)`` and loop-at-a-time / disk margins.

    Parameters
    ----------
    G : LTI (ny × nu), ny ≤ nu
        Plant (continuous time).
    Gd : LTI, SISO or ny × ny diagonal
        Target loop (e.g. from :func:`target_loop`).
    W : LTI (nu × ny), optional
        Use this pre-compensator instead of steps 1–3.
    factor, tol : float
        Passed to :func:`ncfsyn` (γ = factor·γ_min or (1 + tol)·γ_min).
    fit_order : int
        Largest number of poles of each ``w_i``.
    band_decades : (float, float)
        Fit band: decades below and above the crossover.

    Returns
    -------
    LoopsynResult

    Raises
    ------
    ModelError
        ``ny > nu``, a discrete plant, or a target without crossover.
    SynthesisError
        From :func:`ncfsyn`.

    Examples
    --------
    >>> import control
    >>> s = control.tf('s')
    >>> G = 200 / ((10*s + 1) * (0.05*s + 1)**2)
    >>> r = loopsyn(G, target_loop(40, 10, -20))
    >>> bool(r.gamma < 2 and r.design.b_achieved > 0.5 and r.margins_output.phase_margin > 60)
    True
    """
    A0, B0, C0, D0, dt = _lti.ss_data(G, "G")
    if dt:
        raise ModelError(
            "G: loopsyn needs a continuous-time plant (discretise the controller afterwards)"
        )
    ny, nu = D0.shape
    if ny > nu:
        raise ModelError(f"G: loopsyn needs ny <= nu, got ny={ny}, nu={nu}")
    gA, gB, gC, gD, gdt = _lti.ss_data(Gd, "Gd")
    if gdt:
        raise ModelError("Gd: the target loop must be continuous time")
    if gD.shape == (1, 1):
        gd_list = [Gd] * ny
        gd_full = _lti.ss_data(
            control.append(*([control.ss(Gd)] * ny)) if ny > 1 else control.ss(Gd)
        )[:4]
    elif gD.shape == (ny, ny):
        Gds = _lti.as_ss(Gd, "Gd")
        gd_list = [Gds[i, i] for i in range(ny)]
        gd_full = (gA, gB, gC, gD)
    else:
        raise ModelError(f"Gd: expected SISO or {ny}x{ny}, got {gD.shape[0]}x{gD.shape[1]}")
    wc = min(_crossover(g, 0.0) for g in gd_list)
    w = np.geomspace(wc / 10 ** band_decades[0], wc * 10 ** band_decades[1], 400)

    if W is None:
        G0 = _lti.freqresp(A0, B0, C0, D0, [wc])[0]
        Ka = _align(G0)
        Gal = _lti.freqresp(A0, B0, C0 @ np.eye(A0.shape[0]), D0, w) @ Ka
        weight = np.where((w > wc / 10) & (w < wc * 10), 1.0, 0.5)
        ws = []
        half = int(round(0.1 * 400 / sum(band_decades)))
        for i in range(ny):
            gi = _lti.ss_data(gd_list[i])
            gdm = np.abs(_lti.freqresp(*gi[:4], w)[:, 0, 0])
            cn = np.linalg.norm(Gal[:, :, i], axis=1)
            tgt = _smooth_log(20 * np.log10(gdm / np.maximum(cn, 1e-300)), half)
            ws.append(_fit_minphase(w, tgt, weight, fit_order))
        Wdiag = control.append(*[control.ss(x) for x in ws]) if ny > 1 else control.ss(ws[0])
        Wd = _lti.ss_data(Wdiag)
        Wss = _lti.make_ss(Wd[0], Wd[1], Ka @ Wd[2], Ka @ Wd[3])
    else:
        Wss = _lti.as_ss(W, "W")
        if Wss.ninputs != ny or Wss.noutputs != nu:
            raise ModelError(f"W: expected {nu}x{ny}, got {Wss.noutputs}x{Wss.ninputs}")
    Wd = _lti.ss_data(Wss, "W")
    if Wd[0].size and np.max(np.linalg.eigvals(Wd[0]).real) > _lti.stability_tol(Wd[0]):
        raise ModelError("W: the pre-compensator has poles in the open right half-plane")

    # ncfsyn on the square shaped plant G W (W1 = W given as a non-square "weight")
    Gs = _lti.series(Wd[:4], (A0, B0, C0, D0))
    design = ncfsyn(_lti.make_ss(*Gs), 1.0, 1.0, factor=factor, tol=tol)
    Ks = _lti.ss_data(design.Ks)[:4]
    K = _lti.series(Ks, Wd[:4])
    from ._ncf import stability_margin

    b, _ = stability_margin((A0, B0, C0, D0), K, 0.0)
    if b <= 0:
        raise SynthesisError("loopsyn: K = W Ks does not stabilise G")
    wt = np.geomspace(wc / 1e3, wc * 1e3, 600)
    gd_resp = _lti.freqresp(*gd_full, wt)
    fit_s = _fit_table(Gs, gd_resp, wt, wc, 0.0)
    L_out = _lti.series(K, (A0, B0, C0, D0))
    L_in = _lti.series((A0, B0, C0, D0), K)
    fit_a = _fit_table(L_out, gd_resp, wt, wc, 0.0)
    m_out = margins(_lti.make_ss(*L_out))
    m_in = margins(_lti.make_ss(*L_in))
    Kss = _lti.make_ss(*K)
    return LoopsynResult(
        K=Kss,
        W=Wss,
        Gd=control.tf(Gd) if not isinstance(Gd, control.TransferFunction) else Gd,
        gamma=design.gamma,
        gamma_min=design.gamma_min,
        b=float(b),
        design=design,
        fit_shaped=fit_s,
        fit_achieved=fit_a,
        margins_output=m_out,
        margins_input=m_in,
        crossover=float(wc),
        order=int(Kss.nstates),
    )
