"""Robust synthesis: H∞ loop shaping, robustness margins and controller reduction.

Everything returned is for NEGATIVE feedback, ``u = K (r − y)``, loop ``L = G K``
(docs/interfaces.md, sign convention); results say which convention internal
controllers hold.

H∞ loop shaping (Glover–McFarlane)
    ncfsyn          -- normalised-coprime-factor design for a shaped plant W2 G W1
    target_loop     -- a target loop shape from its features (DC gain, crossover, slopes)
    loopsyn         -- automatic pre-compensator + ncfsyn to a target loop
    hinfsyn         -- general H∞ synthesis, γ search started from a computed bound
    ncf_plant       -- the NCF robust-stabilisation problem as a generalised plant

Margins
    ncfmargin       -- normalised-coprime-factor stability margin b(P, K)
    nugap           -- Vinnicombe's ν-gap metric
    margins         -- loop-at-a-time classical and disk margins
    hinfnorm        -- H∞ norm and peak frequency of (A, B, C, D) data (SLICOT AB13DD)

Reduction
    hsvd            -- Hankel singular values (square-root method, inf for unstable modes)
    balred          -- balanced truncation / residualisation with stable-unstable split
    ncfmr           -- normalised-coprime-factor balanced truncation
    reduce_controller -- smallest certified controller order, with the whole table
    balancing_projections -- square-root balancing projections of stable (A, B, C) data

Every result is a frozen :class:`workbench.results.Result` (``to_dict()``, ``arrays()``);
results that decide something carry ``verdict`` and ``explanation``.

Examples
--------
>>> import control
>>> from workbench import synthesis
>>> s = control.tf("s")
>>> d = synthesis.ncfsyn(200 / ((10*s + 1) * (0.05*s + 1)**2), (s + 2) / s)
>>> round(d.gamma_min, 2), round(synthesis.ncfmargin(d.Gs, d.Ks), 2) > 0.3
(2.34, True)
"""

from ._ncf import NcfsynResult, ncfsyn  # H∞ loop shaping
from ._hinf import HinfsynResult, hinfsyn, ncf_plant  # general H∞ synthesis
from ._loopsyn import FitRow, LoopsynResult, loopsyn, target_loop  # loop shaping to a target
from ._lti import freqresp, hinfnorm, ss_data  # state-space data, its response and H∞ norm
from ._margins import LoopMargins, Margins, margins, ncfmargin, nugap  # margins
from ._reduction import (  # reduction
    NcfmrResult,
    ReducedModel,
    ReductionRow,
    ReductionTable,
    balancing_projections,
    balred,
    hsvd,
    ncfmr,
    reduce_controller,
)

__all__ = [
    "NcfsynResult",
    "ncfsyn",
    "HinfsynResult",
    "hinfsyn",
    "ncf_plant",
    "FitRow",
    "LoopsynResult",
    "loopsyn",
    "target_loop",
    "LoopMargins",
    "Margins",
    "margins",
    "ncfmargin",
    "nugap",
    "ss_data",
    "freqresp",
    "hinfnorm",
    "NcfmrResult",
    "ReducedModel",
    "ReductionRow",
    "ReductionTable",
    "balred",
    "hsvd",
    "ncfmr",
    "reduce_controller",
    "balancing_projections",
]
