"""Interval type-2 fuzzy-neural network and its adaptive law (Chen, Li, Bai and Xu; see
docs/studies/octorotor_it2fnn.md, IT2 fuzzy-neural network).

Structure: one network per attitude channel, two inputs (e, ė), three rules; Gaussian
membership functions with an uncertain mean m ∈ [m̲, m̄] and a fixed σ; product t-norm;
interval consequent weights [w_L, w_R]; exact Karnik–Mendel type reduction by switch-point
search.  For fixed switch points the output is linear in the weights,

.. math::  y = \\tfrac12(\\varphi_L^T w_L + \\varphi_R^T w_R) = w^T \\Phi,\\quad
           w = [w_L; w_R],\\ \\Phi = \\tfrac12[\\varphi_L; \\varphi_R],

which is the regressor of the control law (24) τ = W̆ᵀΦ + K_d ē and of the projected
adaptive law (27) ẇ_i = Proj(k Φ_i ē_i).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.errors import ModelError
from workbench.results import Result

from ._projection import check_bound, projection_step

__all__ = [
    "IT2Antecedents",
    "TypeReduced",
    "it2_gaussian_mf",
    "firing_interval",
    "km_type_reduce",
    "IT2FNN",
    "paper_networks",
    "IT2FNNLaw",
    "it2fnn_lyapunov",
    "PAPER_CHANNELS",
]

PAPER_CHANNELS = ("phi", "theta", "psi")


@dataclass(frozen=True)
class IT2Antecedents:
    """Antecedent parameters of one IT2 network.

    Attributes
    ----------
    m_lower, m_upper : (n_in, n_rules) arrays
        Bounds of the uncertain Gaussian mean, ``m_lower <= m_upper`` (input units).
    sigma : (n_in, n_rules) array
        Standard deviations, > 0 (input units).

    Examples
    --------
    >>> from workbench.adaptive import paper_networks
    >>> ante = paper_networks()["theta"].antecedents
    >>> ante.m_lower.shape, bool((ante.m_lower <= ante.m_upper).all())
    ((2, 3), True)
    """

    m_lower: np.ndarray
    m_upper: np.ndarray
    sigma: np.ndarray

    def __post_init__(self):
        lo = np.atleast_2d(np.asarray(self.m_lower, dtype=float))
        hi = np.atleast_2d(np.asarray(self.m_upper, dtype=float))
        sg = np.atleast_2d(np.asarray(self.sigma, dtype=float))
        if not (lo.shape == hi.shape == sg.shape):
            raise ModelError(
                f"IT2Antecedents: m_lower {lo.shape}, m_upper {hi.shape} and sigma {sg.shape} "
                "must have the same shape (n_in, n_rules)"
            )
        if np.any(lo > hi):
            i, j = np.argwhere(lo > hi)[0]
            raise ModelError(
                f"IT2Antecedents: m_lower[{i},{j}] = {lo[i, j]} > m_upper[{i},{j}] = {hi[i, j]}; "
                "expected m_lower <= m_upper"
            )
        if np.any(~np.isfinite(sg)) or np.any(sg <= 0):
            raise ModelError(f"IT2Antecedents: sigma = {sg.tolist()}; expected finite values > 0")
        object.__setattr__(self, "m_lower", lo)
        object.__setattr__(self, "m_upper", hi)
        object.__setattr__(self, "sigma", sg)

    @property
    def n_in(self) -> int:
        return self.m_lower.shape[0]

    @property
    def n_rules(self) -> int:
        return self.m_lower.shape[1]


def it2_gaussian_mf(x, m_lower, m_upper, sigma):
    """Lower and upper membership of a Gaussian with uncertain mean.

    Parameters
    ----------
    x : array
        Input values (broadcast against the parameters).
    m_lower, m_upper, sigma : arrays
        Mean interval and standard deviation.

    Returns
    -------
    lower, upper : arrays
        μ̲(x) ≤ μ̄(x), both in (0, 1].

    Examples
    --------
    >>> lo, up = it2_gaussian_mf(0.0, -1.0, 1.0, 1.0)
    >>> round(float(lo), 6), float(up)
    (0.606531, 1.0)
    """
    x = np.asarray(x, dtype=float)
    g_lo = np.exp(-0.5 * ((x - m_lower) / sigma) ** 2)
    g_hi = np.exp(-0.5 * ((x - m_upper) / sigma) ** 2)
    upper = np.where(x < m_lower, g_lo, np.where(x > m_upper, g_hi, 1.0))
    lower = np.where(x <= 0.5 * (m_lower + m_upper), g_hi, g_lo)
    return lower, upper


def _log_mf(x, m_lower, m_upper, sigma):
    """log μ̲, log μ̄ (exact, no underflow)."""
    l_lo = -0.5 * ((x - m_lower) / sigma) ** 2
    l_hi = -0.5 * ((x - m_upper) / sigma) ** 2
    upper = np.where(x < m_lower, l_lo, np.where(x > m_upper, l_hi, 0.0))
    lower = np.where(x <= 0.5 * (m_lower + m_upper), l_hi, l_lo)
    return lower, upper


def firing_interval(x, ante: IT2Antecedents, normalise: bool = False):
    """Rule firing interval [f̲_j, f̄_j] with the product t-norm.

    Parameters
    ----------
    x : (N, n_in) array
        Network inputs.
    ante : IT2Antecedents
    normalise : bool
        Divide each sample's firings by its largest upper firing (computed in the log
        domain, so far-out inputs do not underflow to 0/0).  Type reduction is invariant
        to this scaling.

    Returns
    -------
    f_lower, f_upper : (N, n_rules) arrays

    Examples
    --------
    Lower firings never exceed the upper ones.

    >>> import numpy as np
    >>> from workbench.adaptive import firing_interval, paper_networks
    >>> f_lo, f_up = firing_interval(np.zeros((1, 2)), paper_networks()["theta"].antecedents)
    >>> f_lo.shape, bool((f_lo <= f_up).all())
    ((1, 3), True)
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if x.shape[-1] != ante.n_in:
        raise ModelError(
            f"firing_interval: x has {x.shape[-1]} inputs; the network expects {ante.n_in}"
        )
    lo, up = _log_mf(x[..., :, None], ante.m_lower, ante.m_upper, ante.sigma)
    lf_lo, lf_up = lo.sum(axis=-2), up.sum(axis=-2)
    if normalise:
        top = lf_up.max(axis=-1, keepdims=True)
        lf_lo, lf_up = lf_lo - top, lf_up - top
    return np.exp(lf_lo), np.exp(lf_up)


