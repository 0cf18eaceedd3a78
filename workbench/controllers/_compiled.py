"""The record a controller's ``compiled_update`` returns (:mod:`workbench.controllers.kernels`)."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["CompiledUpdate"]


class CompiledUpdate(NamedTuple):
    """A controller's update as a compiled kernel, for the flight under way."""

    #: key of :data:`workbench.controllers.kernels.KERNELS`
    kernel: str
    #: arrays (and flags) read and updated in place, in the kernel's order
    state: tuple
    #: constant arguments after ``out``, in the kernel's order
    const: tuple
