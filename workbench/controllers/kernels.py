"""Compiled controller updates the simulator can run inside its own compiled loop.

A controller whose update is a numba kernel may offer ``compiled_update(ref)``, returning a
:class:`CompiledUpdate`: the kernel's name (a key of :data:`KERNELS`), the arrays it reads
and updates in place for the current flight, and its constant arguments. The simulator then
runs many events (sensors, the update, clipping, logging, RK4 steps) in one compiled call
instead of one Python round trip per event, with the same arithmetic (``workbench.sim``
compares both paths bit for bit). A controller without the method, or returning None, is
called through ``update`` as always.

Kernel calling conventions (``out`` (N, nu) is written):

``"rotor_failure"``
    ``rotor_failure_kernel(y, *state, out, *const)`` with ``state = (r3, z_ref, xk, zint,
    F_prev, has_prev)`` (:class:`~workbench.controllers.RotorFailureController`).
"""

from __future__ import annotations

from typing import NamedTuple

from ._rotor_failure_kernel import rotor_failure_kernel

__all__ = ["CompiledUpdate", "KERNELS", "rotor_failure_kernel"]

#: the kernels a :class:`CompiledUpdate` may name, with the calling convention above
KERNELS = {"rotor_failure": rotor_failure_kernel}


class CompiledUpdate(NamedTuple):
    """A controller's update as a compiled kernel, for the flight under way."""

    #: key of :data:`KERNELS`
    kernel: str
    #: arrays (and flags) read and updated in place, in the kernel's order
    state: tuple
    #: constant arguments after ``out``, in the kernel's order
    const: tuple
    #: number of inputs the update writes (columns of ``out``)
    nu: int
