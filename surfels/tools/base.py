"""What every modeling tool shares: argument checks, heating what a tool touches, and
``install`` (a hook added once; its stage says when it runs, ``surfels.physics.hooks``)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ValidationError
from ..system import COORDINATE_LIMIT, ParticleSystem
from ..validate import vec3


def _vec3(name: str, value) -> np.ndarray:
    """Three finite numbers within the coordinate limit (``surfels.validate.vec3``)."""
    return vec3(name, value, COORDINATE_LIMIT)


def _positive(name: str, value, limit: float = COORDINATE_LIMIT) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be a number, got {value!r}") from exc
    if not (math.isfinite(v) and 0 < v <= limit):
        raise ValidationError(f"{name} must be > 0 and at most {limit:g}, got {value!r}")
    return v


def _system_of(target) -> ParticleSystem:
    return target if isinstance(target, ParticleSystem) else target.system


def touch(target, mask, spread: float | None = None) -> np.ndarray:
    """Heat the touched particles and their neighbors within spread x r (§5.2's end).

    Args:
        target: a Simulation (uses ``sim.heat``) or a ParticleSystem.
        mask: (N,) bool or indices of the touched particles.
        spread: neighbor radius in natural spacings (default ``params.heat_radius``, or
            2.0 for a bare system).

    Returns:
        (N,) bool mask of the particles heated.
    """
    if isinstance(target, ParticleSystem):
        from ..physics.simulation import heat

        return heat(target, mask, 2.0 if spread is None else spread)
    return target.heat(mask, spread)


def install(sim, hook) -> None:
    """Add ``hook`` to ``sim.hooks`` once (``Simulation.add_hook``): a step runs the
    particle-editing hooks, then the force-adding ones (``surfels.physics.hooks``)."""
    sim.add_hook(hook)