@dataclass(frozen=True)
class TypeReduced(Result):
    """Result of Karnik–Mendel type reduction for a batch.

    Attributes
    ----------
    y, y_left, y_right : (N,) arrays
        Output ½(y_L + y_R) and the interval end points.
    L, R : (N,) int arrays
        Switch points (number of rules, in ascending weight order, that take the upper
        firing for y_L, resp. the lower firing for y_R).
    phi_left, phi_right : (N, n_rules) arrays
        Normalised firing weights, y_L = φ_Lᵀ w_L and y_R = φ_Rᵀ w_R (original rule order).
    regressor : (N, 2 n_rules) array
        Φ = ½[φ_L; φ_R], so y = [w_L; w_R]ᵀ Φ.

    Examples
    --------
    The type-reduced output lies between its left and right end points.

    >>> import numpy as np
    >>> from workbench.adaptive import paper_networks
    >>> r = paper_networks()["theta"].reduce(np.array([[0.1, -0.2], [0.0, 0.0]]))
    >>> bool(np.all(r.y_left <= r.y + 1e-12) and np.all(r.y <= r.y_right + 1e-12))
    True
    """

    y: np.ndarray
    y_left: np.ndarray
    y_right: np.ndarray
    L: np.ndarray
    R: np.ndarray
    phi_left: np.ndarray
    phi_right: np.ndarray
    regressor: np.ndarray


