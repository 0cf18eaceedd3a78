import numpy as np
import pytest

from workbench.dynamics import Model
from workbench.vehicles import load


@pytest.fixture(scope="session")
def cf():
    return load("crazyflie21")


@pytest.fixture(scope="session")
def cf_model(cf):
    return Model(cf)


class OpenLoop:
    """Protocol controller returning ``fn(t, n)`` (N, nu); records every call."""

    def __init__(self, fn, rate_hz=500.0):
        self.fn = fn
        self.rate_hz = rate_hz
        self.calls = []
        self.ys = []
        self.at_rate_calls = []

    def reset(self, n):
        self.n = n
        self.calls = []
        self.ys = []

    def update(self, t, y, ref):
        self.calls.append(t)
        self.ys.append(np.array(y))
        return np.asarray(self.fn(t, self.n), dtype=float)

    def at_rate(self, hz):
        self.at_rate_calls.append(hz)
        c = OpenLoop(self.fn, hz)
        c.at_rate_calls = self.at_rate_calls
        self.copy = c
        return c


@pytest.fixture
def open_loop():
    return OpenLoop
