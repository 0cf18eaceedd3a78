"""Adaptive laws as batched steppers, with their Lyapunov functions.

Projection (octorotor study, eqs. (25)–(27), Theorem 1; docs/studies/octorotor_it2fnn.md)
    project_ball, projection_step

Interval type-2 fuzzy-neural network (octorotor study; docs/studies/octorotor_it2fnn.md)
    IT2Antecedents, IT2FNN, it2_gaussian_mf, firing_interval, km_type_reduce, TypeReduced,
    paper_networks, IT2FNNLaw (control law (24) + adaptive law (27)), it2fnn_lyapunov (28)

RBF neural-network disturbance observer (spherical-UAV study, eqs. (10)–(40); docs/studies/spherical_uav_nndob.md)
    RBFLayer, NNDOB, NLMIMONNDOB, right_inverse, nndob_lyapunov (V₂, eq. (21)),
    nndob_lyapunov_rate

Razinkova adaptive terms and the choice of γ (Crazyflie study, eqs. (11)–(14); docs/studies/crazyflie_wind_and_rotor_failure.md)
    RazinkovaTerms, AxisLoop, razinkova_axis_matrix, gamma_stability_region, analyse_gamma,
    GammaAnalysis, PAPER_GAMMAS

Examples
--------
The Razinkova terms' γ with an ideal inner loop: Routh–Hurwitz gives 0 < γ < k_p k_d.

>>> from workbench import adaptive
>>> adaptive.gamma_stability_region(adaptive.AxisLoop(kp=4.0, kd=3.0))
[(0.0, 12.0)]
"""

from ._projection import project_ball, projection_step  # projection onto ‖w‖ ≤ M
from ._it2fnn import (  # IT2 fuzzy-neural network and its projected adaptive law
    PAPER_CHANNELS,
    IT2Antecedents,
    IT2FNN,
    IT2FNNLaw,
    TypeReduced,
    firing_interval,
    it2_gaussian_mf,
    it2fnn_lyapunov,
    km_type_reduce,
    paper_networks,
)
from ._nndob import (  # RBF-NN disturbance observer, single integrator and NL-MIMO
    NLMIMONNDOB,
    NNDOB,
    RBFLayer,
    nndob_lyapunov,
    nndob_lyapunov_rate,
    right_inverse,
)
from ._razinkova import (  # Razinkova integral terms and the principled γ
    PAPER_GAMMAS,
    AxisLoop,
    GammaAnalysis,
    RazinkovaTerms,
    analyse_gamma,
    gamma_stability_region,
    razinkova_axis_matrix,
)

__all__ = [
    "project_ball",
    "projection_step",
    "PAPER_CHANNELS",
    "IT2Antecedents",
    "IT2FNN",
    "IT2FNNLaw",
    "TypeReduced",
    "firing_interval",
    "it2_gaussian_mf",
    "it2fnn_lyapunov",
    "km_type_reduce",
    "paper_networks",
    "NLMIMONNDOB",
    "NNDOB",
    "RBFLayer",
    "nndob_lyapunov",
    "nndob_lyapunov_rate",
    "right_inverse",
    "PAPER_GAMMAS",
    "AxisLoop",
    "GammaAnalysis",
    "RazinkovaTerms",
    "analyse_gamma",
    "gamma_stability_region",
    "razinkova_axis_matrix",
]
