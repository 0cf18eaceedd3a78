"""Razinkova's adaptive (integral) terms for wind (Crazyflie study, eqs. (11)–(14)) and a
principled choice of the gain γ (docs/studies/crazyflie_wind_and_rotor_failure.md, Razinkova
adaptive terms and the choice of γ).

Ȧ_x = γ (x_des − x), Ȧ_y = γ (y_des − y), A(0) = 0.  Two injection paths:

* ``"torque"`` (the paper's form): τ_θ' = τ_θ + A_x, τ_φ' = τ_φ − A_y (γ in N m per m s);
* ``"acceleration"``: r̈₁ᵈᵉˢ += A_x, r̈₂ᵈᵉˢ += A_y (γ in 1/s³, dimensionally sane).

Gain analysis.  Per horizontal axis the linearised PD + adaptive loop about hover is

.. math::

    \\ddot x = g\\theta + F/m,\\quad
    \\ddot\\theta = -k_{p\\theta}(\\theta - \\theta_{des}) - k_{d\\theta}\\dot\\theta + A/I
    \\ (\\text{torque}),\\quad
    \\theta_{des} = (-k_d\\dot x - k_p x\\ [+A])/g,\\quad \\dot A = -\\gamma x,

a fifth-order system whose characteristic polynomial is affine in γ.  With an ideal inner
loop it reduces to s³ + k_d s² + k_p s + γ' with γ' = γ (acceleration) or
γ' = γ g/(I k_pθ) (torque), Routh–Hurwitz region 0 < γ' < k_p k_d.  The exact region of
the fifth-order loop is found from the imaginary-axis crossings; γ is chosen to maximise
the decay rate −max Re λ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.errors import ModelError, SynthesisError
from workbench.results import Result

__all__ = [
    "RazinkovaTerms",
    "AxisLoop",
    "GammaAnalysis",
    "razinkova_axis_matrix",
    "gamma_stability_region",
    "analyse_gamma",
    "PAPER_GAMMAS",
]

INJECTIONS = ("torque", "acceleration")

# the Crazyflie study's Tables I and II (γ of the adaptive cases)
PAPER_GAMMAS = {
    "table1_case2": 0.004,
    "table1_case3": 0.005,
    "table1_case4": 0.004,
    "table2_case2": 0.0157,
    "table2_case3": 0.018,
    "table2_case4": 0.5,
}


def _check_injection(injection):
    if injection not in INJECTIONS:
        raise ModelError(f"adaptive injection = {injection!r}; expected one of {INJECTIONS}")


@dataclass
class RazinkovaTerms:
    """Batched integral adaptive terms A = [A_x, A_y] (eqs. (13)–(14)).

    Parameters
    ----------
    gamma : float or (2,) array
        Adaptation gain γ ≥ 0 per axis (units depend on ``injection``).
    injection : {"torque", "acceleration"}

    Notes
    -----
    State ``A`` (N, 2) lives inside, zero after ``reset(n)``.

    Examples
    --------
    Ȧ = γ (r_T − r): one step of 10 ms at γ = 2 with 0.1 m of error in x.

    >>> import numpy as np
    >>> from workbench.adaptive import RazinkovaTerms
    >>> terms = RazinkovaTerms(2.0)
    >>> terms.reset(1)
    >>> _ = terms.step(0.01, np.array([[0.1, 0.0]]))
    >>> np.round(terms.A, 6).tolist()
    [[0.002, 0.0]]
    """

    gamma: float | np.ndarray
    injection: str = "acceleration"
    A: np.ndarray = field(init=False, repr=False, default=None)

    def __post_init__(self):
        _check_injection(self.injection)
        g = np.broadcast_to(np.asarray(self.gamma, dtype=float), (2,)).copy()
        if np.any(~np.isfinite(g)) or np.any(g < 0):
            raise ModelError(
                f"RazinkovaTerms: gamma = {np.asarray(self.gamma).tolist()!r}; expected values >= 0"
            )
        self.gamma = g
        self.reset(1)

    def reset(self, n: int) -> None:
        self.A = np.zeros((n, 2))

    def step(self, dt: float, pos_err) -> np.ndarray:
        """Advance Ȧ = γ (r_des − r)_{x,y} by dt (forward Euler) and return the new A (N, 2).

        Parameters
        ----------
        dt : float
            s.
        pos_err : (N, 2) or (N, 3) array
            r_des − r in the world frame, m (only x and y are used).
        """
        pe = np.atleast_2d(np.asarray(pos_err, dtype=float))[:, :2]
        self.A = self.A + dt * self.gamma * pe
        return self.A

    def torque_terms(self) -> np.ndarray:
        """Body-torque increments (N, 3): [−A_y, A_x, 0] (roll, pitch, yaw), N m (eqs. (11)–(12))."""
        z = np.zeros(self.A.shape[0])
        return np.stack([-self.A[:, 1], self.A[:, 0], z], axis=1)

    def accel_terms(self) -> np.ndarray:
        """Desired-acceleration increments (N, 3): [A_x, A_y, 0], m/s²."""
        return np.concatenate([self.A, np.zeros((self.A.shape[0], 1))], axis=1)


@dataclass(frozen=True)
class AxisLoop:
    """Linearised horizontal-axis PD loop about hover.

    Attributes
    ----------
    kp, kd : float
        Outer position gains, 1/s² and 1/s.
    kp_att, kd_att : float or None
        Inner attitude gains (1/s², 1/s) of τ = I(−k_p,att(θ − θ_des) − k_d,att q).
        ``None`` means an ideal inner loop (θ = θ_des), giving the third-order loop.
    inertia : float
        Moment of inertia about the tilt axis, kg m² (needed for torque injection).
    g : float
        m/s².
    drag : float
        Translational drag over mass, 1/s (ẍ += −drag ẋ; vehicle ``drag``/``mass``).
    rate_damping : float
        Rotational drag over inertia, 1/s (θ̈ += −rate_damping θ̇; vehicle ``k_r``/I).

    Examples
    --------
    With the Crazyflie's attitude gains the region shrinks from (0, k_p k_d) = (0, 12).

    >>> from workbench.adaptive import AxisLoop, gamma_stability_region
    >>> [(lo, round(hi, 2)) for lo, hi in gamma_stability_region(AxisLoop(4.0, 3.0, 625.0, 35.0))]
    [(0.0, 11.17)]
    """

    kp: float
    kd: float
    kp_att: float | None = None
    kd_att: float | None = None
    inertia: float = 1.43e-5
    g: float = 9.81
    drag: float = 0.0
    rate_damping: float = 0.0

    def __post_init__(self):
        for name in ("kp", "kd", "inertia", "g"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ModelError(f"AxisLoop: {name} = {v!r}; expected a value > 0")
        if (self.kp_att is None) != (self.kd_att is None):
            raise ModelError("AxisLoop: give both kp_att and kd_att, or neither (ideal inner loop)")
        if self.kp_att is not None and not (self.kp_att > 0 and self.kd_att > 0):
            raise ModelError(
                f"AxisLoop: kp_att = {self.kp_att!r}, kd_att = {self.kd_att!r}; expected values > 0"
            )

    def gamma_scale(self, injection: str) -> float:
        """γ' / γ of the reduced third-order loop: 1 (acceleration) or g/(I k_p,att) (torque)."""
        _check_injection(injection)
        if injection == "acceleration":
            return 1.0
        if self.kp_att is None:
            raise ModelError(
                "AxisLoop: torque injection needs the inner attitude gains kp_att, kd_att"
            )
        return self.g / (self.inertia * self.kp_att)


