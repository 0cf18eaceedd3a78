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
    F_prev, has_prev)`` (:class:`~workbench.controllers.RotorFailureController`); ``out`` is
    a new array each update.
``"cascaded_pd"``
    ``cascaded_pd_kernel(y, ref, nref, out, *const)`` with ``state = (ref, nref, out)``
    (:class:`~workbench.controllers.CascadedPD`); ``out`` is the controller's own buffer,
    rewritten each update, as :meth:`~workbench.controllers.CascadedPD.update` returns it.

A subclass that overrides ``update`` gets no compiled update (its own ``update`` is called).
"""

from __future__ import annotations

from ._compiled import CompiledUpdate
from ._rotor_failure_kernel import rotor_failure_kernel
from .pd import _pd_kernel as cascaded_pd_kernel

__all__ = ["CompiledUpdate", "KERNELS", "rotor_failure_kernel", "cascaded_pd_kernel"]

#: the kernels a :class:`CompiledUpdate` may name, with the calling convention above
KERNELS = {"rotor_failure": rotor_failure_kernel, "cascaded_pd": cascaded_pd_kernel}
