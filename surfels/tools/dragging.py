"""The drag (thesis §6.1.2, mouse drag): a constant external force on chosen particles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..physics.hooks import SimulationHook, Stage
from .base import _vec3, install, touch


@dataclass(eq=False)
class Drag(SimulationHook):
    """Hook pushing the given particles with a constant external force (mouse drag, §6.1.2);
    ``Stage.FORCE``: it runs after the hooks that edit the particle set.

    Attributes:
        force: (3,) force on each particle (``Simulation.add_force`` units).
        indices: (K,) the dragged particles.
        steps: how many steps it acts (None: until removed).
    """

    force: np.ndarray
    indices: np.ndarray
    steps: int | None = None
    done: int = 0
    stage = Stage.FORCE

    def __post_init__(self):
        self.force = _vec3("drag force", self.force)
        self.indices = np.asarray(self.indices, dtype=np.int64).reshape(-1)

    def __call__(self, sim) -> None:
        if self.steps is not None and self.done >= self.steps:
            if self in sim.hooks:
                sim.hooks.remove(self)
            return
        self.done += 1
        n = sim.system.n
        idx = self.indices[self.indices < n]
        if idx.size == 0:
            return
        f = np.zeros((n, 3))
        f[idx] = self.force
        sim.add_force(f)

    def on_remove(self, keep: np.ndarray) -> None:
        """Follow a deletion: drop removed particles, renumber the rest."""
        keep = np.asarray(keep, dtype=bool)
        new_index = np.cumsum(keep) - 1
        ok = self.indices < keep.size
        idx = self.indices[ok]
        self.indices = new_index[idx[keep[idx]]]


def drag(sim, force, mask=None, steps: int | None = None) -> Drag:
    """Drag particles (the selected ones by default) with ``force``; heats them.

    Returns:
        The installed ``Drag`` hook (remove it from ``sim.hooks`` to stop, or give ``steps``).
    """
    s = sim.system
    idx = np.flatnonzero(s.selected) if mask is None else s._index(mask)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer))
                              or steps < 1):
        raise ValidationError(f"drag steps must be a whole number >= 1, got {steps!r}")
    hook = Drag(force, idx, steps)
    if idx.size:
        touch(sim, idx)
    install(sim, hook)
    return hook
