"""The actuator model a design plant is put in series with: motor lag and sampling delay."""

from __future__ import annotations

import control as ct

__all__ = ["actuator_model"]


def actuator_model(n: int, tau_m: float, delay: float) -> ct.StateSpace:
    """(n × n) diagonal actuator model: motor lag times a first-order Padé delay per input.

    Parameters
    ----------
    n : int
        Number of plant inputs.
    tau_m : float
        Motor time constant, s; 0 leaves the lag out.
    delay : float
        Input delay, s, approximated by (1 − s·delay/2)/(1 + s·delay/2); 0 leaves it out.
        A controller at rate f with zero-order hold and one sample of computation delay
        is usually modelled with delay = 1.5/f.

    Returns
    -------
    StateSpace
        ``diag(1/(tau_m s + 1) · Padé₁(delay))``: unit DC gain, up to 2 n states.

    Examples
    --------
    >>> G = actuator_model(3, 0.0125, 0.003)
    >>> G.nstates, float(abs(G(0.0)[0, 0]))
    (6, 1.0)
    """
    lag = ct.tf([1.0], [1.0])
    if tau_m > 0:
        lag = lag * ct.tf([1.0], [float(tau_m), 1.0])
    if delay > 0:
        num, den = ct.pade(float(delay), 1)
        lag = lag * ct.tf(num, den)
    one = ct.ss(lag)
    return ct.append(*([one] * n)) if n > 1 else one
