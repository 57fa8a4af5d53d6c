"""The select sphere (thesis §6.2): selects the particles whose centers fall inside it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..system import ParticleSystem
from .base import _positive, _system_of, _vec3


def inside_sphere(system: ParticleSystem, center, radius: float) -> np.ndarray:
    """(N,) bool: particle centers within ``radius`` of ``center``."""
    c = _vec3("sphere center", center)
    r = float(radius)
    if not (math.isfinite(r) and r >= 0):
        raise ValidationError(f"sphere radius must be finite and >= 0, got {radius!r}")
    return np.sum((system.positions - c) ** 2, axis=1) <= r * r


def select_sphere(system: ParticleSystem, center, radius: float, add: bool = True) -> np.ndarray:
    """Select the particles inside a sphere (§6.2's select sphere).

    Args:
        add: keep the current selection and add to it (the tool sweeping through the
            scene); False replaces it.

    Returns:
        (N,) bool mask of the particles inside.
    """
    inside = inside_sphere(system, center, radius)
    if add:
        system.selected |= inside
    else:
        system.selected[:] = inside
    return inside


@dataclass(eq=False)
class SelectSphere:
    """The select sphere: selects every particle it passes over."""

    center: np.ndarray
    radius: float

    def __post_init__(self):
        self.center = _vec3("select sphere center", self.center)
        self.radius = _positive("select sphere radius", self.radius)

    def apply(self, target, direction=None) -> np.ndarray:
        """Select what is inside now; returns the (N,) mask inside."""
        return select_sphere(_system_of(target), self.center, self.radius, add=True)