def _switch_search(f_first, f_second, w, maximise):
    """Exhaustive switch-point search: rules sorted by w ascending, the first k take
    ``f_first`` and the rest ``f_second``; k = 0..n.  Returns (value, k, phi)."""
    n_b, n = w.shape
    order = np.argsort(w, axis=1, kind="stable")
    rank = np.argsort(order, axis=1, kind="stable")  # position of each rule in sorted order
    ks = np.arange(n + 1)
    # c[b, k, j] = f_first if rank[b, j] < k else f_second
    take_first = rank[:, None, :] < ks[None, :, None]
    c = np.where(take_first, f_first[:, None, :], f_second[:, None, :])
    den = c.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        val = np.einsum("bkj,bj->bk", c, w) / den
    # a candidate whose firings all underflowed is undefined: never select it
    val = np.where(den > 0, val, -np.inf if maximise else np.inf)
    k = np.argmax(val, axis=1) if maximise else np.argmin(val, axis=1)
    idx = np.arange(n_b)
    phi = c[idx, k, :] / den[idx, k][:, None]
    return val[idx, k], k, phi


def km_type_reduce(f_lower, f_upper, w_left, w_right) -> TypeReduced:
    """Exact Karnik–Mendel type reduction (centre of sets) by switch-point search.

    y_R maximises the weighted average of w_R over firings in [f̲, f̄]; the maximum is
    attained with the lower firing on the rules with the R smallest w_R and the upper
    firing on the others.  y_L is the mirror image.  Searching all n + 1 switch points is
    exact (the iterative KM procedure converges to the same points).

    Parameters
    ----------
    f_lower, f_upper : (N, n_rules) arrays
        Firing interval, 0 ≤ f̲ ≤ f̄, with some f̄ > 0 per sample.
    w_left, w_right : (N, n_rules) or (n_rules,) arrays
        Interval consequents w_L ≤ w_R.

    Returns
    -------
    TypeReduced

    Examples
    --------
    Equal firings give the plain average of the interval mid-points:

    >>> import numpy as np
    >>> f = np.ones((1, 3))
    >>> float(km_type_reduce(f, f, [0.0, 1.0, 2.0], [1.0, 2.0, 3.0]).y[0])
    1.5
    """
    f_lower = np.atleast_2d(np.asarray(f_lower, dtype=float))
    f_upper = np.atleast_2d(np.asarray(f_upper, dtype=float))
    nb, n = f_lower.shape
    wl = np.broadcast_to(np.asarray(w_left, dtype=float), (nb, n))
    wr = np.broadcast_to(np.asarray(w_right, dtype=float), (nb, n))
    if np.any(f_lower < 0) or np.any(f_upper < f_lower) or np.any(f_upper.max(axis=1) <= 0):
        raise ModelError(
            "km_type_reduce: expected firing intervals 0 <= f_lower <= f_upper "
            "with some f_upper > 0 in every sample"
        )
    y_r, R, phi_r = _switch_search(f_lower, f_upper, wr, maximise=True)
    y_l, L, phi_l = _switch_search(f_upper, f_lower, wl, maximise=False)
    return TypeReduced(
        y=0.5 * (y_l + y_r),
        y_left=y_l,
        y_right=y_r,
        L=L,
        R=R,
        phi_left=phi_l,
        phi_right=phi_r,
        regressor=0.5 * np.concatenate([phi_l, phi_r], axis=1),
    )