def razinkova_axis_matrix(
    loop: AxisLoop, gamma: float, injection: str = "acceleration"
) -> np.ndarray:
    """State matrix of the linearised PD + adaptive loop of one axis.

    States [x, ẋ, A] (ideal inner loop) or [x, ẋ, θ, θ̇, A]; x is the position error
    r − r_des (regulation), F enters as ẍ += F/m.

    Parameters
    ----------
    loop : AxisLoop
        The axis's PD gains and plant (ideal inner loop when ``kp_att`` is None).
    gamma : float
        Adaptation gain γ ≥ 0 (1/s³ for acceleration injection, N m per m s for torque).
    injection : {"acceleration", "torque"}, optional
        Where the adaptive term enters; torque injection needs the attitude gains.

    Returns
    -------
    (3, 3) or (5, 5) array
        The state matrix: 3 × 3 with an ideal inner loop, 5 × 5 with the attitude loop.

    Examples
    --------
    Ideal inner loop: states [x, ẋ, A]; the characteristic polynomial is s³ + k_d s² + k_p s + γ.

    >>> import numpy as np
    >>> from workbench.adaptive import AxisLoop, razinkova_axis_matrix
    >>> A = razinkova_axis_matrix(AxisLoop(kp=4.0, kd=3.0), 2.0)
    >>> A.shape, np.round(np.poly(A), 6).tolist()
    ((3, 3), [1.0, 3.0, 4.0, 2.0])
    """
    _check_injection(injection)
    c_acc = 1.0 if injection == "acceleration" else 0.0
    if loop.kp_att is None:
        if injection == "torque":
            # ideal inner loop with torque injection: θ = θ_des + A/(I k_p,att) is undefined
            raise ModelError("razinkova_axis_matrix: torque injection needs kp_att, kd_att")
        return np.array(
            [[0.0, 1.0, 0.0], [-loop.kp, -loop.kd - loop.drag, 1.0], [-gamma, 0.0, 0.0]]
        )
    g, kpa, kda = loop.g, loop.kp_att, loop.kd_att
    c_tq = (1.0 - c_acc) / loop.inertia
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, -loop.drag, g, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [
                -kpa * loop.kp / g,
                -kpa * loop.kd / g,
                -kpa,
                -kda - loop.rate_damping,
                kpa * c_acc / g + c_tq,
            ],
            [-gamma, 0.0, 0.0, 0.0, 0.0],
        ]
    )


