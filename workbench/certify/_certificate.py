"""What every certify result adds to :class:`workbench.results.Result`: ``require()`` (private)."""

from __future__ import annotations

from ..errors import CertificateFailed
from ..results import Result

__all__ = ["Certificate"]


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
