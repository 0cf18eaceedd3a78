"""Every controller class in workbench.controllers implements workbench.protocols.Controller."""

import importlib
import inspect
import pkgutil

import control as ct
import numpy as np
import pytest

import workbench.controllers
from workbench.dynamics import Model
from workbench.protocols import Controller
from workbench.vehicles import load


def _controller_classes():
    """Classes defined in a workbench.controllers module that have reset() and update()."""
    found = []
    for info in pkgutil.iter_modules(workbench.controllers.__path__):
        mod = importlib.import_module(f"workbench.controllers.{info.name}")
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if (
                cls.__module__ == mod.__name__
                and not cls.__name__.startswith("_")  # private bases are not controllers
                and callable(getattr(cls, "update", None))
                and callable(getattr(cls, "reset", None))
            ):
                found.append(cls)
    return sorted(found, key=lambda c: c.__qualname__)


def _on_vehicle(cls, vehicle):
    return cls(vehicle), Model(vehicle).hover_state(2)


def _rotor_failure(cls):
    from workbench.linearize import rotor_failure_model

    rf = rotor_failure_model("bebop2", 1)
    c = cls(rf, ct.ss([], [], [], np.zeros((3, 3))), rate_hz=500.0)
    return c, np.repeat(rf.trim.state[None], 2, axis=0)


def _rotor_failure_position(cls):
    from workbench.controllers import RotorFailureController

    inner, x = _rotor_failure(RotorFailureController)
    return cls(inner, kp=1.0, kd=1.5, gamma=0.2), x


def _hover_loop(cls):
    mod = importlib.import_module(cls.__module__)
    v = load("crazyflie21")
    c = cls(v, mod.hover_loop_model(v), ct.ss([], [], [], np.zeros((4, 4))), rate_hz=500.0)
    return c, Model(v).hover_state(2)


def _octorotor(**gains):
    def make(cls):
        v = load("octorotor")
        return cls(v, **gains), Model(v).hover_state(2)

    return make


def _spherical(cls):
    v = load("spherical_uav")
    return cls(v), Model(v).hover_state(2)


# Classes whose constructor needs more than a vehicle; the others get load("crazyflie21").
FACTORIES = {
    "RotorFailureController": _rotor_failure,
    "RotorFailurePositionController": _rotor_failure_position,
    "HoverLoopController": _hover_loop,
    "AttitudePID": _octorotor(kp=(1.0, 1.0, 1.0), kd=(0.1, 0.1, 0.1), ki=(0.0, 0.0, 0.0)),
    "IT2FNNAttitude": _octorotor(k=1.0, Kd=(0.5, 0.5, 0.4), Lam=(5, 5, 2)),
    "SphericalAttitudeController": _spherical,
}


def build(cls):
    factory = FACTORIES.get(cls.__name__)
    return factory(cls) if factory else _on_vehicle(cls, load("crazyflie21"))


CLASSES = _controller_classes()


def test_the_known_controllers_are_found():
    names = {c.__name__ for c in CLASSES}
    assert {"CascadedPD", "AdaptivePD", "RotorFailureController"} <= names


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_controller_satisfies_the_protocol(cls):
    ctrl, x = build(cls)
    assert isinstance(ctrl, Controller)
    assert float(ctrl.rate_hz) > 0
    # what the simulator does with it: reset(n), then update(t, y (N, nx), ref) -> (N, nu)
    ctrl.reset(2)
    u = np.asarray(ctrl.update(0.0, x, None))
    nu = x.shape[1] - 13  # rotor speeds (and flaps) follow the 13 rigid-body states
    assert u.shape == (2, nu) and np.all(np.isfinite(u))


def test_protocol_is_structural_and_re_exported():
    import workbench.sim

    class NoRate:
        def reset(self, n):
            pass

        def update(self, t, y, ref):
            return y

    class Minimal(NoRate):
        rate_hz = 100.0

    assert not isinstance(NoRate(), Controller)
    assert isinstance(Minimal(), Controller)
    assert workbench.controllers.Controller is Controller is workbench.sim.Controller