def _decay(A):
    return float(-np.max(np.linalg.eigvals(A).real))


def gamma_stability_region(loop: AxisLoop, injection: str = "acceleration"):
    """Exact set of γ > 0 for which the linearised axis loop is Hurwitz.

    det(sI − A(γ)) = p₀(s) + γ q(s); the region's end points are γ = 0 and the γ at which
    a root crosses the imaginary axis, i.e. real solutions of p₀(jω) + γ q(jω) = 0.

    Parameters
    ----------
    loop : AxisLoop
        The axis's PD gains and plant (ideal inner loop when ``kp_att`` is None).
    injection : {"acceleration", "torque"}, optional
        Where the adaptive term enters (γ in 1/s³, or N m per m s).

    Returns
    -------
    list of (float, float)
        Disjoint open intervals (lo, hi), hi may be inf.

    Examples
    --------
    Ideal inner loop: Routh–Hurwitz gives 0 < γ < k_p k_d.

    >>> [(lo, round(hi, 9)) for lo, hi in gamma_stability_region(AxisLoop(kp=4.0, kd=3.0))]
    [(0.0, 12.0)]
    """
    p0 = np.real(np.poly(razinkova_axis_matrix(loop, 0.0, injection)))
    p1 = np.real(np.poly(razinkova_axis_matrix(loop, 1.0, injection)))
    q = p1 - p0
    # crossings: Im(p0(jw) conj(q(jw))) = 0 as a polynomial in w
    n = len(p0) - 1

    def jw_poly(c):
        # c(jw) = sum c_k (jw)^(n-k); split real/imag as polynomials in w
        re = np.zeros(n + 1)
        im = np.zeros(n + 1)
        for idx, ck in enumerate(c):
            k = n - idx
            unit = (1j) ** k
            if abs(unit.real) > 0.5:
                re[n - k] += ck * unit.real
            else:
                im[n - k] += ck * unit.imag
        return re, im

    p0r, p0i = jw_poly(p0)
    qr, qi = jw_poly(q)
    cross = np.polysub(np.polymul(p0i, qr), np.polymul(p0r, qi))
    cands = {0.0}
    roots = np.roots(np.trim_zeros(cross, "f")) if np.any(cross) else []
    for w in roots:
        if abs(w.imag) < 1e-9 * max(1.0, abs(w)) and w.real > 0:
            w = w.real
            qv = np.polyval(q, 1j * w)
            if abs(qv) > 0:
                gam = -np.polyval(p0, 1j * w) / qv
                if abs(gam.imag) < 1e-6 * max(1.0, abs(gam)) and gam.real > 0:
                    cands.add(float(gam.real))
    pts = sorted(cands)
    edges = pts + [np.inf]
    region = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        mid = lo + 1.0 if not np.isfinite(hi) else 0.5 * (lo + hi)
        if mid > 0 and _decay(razinkova_axis_matrix(loop, mid, injection)) > 0:
            if region and region[-1][1] == lo:
                region[-1] = (region[-1][0], hi)
            else:
                region.append((lo, hi))
    return [(float(a), float(b)) for a, b in region]


