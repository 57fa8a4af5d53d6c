"""The ``surfels`` command (typer). Each group of subcommands lives in its own module
here and registers itself on ``app`` when imported below.

Conventions every command follows (README "Command line"):
- ``-h`` / ``--help`` on every command, ``surfels --version``; flags are shown as flags
  and defaults as ``[default: ...]`` (click's plain help, wrapped to the terminal);
- long commands show progress bars on stderr and take ``--quiet`` / ``-q``;
- a failure prints ONE line on stderr, ``error: ...``, and the exit status says what
  kind: 0 success, 1 failure (bad input file, disk full, ...: ``EXIT_FAILURE``), 2 usage
  error (unknown option, malformed value: ``EXIT_USAGE``), 3 a morph that stopped at
  ``--max-iterations`` without converging (``EXIT_NOT_CONVERGED``), 130 interrupted.
  A bug also prints one line ("internal error ... please report it") and exits 1.
"""

from .main import (EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_USAGE,  # noqa: F401
                   SurfelsCommand, SurfelsGroup, _error_code, _fail, app, one_line)

# subcommand modules: one import line each
from . import bench  # noqa: F401
from . import sample  # noqa: F401
from . import run  # noqa: F401
from . import info  # noqa: F401
from . import mesh  # noqa: F401
from . import render  # noqa: F401
from . import morph  # noqa: F401
from . import demo  # noqa: F401
from . import ui  # noqa: F401
from . import batch  # noqa: F401
