"""RBF neural-network disturbance observer (Matassini et al., eqs. (10)–(40); see
docs/studies/spherical_uav_nndob.md, NN disturbance observer).

Single integrator per channel, ẋ = k u + D.  With e = x_C − x, D̂ = WᵀΦ(e) + δ̂:

.. math::

    \\dot W = -\\eta_1 \\Phi(e) e,\\quad \\dot{\\hat\\delta} = -\\eta_2 e,\\quad
    u = (\\alpha e + \\dot x_C - \\hat D)/k,

which makes V₂ = ½e² + ‖W* − W‖²/(2η₁) + (δ − δ̂)²/(2η₂) satisfy V̇₂ = −αe² when
D = W*ᵀΦ(e) + δ with constant W*, δ (eq. (30)).  The NL-MIMO form (38)–(40) stacks one
observer per state channel and inverts g(x) with the right inverse gᵀ(ggᵀ)⁻¹.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.errors import ModelError, NumericalError

__all__ = [
    "RBFLayer",
    "NNDOB",
    "nndob_lyapunov",
    "nndob_lyapunov_rate",
    "right_inverse",
    "NLMIMONNDOB",
]


@dataclass(frozen=True)
class RBFLayer:
    """Gaussian radial-basis layer Φ_i(e) = exp(−½ ((e − μ_i)/σ_i)²) on a scalar input.

    Attributes
    ----------
    centres : (n,) array
        μ_i (input units).  Default: the paper's 9 centres −1, −0.75, …, 1.
    widths : (n,) array
        σ_i > 0.  Default 0.25.
    exponent : {"half", "unit"}
        f(ρ) = exp(−ρ²/2) ("half", default) or exp(−ρ²) ("unit"); the paper does not say.

    Examples
    --------
    >>> layer = RBFLayer()
    >>> layer.n, round(float(layer(0.0).sum()), 4)
    (9, 2.5066)
    """

    centres: np.ndarray = field(default_factory=lambda: np.linspace(-1.0, 1.0, 9))
    widths: np.ndarray = field(default_factory=lambda: np.full(9, 0.25))
    exponent: str = "half"

    def __post_init__(self):
        c = np.asarray(self.centres, dtype=float).reshape(-1)
        s = np.broadcast_to(np.asarray(self.widths, dtype=float), c.shape).copy()
        if np.any(~np.isfinite(s)) or np.any(s <= 0):
            raise ModelError(f"RBFLayer: widths = {s.tolist()}; expected values > 0")
        if self.exponent not in ("half", "unit"):
            raise ModelError(f"RBFLayer: exponent = {self.exponent!r}; expected 'half' or 'unit'")
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "widths", s)

    @property
    def n(self) -> int:
        return self.centres.size

    def __call__(self, e) -> np.ndarray:
        """Φ(e), shape e.shape + (n,)."""
        rho = (np.asarray(e, dtype=float)[..., None] - self.centres) / self.widths
        return np.exp(-(0.5 if self.exponent == "half" else 1.0) * rho**2)


def _positive(name, value, shape):
    arr = np.broadcast_to(np.asarray(value, dtype=float), shape).copy()
    if np.any(~np.isfinite(arr)) or np.any(arr <= 0):
        raise ModelError(f"NNDOB: {name} = {np.asarray(value).tolist()!r}; expected values > 0")
    return arr


@dataclass
class NNDOB:
    """Batched single-integrator adaptive law with the RBF-NN disturbance observer, m channels.

    Parameters
    ----------
    k : float or (m,) array
        Known input gain of ẋ = k u + D (e.g. 1/m or 1/I).
    alpha : float or (m,) array
        Error gain α > 0 (1/s).
    eta1, eta2 : float or (m,) array
        Adaptation gains η₁, η₂ > 0.
    layer : RBFLayer
        Hidden layer (same for all channels).
    m : int
        Number of channels.

    Notes
    -----
    State: ``W`` (N, m, n_neurons) and ``delta`` (N, m), zero after ``reset(n)``
    (docs/studies/spherical_uav_nndob.md).  ``step`` integrates the laws (27)–(28) over dt with
    the exact solution for a held e (a forward-Euler step, since e is held).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.adaptive import NNDOB
    >>> dob = NNDOB()
    >>> dob.reset(3)
    >>> dob.estimate(np.zeros((3, 1))).shape
    (3, 1)
    """

    k: float | np.ndarray = 1.0
    alpha: float | np.ndarray = 5.0
    eta1: float | np.ndarray = 2.0
    eta2: float | np.ndarray = 2.0
    layer: RBFLayer = field(default_factory=RBFLayer)
    m: int = 1
    W: np.ndarray = field(init=False, repr=False, default=None)
    delta: np.ndarray = field(init=False, repr=False, default=None)

    def __post_init__(self):
        if int(self.m) != self.m or self.m < 1:
            raise ModelError(f"NNDOB: m = {self.m!r}; expected a positive channel count")
        shp = (self.m,)
        k = np.broadcast_to(np.asarray(self.k, dtype=float), shp).copy()
        if np.any(~np.isfinite(k)) or np.any(k == 0):
            raise ModelError(
                f"NNDOB: k = {np.asarray(self.k).tolist()!r}; expected non-zero input gains"
            )
        self.k = k
        self.alpha = _positive("alpha", self.alpha, shp)
        self.eta1 = _positive("eta1", self.eta1, shp)
        self.eta2 = _positive("eta2", self.eta2, shp)
        self.reset(1)

    def reset(self, n: int) -> None:
        """Zero the weights and the bias estimate for a batch of n."""
        self.W = np.zeros((n, self.m, self.layer.n))
        self.delta = np.zeros((n, self.m))

    def estimate(self, e) -> np.ndarray:
        """D̂ = WᵀΦ(e) + δ̂, (N, m)."""
        return np.einsum("nip,nip->ni", self.W, self.layer(np.asarray(e, dtype=float))) + self.delta

    def control(self, e, xc_dot=0.0) -> np.ndarray:
        """u = (α e + ẋ_C − D̂)/k, (N, m) (eq. (29))."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        return (self.alpha * e + xc_dot - self.estimate(e)) / self.k

    def derivatives(self, e):
        """(Ẇ, δ̂̇) = (−η₁ Φ(e) e, −η₂ e) (eqs. (27)–(28))."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        return -self.eta1[:, None] * self.layer(e) * e[..., None], -self.eta2 * e

    def step(self, dt: float, e, xc_dot=0.0) -> np.ndarray:
        """Return u for the current estimates, then advance W and δ̂ by dt.

        Parameters
        ----------
        dt : float
            Sample time, s.
        e : (N, m) array
            Tracking error x_C − x.
        xc_dot : float or (N, m) array
            Command derivative feed-forward.

        Returns
        -------
        (N, m) array
            Input u.
        """
        u = self.control(e, xc_dot)
        dW, dd = self.derivatives(e)
        self.W = self.W + dt * dW
        self.delta = self.delta + dt * dd
        return u


def nndob_lyapunov(e, W, delta_hat, W_star, delta, eta1, eta2) -> np.ndarray:
    """V₂ (eq. (21)) summed over channels.

    Parameters
    ----------
    e : (N, m) array
    W : (N, m, n) array
    delta_hat : (N, m) array
    W_star : (m, n) or (N, m, n) array
    delta : (m,) or (N, m) array
        Ideal weights and residual of D = W*ᵀΦ + δ.
    eta1, eta2 : float or (m,) array

    Returns
    -------
    (N,) array

    Examples
    --------
    With the ideal weights and residual, V₂ = ½ e².

    >>> import numpy as np
    >>> from workbench.adaptive import nndob_lyapunov
    >>> W = np.zeros((1, 1, 7))
    >>> nndob_lyapunov(np.ones((1, 1)), W, np.zeros((1, 1)), W[0], np.zeros(1), 2.0, 2.0).tolist()
    [0.5]
    """
    e = np.atleast_2d(np.asarray(e, dtype=float))
    eta1 = np.asarray(eta1, dtype=float)
    eta2 = np.asarray(eta2, dtype=float)
    dW = np.asarray(W_star, dtype=float) - np.asarray(W, dtype=float)
    dd = np.asarray(delta, dtype=float) - np.asarray(delta_hat, dtype=float)
    per = 0.5 * e**2 + np.sum(dW**2, axis=-1) / (2 * eta1) + dd**2 / (2 * eta2)
    return np.sum(np.atleast_2d(per), axis=-1)


def nndob_lyapunov_rate(
    e, delta_hat, delta, delta_dot, alpha, eta2, W=None, W_star=None, W_star_dot=None, eta1=None
) -> np.ndarray:
    """Analytic V̇₂ along the closed loop, with time-varying ideal parameters allowed.

    V̇₂ = Σ_i [−α_i e_i² + (W*_i − W_i)ᵀ Ẇ*_i/η₁ + (δ_i − δ̂_i) δ̇_i/η₂];
    it equals −αe² in the matched case (constant W*, δ) that (30) assumes.

    Parameters
    ----------
    e : (N, m) array
        Tracking errors e = x_C − x of N runs on m channels.
    delta_hat : (N, m) array
        Estimated residuals δ̂.
    delta : (m,) or (N, m) array
        Ideal residuals δ.
    delta_dot : (m,) or (N, m) array
        Their time derivative δ̇ (per second).
    alpha : float or (m,) array
        Error gains α, 1/s.
    eta2 : float or (m,) array
        Residual adaptation gains η₂.
    W : (N, m, n) array, optional
        Weights; needed with ``W_star_dot``.
    W_star : (m, n) or (N, m, n) array, optional
        Ideal weights W*; needed with ``W_star_dot``.
    W_star_dot : (m, n) or (N, m, n) array, optional
        Their time derivative Ẇ*; without it the ideal weights are constant and their
        term is left out.
    eta1 : float or (m,) array, optional
        Weight adaptation gains η₁; needed with ``W_star_dot``.

    Returns
    -------
    (N,) array
        V̇₂ of each run, summed over channels.

    Examples
    --------
    In the matched case (constant W*, δ) it is −α e².

    >>> import numpy as np
    >>> from workbench.adaptive import nndob_lyapunov_rate
    >>> nndob_lyapunov_rate(np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), 5.0, 2.0).tolist()
    [-5.0]
    """
    e = np.atleast_2d(np.asarray(e, dtype=float))
    dd = np.asarray(delta, dtype=float) - np.asarray(delta_hat, dtype=float)
    per = -np.asarray(alpha, dtype=float) * e**2 + dd * np.asarray(
        delta_dot, dtype=float
    ) / np.asarray(eta2)
    if W_star_dot is not None:
        dW = np.asarray(W_star, dtype=float) - np.asarray(W, dtype=float)
        per = per + np.sum(dW * np.asarray(W_star_dot, dtype=float), axis=-1) / np.asarray(eta1)
    return np.sum(np.atleast_2d(per), axis=-1)


def right_inverse(g, rcond: float = 1e-10) -> np.ndarray:
    """Right inverse g† = gᵀ(g gᵀ)⁻¹ of a batch of full-row-rank matrices (eq. (39), corrected).

    Parameters
    ----------
    g : (..., n, p) array, p ≥ n
    rcond : float
        Smallest accepted ratio σ_min/σ_max.

    Returns
    -------
    (..., p, n) array

    Raises
    ------
    NumericalError
        If some g is rank deficient (σ_min/σ_max < rcond).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([[1.0, 0.0, 1.0], [0.0, 2.0, 0.0]])
    >>> np.allclose(g @ right_inverse(g), np.eye(2))
    True
    """
    g = np.asarray(g, dtype=float)
    if g.shape[-1] < g.shape[-2]:
        raise ModelError(
            f"right_inverse: g has shape {g.shape[-2:]}; expected at least as many inputs as states"
        )
    s = np.linalg.svd(g, compute_uv=False)
    ratio = s[..., -1] / np.where(s[..., 0] > 0, s[..., 0], 1.0)
    if np.any(ratio < rcond):
        raise NumericalError(
            f"NL-MIMO NN-DOB: g(x) rank deficient (sigma_min/sigma_max = {float(np.min(ratio)):.3g} "
            f"< {rcond:g}); the law (40) needs full row rank"
        )
    gT = np.swapaxes(g, -1, -2)
    return gT @ np.linalg.inv(g @ gT)


@dataclass
class NLMIMONNDOB:
    """NL-MIMO extension (38)–(40): ẋ = f(x) + g(x) u + D, one NN-DOB per state channel.

    u = g†(x) (−f(x) + ẋ_C + α e − D̂), with α = diag(α_j).

    Parameters
    ----------
    n : int
        State dimension (channels).
    alpha, eta1, eta2 : float or (n,) arrays
    layer : RBFLayer

    Examples
    --------
    >>> from workbench.adaptive import NLMIMONNDOB
    >>> dob = NLMIMONNDOB(2)
    >>> dob.reset(3)
    >>> dob.W.shape  # (vehicles, channels, RBF neurons)
    (3, 2, 9)
    """

    n: int
    alpha: float | np.ndarray = 5.0
    eta1: float | np.ndarray = 2.0
    eta2: float | np.ndarray = 2.0
    layer: RBFLayer = field(default_factory=RBFLayer)
    dob: NNDOB = field(init=False, repr=False, default=None)

    def __post_init__(self):
        self.dob = NNDOB(
            k=1.0, alpha=self.alpha, eta1=self.eta1, eta2=self.eta2, layer=self.layer, m=self.n
        )

    def reset(self, n: int) -> None:
        self.dob.reset(n)

    @property
    def W(self):
        return self.dob.W

    @property
    def delta(self):
        return self.dob.delta

    def step(self, dt: float, e, f, g, xc_dot=0.0) -> np.ndarray:
        """Return u (N, p) for the current estimates, then advance the observers.

        Parameters
        ----------
        dt : float
        e : (N, n) array
            x_C − x.
        f : (N, n) array
            Drift f(x).
        g : (N, n, p) or (n, p) array
            Input matrix g(x), full row rank.
        xc_dot : float or (N, n) array
        """
        e = np.atleast_2d(np.asarray(e, dtype=float))
        v = self.dob.step(dt, e, xc_dot) - f  # (α e + ẋ_C − D̂) − f, since k = 1
        gi = right_inverse(g)
        return np.einsum("...pn,...n->...p", gi, v) if gi.ndim == 3 else v @ gi.T