@dataclass(frozen=True)
class GammaAnalysis(Result):
    """Outcome of the γ analysis for one axis.

    Attributes
    ----------
    gamma : float
        Chosen γ (units of the injection path).
    injection : str
    region : list of (float, float)
        Exact stability intervals of γ (fifth- or third-order linear loop).
    decay_rate : float
        −max Re λ at the chosen γ, 1/s.
    gain_margin : float
        γ_max / γ of the interval containing γ (factor by which γ may grow).
    gain_reduction_margin : float
        γ / γ_min of that interval (inf when γ_min = 0, i.e. any smaller positive γ is stable).
    reduced_region : (float, float) or None
        Third-order Routh–Hurwitz interval (0, k_p k_d)/scale in γ units (ideal inner loop).
    disturbance_gain : dict
        |x/F| (m per N, times m for force) at the given disturbance frequencies, rad/s → m/(m/s²).
    A : (n, n) array
        Closed-loop matrix at the chosen γ (for an LMI certificate); in :meth:`arrays`, the
        rest in :meth:`to_dict`.

    Examples
    --------
    The paper's Table II γ on a torque (0.0157 N m/(m s)) lies outside the stable interval
    (0, 0.0102) of the default gains: the loop diverges.

    >>> from workbench.adaptive import AxisLoop, analyse_gamma
    >>> a = analyse_gamma(AxisLoop(4.0, 3.0, 625.0, 35.0), injection="torque", gamma=0.0157)
    >>> a.contains(0.0157), round(a.region[0][1], 4), bool(a.decay_rate < 0)
    (False, 0.0102, True)
    """

    gamma: float
    injection: str
    region: list
    decay_rate: float
    gain_margin: float
    gain_reduction_margin: float
    reduced_region: tuple | None
    disturbance_gain: dict
    A: np.ndarray

    def contains(self, gamma: float) -> bool:
        """Whether γ lies in the exact stability region."""
        return any(lo < gamma < hi for lo, hi in self.region)

    def summary(self) -> str:
        lo, hi = next(((a, b) for a, b in self.region if a < self.gamma < b), (np.nan, np.nan))
        return (
            f"gamma = {self.gamma:.4g} ({self.injection} injection): stable for {lo:.4g} < gamma < {hi:.4g}, "
            f"decay rate {self.decay_rate:.4g} 1/s, gain margin x{self.gain_margin:.3g}"
        )


def _disturbance_gain(A, w):
    """|X(jω)/(F/m)| from the ẍ input (state index 1) to x (state 0)."""
    n = A.shape[0]
    b = np.zeros(n)
    b[1] = 1.0
    return float(abs(np.linalg.solve(1j * w * np.eye(n) - A, b)[0]))


