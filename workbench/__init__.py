"""workbench — control design for multirotor flight control with robust synthesis.

The table of contents, by pipeline stage, is filled in as the stages land.
"""

from . import errors  # the exception family and CLI exit codes

__version__ = "0.1.0"
