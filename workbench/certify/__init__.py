"""Certificates: LMIs (cvxpy + Clarabel) and trajectory checks for adaptive laws.

Every certificate returns a frozen result with its verdict, the certificate
matrices or key numbers, and a short human explanation.

Examples
--------
>>> import numpy as np
>>> from workbench import certify
>>> certify.lyapunov_certificate(np.diag([-1.0, -2.0])).verdict
True
"""

from . import lmi, trajectory  # submodules
from .lmi import (  # LMI certificates, cross-checked against Riccati/Hamiltonian answers
    BoundedRealCertificate,
    LyapunovCertificate,
    bounded_real_certificate,
    hamiltonian_norm_below,
    lyapunov_certificate,
)
from .trajectory import (  # trajectory checks: projection invariance, Lyapunov decrease ...
    LMIDecayCertificate,
    LyapunovDecrease,
    ProjectionInvariance,
    TrackingConvergence,
    lmi_decay_certificate,
    lyapunov_decrease,
    max_lmi_decay_rate,
    pd_integral_lmi,
    projection_invariance,
    tracking_convergence,
)

__all__ = [
    "lmi",
    "trajectory",
    "LyapunovCertificate",
    "BoundedRealCertificate",
    "lyapunov_certificate",
    "bounded_real_certificate",
    "hamiltonian_norm_below",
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