def analyse_gamma(
    loop: AxisLoop,
    injection: str = "acceleration",
    gamma: float | None = None,
    min_gain_margin: float = 1.0,
    disturbance_freqs=(0.0, 1.0),
) -> GammaAnalysis:
    """Choose γ for one axis: the decay-rate maximiser in the exact stability region.

    Parameters
    ----------
    loop : AxisLoop
    injection : {"torque", "acceleration"}
    gamma : float, optional
        Analyse this γ instead of choosing one.
    min_gain_margin : float
        Require γ_max/γ ≥ this (the maximiser is moved down if needed).
    disturbance_freqs : sequence of float
        Frequencies (rad/s) of the disturbance class (0 = constant force, 1 = sin t of
        the Crazyflie study's Tables I/II) at which to report |x/(F/m)|.

    Returns
    -------
    GammaAnalysis

    Raises
    ------
    SynthesisError
        If no γ > 0 stabilises the loop (e.g. the PD loop itself is unstable).

    Examples
    --------
    Ideal inner loop, k_p = 4, k_d = 3: region 0 < γ < 12; the best decay rate is k_d/3 = 1,
    at γ = 2, where s³ + 3s² + 4s + 2 = (s + 1)(s² + 2s + 2):

    >>> ga = analyse_gamma(AxisLoop(kp=4.0, kd=3.0))
    >>> round(ga.gamma, 3), round(ga.decay_rate, 3), round(ga.gain_margin, 2)
    (2.0, 1.0, 6.0)
    """
    _check_injection(injection)
    region = gamma_stability_region(loop, injection)
    if not region:
        raise SynthesisError(
            f"Razinkova gain analysis: no gamma > 0 stabilises the linearised loop "
            f"(kp={loop.kp}, kd={loop.kd}, kp_att={loop.kp_att}, kd_att={loop.kd_att})"
        )
    if gamma is None:
        from scipy.optimize import minimize_scalar

        best = None
        for lo, hi in region:
            hi_eff = hi if np.isfinite(hi) else max(10.0 * max(lo, 1.0), 1e3)
            top = hi_eff / min_gain_margin if min_gain_margin > 1.0 else hi_eff
            if top <= lo:
                continue
            # coarse log grid then bounded refinement of the decay rate
            a = max(lo, top * 1e-9)
            grid = np.geomspace(a, top, 200)[1:-1] if a > 0 else np.linspace(lo, top, 200)[1:-1]
            vals = [_decay(razinkova_axis_matrix(loop, gm, injection)) for gm in grid]
            i = int(np.argmax(vals))
            left, right = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
            res = minimize_scalar(
                lambda gm: -_decay(razinkova_axis_matrix(loop, gm, injection)),
                bounds=(left, right),
                method="bounded",
                options={"xatol": 1e-10 * right},
            )
            cand = (float(-res.fun), float(res.x))
            if best is None or cand[0] > best[0]:
                best = cand
        if best is None:
            raise SynthesisError(
                f"Razinkova gain analysis: no gamma meets min_gain_margin = {min_gain_margin}"
            )
        gamma = best[1]
    A = razinkova_axis_matrix(loop, gamma, injection)
    lo, hi = next(((a, b) for a, b in region if a < gamma < b), (np.nan, np.nan))
    if np.isfinite(lo) or np.isfinite(hi):
        gm = hi / gamma if gamma > 0 else np.inf
        gr = gamma / lo if lo > 0 else np.inf
    else:  # outside every interval
        gm = min((b / gamma for a, b in region), key=lambda v: abs(np.log(v)), default=np.nan)
        gr = np.nan
    reduced = None
    try:
        s = loop.gamma_scale(injection)
        reduced = (0.0, float(loop.kp * loop.kd / s))
    except ModelError:
        pass
    dist = {float(w): _disturbance_gain(A, w) for w in disturbance_freqs}
    return GammaAnalysis(
        gamma=float(gamma),
        injection=injection,
        region=region,
        decay_rate=_decay(A),
        gain_margin=float(gm),
        gain_reduction_margin=float(gr),
        reduced_region=reduced,
        disturbance_gain=dist,
        A=A,
    )