@dataclass(frozen=True)
class IT2FNN:
    """One IT2 fuzzy-neural network: antecedents plus initial consequent intervals.

    Attributes
    ----------
    antecedents : IT2Antecedents
    w_left0, w_right0 : (n_rules,) arrays
        Initial interval consequents, w_L ≤ w_R (output units, N m for a torque channel).
    input_scale : float
        Inputs are multiplied by this before the membership functions (e.g. 180/π when the
        table's means and widths are in degrees and the errors in rad).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.adaptive import paper_networks
    >>> net = paper_networks()["theta"]
    >>> net(np.zeros((2, 2))).shape  # one output per sample
    (2,)
    """

    antecedents: IT2Antecedents
    w_left0: np.ndarray
    w_right0: np.ndarray
    input_scale: float = 1.0

    def __post_init__(self):
        wl = np.asarray(self.w_left0, dtype=float).reshape(-1)
        wr = np.asarray(self.w_right0, dtype=float).reshape(-1)
        n = self.antecedents.n_rules
        if wl.shape != (n,) or wr.shape != (n,):
            raise ModelError(
                f"IT2FNN: w_left0 {wl.shape} and w_right0 {wr.shape} must have shape ({n},)"
            )
        object.__setattr__(self, "w_left0", wl)
        object.__setattr__(self, "w_right0", wr)

    @property
    def w0(self) -> np.ndarray:
        """Stacked initial weights [w_L; w_R], (2 n_rules,)."""
        return np.concatenate([self.w_left0, self.w_right0])

    def reduce(self, x, w=None) -> TypeReduced:
        """Type-reduced output for inputs x (N, n_in) and weights w (N, 2n) or (2n,)."""
        w = self.w0 if w is None else np.asarray(w, dtype=float)
        n = self.antecedents.n_rules
        fl, fu = firing_interval(
            np.asarray(x, dtype=float) * self.input_scale, self.antecedents, normalise=True
        )
        return km_type_reduce(fl, fu, w[..., :n], w[..., n:])

    def __call__(self, x, w=None) -> np.ndarray:
        """Network output y (N,)."""
        return self.reduce(x, w).y


# Paper's "initial formation" (docs/studies/octorotor_it2fnn.md); rows: input 1 (e), input 2 (ė).
_PAPER_ANTE = {
    "theta": (
        [[0.3, 0.1, 0.6], [0.3, 0.1, 1.6]],
        [[-0.5, -0.2, -0.2], [-1.5, -0.2, -0.2]],
        [[5.2, 7.5, 3.5], [4.6, 5.5, 6.3]],
    ),
    "phi": (
        [[0.6, 0.8, 1.2], [0.3, 0.7, 1.4]],
        [[-1.7, -0.2, -0.1], [-1.3, -0.4, -0.2]],
        [[5.6, 2.5, 4.6], [3.2, 5.5, 6.5]],
    ),
    "psi": (
        [[-0.1, 0.3, 0.9], [-0.3, 0.2, 1.2]],
        [[-0.3, 0.1, 0.5], [-0.6, -0.1, 0.6]],
        [[1.2, 2.2, 2.3], [1.8, 1.5, 3.1]],
    ),
}
# printed as [w_R, w_L] pairs; group 1 -> theta, group 2 -> phi (and psi by default) [I/U]
_PAPER_GROUPS = {
    1: ([-0.25, -0.56, -0.45], [-5.36, -6.53, -1.24]),
    2: ([-0.55, -0.83, -0.59], [-2.66, -4.35, -7.24]),
}


