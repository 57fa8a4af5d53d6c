"""The ``surfels`` command (typer). Each group of subcommands lives in its own module
here and registers itself on ``app`` when imported below."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="surfels",
    help="Topology-free 3D surface modeling and morphing with oriented particles.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# subcommand modules: one import line each
from . import bench  # noqa: E402,F401
from . import sample  # noqa: E402,F401
from . import run  # noqa: E402,F401
from . import mesh  # noqa: E402,F401
from . import render  # noqa: E402,F401
from . import morph  # noqa: E402,F401
from . import demo  # noqa: E402,F401
from . import ui  # noqa: E402,F401
