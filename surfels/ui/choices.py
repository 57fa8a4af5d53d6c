"""What the web UI's panels offer and how the page writes numbers into commands: shared
by ``app.py`` (which runs them) and ``panels.py`` (which shows them), so neither imports
the other for them."""

from __future__ import annotations

SPHERE_TOOLS = ("push sphere", "select sphere", "grow sphere", "clamp")
"""The tools that are a sphere the pointer drags (radius slider)."""
TOOLS = ("none",) + SPHERE_TOOLS + ("knife",)
"""Tools > Tool: the choices of the dropdown."""
COLOR_MODES = ("auto", "own", "system")
"""Rendering > Colors: the particles' own colors when they have some (auto), always the
own colors (grey without), or one color per system."""

#: Significant digits of the numbers the page writes into commands.
DIGITS = 6


def _round(x: float, digits: int = DIGITS) -> float:
    """``x`` to ``digits`` significant digits (never -0.0)."""
    x = float(f"{float(x):.{digits}g}")
    return 0.0 if x == 0 else x


def _fmt(x: float, digits: int = DIGITS) -> str:
    """A number as script text, rounded to ``digits`` significant digits ("1.5",
    "-0.25", "1e-05"; never "-0.0" or 17 digits)."""
    return f"{_round(x, digits):.{digits}g}"