def paper_networks(psi_group: int = 2, input_scale: float = float(np.degrees(1.0))) -> dict:
    """The three networks of the octorotor study with the paper's initial values.

    Parameters
    ----------
    psi_group : {1, 2}
        Which printed consequent group the yaw network copies (the paper prints only two
        groups for three channels; group 2 by default, see docs/studies/octorotor_it2fnn.md).
    input_scale : float
        Multiplier on the inputs (default 180/π: errors in rad, table in degrees [I/U]).

    Returns
    -------
    dict
        ``{"phi": IT2FNN, "theta": IT2FNN, "psi": IT2FNN}``.

    Examples
    --------
    >>> nets = paper_networks()
    >>> nets["theta"].antecedents.sigma[0].tolist(), nets["theta"].w_left0.tolist()
    ([5.2, 7.5, 3.5], [-5.36, -6.53, -1.24])
    """
    if psi_group not in _PAPER_GROUPS:
        raise ModelError(f"paper_networks: psi_group = {psi_group!r}; expected 1 or 2")
    groups = {"theta": 1, "phi": 2, "psi": psi_group}
    out = {}
    for ch in PAPER_CHANNELS:
        hi, lo, sg = _PAPER_ANTE[ch]
        w_r, w_l = _PAPER_GROUPS[groups[ch]]
        out[ch] = IT2FNN(IT2Antecedents(lo, hi, sg), w_l, w_r, input_scale=input_scale)
    return out


def it2fnn_lyapunov(ebar, M_eta, W, W_star, k: float) -> np.ndarray:
    """Lyapunov function (28): V = ½ ēᵀ M_η ē + (1/(2k)) Σ_i ‖w*_i − w_i‖².

    Parameters
    ----------
    ebar : (N, m) array
        Filtered tracking error ē = ė + Λe.
    M_eta : (m, m) or (N, m, m) array
        Inertia matrix in the error coordinates.
    W, W_star : (N, m, p) or (m, p) arrays
        Current and ideal weights (one row per channel).
    k : float
        Adaptation gain.

    Returns
    -------
    (N,) array

    Examples
    --------
    V = ½ ēᵀ M_η ē + (1/(2k)) Σ ‖w* − w‖²: with the ideal weights only the first term is left.

    >>> import numpy as np
    >>> from workbench.adaptive import it2fnn_lyapunov
    >>> W = np.zeros((1, 2, 3))
    >>> it2fnn_lyapunov(np.array([[1.0, 2.0]]), np.eye(2), W, W, k=1.0).tolist()
    [2.5]
    """
    ebar = np.atleast_2d(np.asarray(ebar, dtype=float))
    Me = np.asarray(M_eta, dtype=float)
    kin = (
        0.5 * np.einsum("ni,...ij,nj->n", ebar, Me, ebar)
        if Me.ndim == 2
        else 0.5 * np.einsum("ni,nij,nj->n", ebar, Me, ebar)
    )
    dW = np.asarray(W_star, dtype=float) - np.asarray(W, dtype=float)
    dW = np.broadcast_to(dW, (ebar.shape[0],) + dW.shape[-2:])
    return kin + np.sum(dW**2, axis=(-2, -1)) / (2.0 * k)


