"""Controller kinds, one module each (discovered by :func:`workbench.pipeline.kinds`).

A module here defines the pydantic model of its ``[controllers.<name>]`` table, its
per-variant stages and the controller it flies, and calls
:func:`workbench.pipeline._kinds.register`.  Modules whose name starts with ``_``
are helpers, not kinds.
"""
