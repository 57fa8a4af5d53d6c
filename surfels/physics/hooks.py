"""Simulation hooks with declared stages (README "Architecture": the run order of a step).

A hook is a callable ``hook(sim)`` in ``Simulation.hooks``, run at the start of every
step. What it does to the step is declared, not guessed:

- ``Stage.EDIT`` hooks run first, in the order they were added: they may add, remove,
  move, heat or cool particles (growth and stretching, clamps, tool sweeps, surface
  constraints, the morph's births and deaths). A plain function is an EDIT hook.
- ``Stage.FORCE`` hooks run next, in the order they were added, once the step's particle
  set is final: they add external forces for the step (``Simulation.add_force``: drags,
  the knife), sized to that set.

A hook that keeps per-particle state subclasses ``SimulationHook`` and overrides
``on_remove(keep)``: ``Simulation.removed(keep)`` (called by ``surfels.edit``'s delete)
tells every such hook which particles survived. A hook that forbids pairs to the growth
heuristics (the knife's severed pairs) overrides ``excluded(pairs)``.

``ordered`` is the one place the run order is written; ``Simulation.add_hook`` adds a
hook once (``surfels.tools.install`` is the same).
"""

from __future__ import annotations

import warnings
from enum import IntEnum
from typing import Callable, ClassVar, Iterable

import numpy as np


class Stage(IntEnum):
    """When a hook runs within a step: every EDIT hook, then every FORCE hook."""

    EDIT = 0
    """May change the particle set (add, remove, move, heat, cool)."""
    FORCE = 1
    """Adds external forces for the step; sees the step's final particle set."""


class SimulationHook:
    """Base of the hooks that declare their stage and follow the particle set.

    Subclasses implement ``__call__(sim)`` and set ``stage`` (default ``Stage.EDIT``);
    those holding particle indices override ``on_remove``, the knife ``excluded``.
    """

    stage: ClassVar[Stage] = Stage.EDIT

    def __call__(self, sim) -> None:  # pragma: no cover - every hook defines its own
        raise NotImplementedError

    def on_remove(self, keep: np.ndarray) -> None:
        """Particles were removed: ``keep`` is the (N_old,) bool mask of survivors, in
        the old numbering. The default holds no indices."""

    def excluded(self, pairs: np.ndarray) -> np.ndarray | None:
        """(M,) bool: which of the (M, 2) index ``pairs`` the growth heuristics must not
        bridge (``surfels.growth.stretch``'s ``exclude``), or None: none of them."""
        return None


def stage_of(hook) -> Stage:
    """The stage of ``hook``: its declared ``stage``; EDIT for a plain callable."""
    if isinstance(hook, SimulationHook):
        return hook.stage
    if getattr(hook, "adds_force", False):  # the duck-typed flag of surfels <= 0.9
        warnings.warn(f"{type(hook).__name__}.adds_force is deprecated: subclass "
                      "surfels.physics.hooks.SimulationHook with stage = Stage.FORCE",
                      DeprecationWarning, stacklevel=3)
        return Stage.FORCE
    return Stage.EDIT


def ordered(hooks: Iterable) -> list:
    """The hooks in the order a step runs them: every EDIT hook, then every FORCE hook,
    each stage in the order the hooks were added."""
    hooks = list(hooks)
    if len(hooks) < 2:
        return hooks
    return sorted(hooks, key=stage_of)  # stable: the order added within a stage


def removed(hooks: Iterable, keep: np.ndarray) -> None:
    """Tell every hook that follows the particle set which particles survived."""
    for hook in list(hooks):
        if isinstance(hook, SimulationHook):
            hook.on_remove(keep)


def pair_filter(hooks: Iterable) -> Callable[[np.ndarray], np.ndarray] | None:
    """``exclude(pairs) -> (M,) bool`` for the growth heuristics: the pairs some hook
    forbids (``SimulationHook.excluded``), or None when no hook forbids any."""
    filters = [h.excluded for h in hooks if isinstance(h, SimulationHook)
               and type(h).excluded is not SimulationHook.excluded]
    if not filters:
        return None

    def any_of(pairs: np.ndarray) -> np.ndarray:
        out = np.zeros(len(pairs), dtype=bool)
        for f in filters:
            mask = f(pairs)
            if mask is not None:
                out |= mask
        return out

    return any_of
