"""Moving a tool over several simulation steps, the physics running (a ``ToolSweep`` hook)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..physics.hooks import SimulationHook
from ..system import rotation_matrix
from .base import _vec3, install
from .clamp import Clamp
from .push import PushSphere


@dataclass(eq=False)
class ToolSweep(SimulationHook):
    """Hook moving a tool from its position to ``end`` over ``steps`` simulation steps.

    Each step (``Stage.EDIT``: before the force hooks and the forces), the tool advances
    by (end - start) / steps and acts;
    what it touches is heated. For a clamp, ``turn`` (axis, total degrees) turns it too.
    The hook removes itself once done.
    """

    tool: object
    end: np.ndarray
    steps: int
    turn: tuple | None = None
    done: int = 0
    touched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    _start: np.ndarray | None = None

    def __post_init__(self):
        self.end = _vec3("sweep end", self.end)
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) \
                or self.steps < 1:
            raise ValidationError(f"a sweep needs a whole number of steps >= 1, got {self.steps!r}")
        self._start = np.array(self.tool.center, dtype=np.float64)

    def __call__(self, sim) -> None:
        if self.done >= self.steps:
            if self in sim.hooks:
                sim.hooks.remove(self)
            return
        self.done += 1
        frac = self.done / self.steps
        to = self._start + (self.end - self._start) * frac
        tool = self.tool
        if isinstance(tool, Clamp):
            rot = None
            if self.turn is not None:
                rot = rotation_matrix(self.turn[0], float(self.turn[1]) * frac)
            m = tool.move_to(sim, to, rot)
        elif isinstance(tool, PushSphere):
            m = tool.move_to(sim, to)
        else:
            tool.center = to
            m = tool.apply(sim, self.end - self._start)
        n = sim.system.n
        t = np.zeros(n, dtype=bool)
        t[: min(n, self.touched.size)] = self.touched[:n]
        t[: m.size] |= m
        self.touched = t


def sweep(sim, tool, to, steps: int, freeze_rest: bool = True, turn=None,
          hold: bool = True) -> np.ndarray:
    """Move a tool to ``to`` over ``steps`` simulation steps, the physics running.

    Args:
        sim: the Simulation.
        tool: SelectSphere, PushSphere (push or grow) or a grabbed Clamp.
        to: (3,) end position of the tool's center.
        steps: simulation steps the move takes (>= 1).
        freeze_rest: cool every particle first, so only what the tool touches (plus
            its neighbors) moves (§6.2).
        turn: for a clamp, (axis (3,), degrees) turned over the sweep.
        hold: a push / grow sphere acts once more after the last step (it is still
            there), so the surface is left on it rather than one physics step off.

    Returns:
        (N,) bool mask of the particles the tool touched.
    """
    hook = ToolSweep(tool, to, steps, turn)
    if isinstance(tool, PushSphere):  # the bounds hold for the whole sweep, not per step
        tool.check_shell()
        tool.substeps(sim.system, hook.end)
    if freeze_rest:
        sim.cool()
    if isinstance(tool, Clamp):
        sim.system.active[tool.indices] = False
    install(sim, hook)
    try:
        sim.step(int(steps))
    finally:
        if hook in sim.hooks:
            sim.hooks.remove(hook)
    if hold and isinstance(tool, PushSphere):
        tool.apply(sim.system, hook.end - hook._start)
    return hook.touched
