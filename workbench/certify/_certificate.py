"""What every certify result adds to :class:`workbench.results.Result` (``require()``), and
the threads the LMI solver may use (private)."""

from __future__ import annotations

import os

from ..errors import CertificateFailed
from ..parallel import env_threads
from ..results import Result

__all__ = ["Certificate", "solver_threads"]


def solver_threads() -> int:
    """Threads Clarabel may use for an LMI: ``$WORKBENCH_LMI_THREADS``, default 1.

    Clarabel's own default is one per core. The workbench's LMIs are small (the flagship's
    Lyapunov LMI is two 22 × 22 cones, its bounded-real LMI a 22 × 22 and a 28 × 28 one), and
    on them the parallel factorisation costs more than it saves: one thread solved the
    flagship's Lyapunov LMI in 0.23 s of CPU against 0.44 s with two (wall 0.23 against
    0.36 s), with the same iterates bit for bit (``benchmarks/bench_speed.py --cases
    certificates``). In a pipeline the certificates run beside the verification flights, which
    use the cores already. ``auto`` gives one per core; a count ≥ 1 sets it.

    Examples
    --------
    >>> solver_threads()
    1
    """
    if os.environ.get("WORKBENCH_LMI_THREADS", "").strip() == "":
        return 1
    return env_threads("WORKBENCH_LMI_THREADS", os.cpu_count() or 1)


class Certificate(Result):
    """A :class:`~workbench.results.Result` with ``verdict`` and ``explanation`` fields.

    Serialisation is the base class's; this only adds :meth:`require`.
    """

    def require(self):
        """Return ``self``, or raise :class:`~workbench.errors.CertificateFailed` with the
        explanation when the verdict does not hold."""
        if not self.verdict:
            raise CertificateFailed(f"{type(self).__name__}: {self.explanation}")
        return self