@dataclass
class IT2FNNLaw:
    """Batched stepper for the control law (24) with the projected adaptive law (27).

    τ_i = w_iᵀ Φ_i(e_i, ė_i) + (K_d ē)_i,  ē = ė + Λ e,  ẇ_i = Proj_{‖w_i‖ ≤ M_i}(k Φ_i r_i),
    with r = ē (Lyapunov-consistent, default) or r = M_η ē (paper-literal (25)).
    The weights are advanced by the discrete projection with radial clamp.

    Parameters
    ----------
    networks : sequence of IT2FNN
        One per channel (m channels).
    k : float
        Adaptation gain, > 0.
    Kd : (m, m) array or (m,) diagonal
        Gain on ē, positive definite (N m s/rad).
    Lam : (m,) array
        Diagonal of Λ > 0 (1/s).
    M : (m,) array, optional
        Ball radii; default ‖w_i(0)‖ (the paper's Γ_i).
    M_eta : (m, m) array, optional
        Used only with ``residual="paper"``.
    residual : {"ebar", "paper"}

    Notes
    -----
    State lives inside: ``W`` of shape (N, m, 2 n_rules) after ``reset(n)``.

    Examples
    --------
    The weights start on the ball's surface ‖w_i‖ = M_i (the paper's Γ_i): the projection keeps
    them there or inside.

    >>> import numpy as np
    >>> from workbench.adaptive import IT2FNNLaw, paper_networks
    >>> nets = paper_networks()
    >>> law = IT2FNNLaw((nets["phi"], nets["theta"], nets["psi"]), k=1.0, Kd=np.ones(3), Lam=np.ones(3))
    >>> law.reset(2)
    >>> law.W.shape, bool(np.allclose(np.linalg.norm(law.W, axis=2), law.M))
    ((2, 3, 6), True)
    """

    networks: tuple
    k: float
    Kd: np.ndarray
    Lam: np.ndarray
    M: np.ndarray | None = None
    M_eta: np.ndarray | None = None
    residual: str = "ebar"
    W: np.ndarray = field(init=False, repr=False, default=None)

    def __post_init__(self):
        self.networks = tuple(self.networks)
        m = len(self.networks)
        if not (np.isfinite(self.k) and self.k > 0):
            raise ModelError(f"IT2FNNLaw: k = {self.k!r}; expected an adaptation gain > 0")
        Kd = np.asarray(self.Kd, dtype=float)
        self.Kd = np.diag(Kd) if Kd.ndim == 1 else Kd
        if self.Kd.shape != (m, m) or np.any(np.linalg.eigvalsh(0.5 * (self.Kd + self.Kd.T)) <= 0):
            raise ModelError(
                f"IT2FNNLaw: Kd = {self.Kd.tolist()}; expected a ({m}, {m}) positive definite matrix"
            )
        self.Lam = np.broadcast_to(np.asarray(self.Lam, dtype=float), (m,)).copy()
        if np.any(self.Lam <= 0):
            raise ModelError(f"IT2FNNLaw: Lam = {self.Lam.tolist()}; expected entries > 0")
        w0 = np.stack([net.w0 for net in self.networks])
        self.M = (
            np.linalg.norm(w0, axis=1)
            if self.M is None
            else np.broadcast_to(np.asarray(self.M, dtype=float), (m,)).copy()
        )
        check_bound(self.M, "M")
        if self.residual not in ("ebar", "paper"):
            raise ModelError(f"IT2FNNLaw: residual = {self.residual!r}; expected 'ebar' or 'paper'")
        if self.residual == "paper" and self.M_eta is None:
            raise ModelError("IT2FNNLaw: residual = 'paper' needs M_eta")
        self.reset(1)

    @property
    def m(self) -> int:
        return len(self.networks)

    def reset(self, n: int) -> None:
        """Start a batch of n with the networks' initial weights."""
        w0 = np.stack([net.w0 for net in self.networks])
        self.W = np.broadcast_to(w0, (n,) + w0.shape).copy()

    def regressors(self, e, edot) -> np.ndarray:
        """Φ_i for each channel, (N, m, 2 n_rules), at the current weights."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        edot = np.atleast_2d(np.asarray(edot, dtype=float))
        return np.stack(
            [
                net.reduce(np.stack([e[:, i], edot[:, i]], axis=1), self.W[:, i]).regressor
                for i, net in enumerate(self.networks)
            ],
            axis=1,
        )

    def update(self, dt: float, e, edot) -> np.ndarray:
        """Compute τ with the current weights, then advance the weights by dt.

        Parameters
        ----------
        dt : float
            Sample time, s.
        e, edot : (N, m) arrays
            Tracking error e = η_d − η and its rate.

        Returns
        -------
        (N, m) array
            τ_η (output units of the networks, N m).
        """
        e = np.atleast_2d(np.asarray(e, dtype=float))
        edot = np.atleast_2d(np.asarray(edot, dtype=float))
        ebar = edot + self.Lam * e
        Phi = self.regressors(e, edot)
        tau = np.einsum("nip,nip->ni", self.W, Phi) + ebar @ self.Kd.T
        r = ebar if self.residual == "ebar" else ebar @ np.asarray(self.M_eta, dtype=float).T
        y = self.k * Phi * r[..., None]
        self.W = projection_step(self.W, y, self.M, dt)
        return tau
