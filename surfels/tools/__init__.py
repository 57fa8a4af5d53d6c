"""The interactive modeling tools as an API (thesis §6.2, §6.1.2; Szeliski 92's knife).

Every tool is a small dataclass holding its state (where it is, what it holds) plus
functions over a ParticleSystem; a tool that moves over several simulation steps runs
as a Simulation hook (``sweep``). A tool heats what it touches plus the neighbors
within ``Params.heat_radius`` (§5.2's end, §6.2: "those particles and their neighbors
within some specified range are allowed to interact, while the remainder of the surface
remains static"); ``sweep(..., freeze_rest=True)`` first cools everything else, so a
gesture never disturbs detail it did not touch.

Tools:
    select sphere   selects the particles whose centers fall inside it.
    push sphere     particles inside it, in the hemisphere leading along its motion, are
                    put on its surface with its normal (§6.2).
    grow sphere     a push sphere that also fills the gaps opening on its surface with
                    particles of a given size, normals the sphere's (§6.2, figure 18).
    clamp           grabs the particles inside its volume and moves them rigidly (§6.2).
    knife           cuts along a swept segment: the two sides are pulled apart and never
                    attract again (a persistent ``Knife`` hook), so the rip does not heal.
    drag            an external force on the selected particles (§6.1.2, mouse drag).

One file per tool (``select``: the select sphere, ``push``: the push and grow spheres,
``clamp``, ``knife``, ``dragging``), ``sweeping`` for moves over several steps and ``base``
for what they share; this package re-exports them (no file is named like a function it
holds, so ``surfels.tools.drag`` is always the function). The Edit-menu operations
(``surfels.edit``) and the creation heuristics (``surfels.growth``) are re-exported here
too, so ``surfels.tools`` is the modeling API in one place (and ``surfels`` exports the
lot flat). Their script commands (PUSH_SPHERE,
CLAMP, ...) are application glue in ``surfels.script.handlers.tools``.

The tools that act every step are ``surfels.physics.hooks.SimulationHook``s with a
declared stage: the clamp and the sweeps edit the particle set (``Stage.EDIT``), the drag
and the knife add forces (``Stage.FORCE``, run after every EDIT hook, on the step's final
particle set); those holding particle indices follow a deletion in ``on_remove(keep)``
(``Simulation.removed``, called by ``surfels.edit``'s delete); the knife's ``excluded``
keeps the growth from bridging its cut.
"""

from __future__ import annotations

from ..edit import (cool_selection, delete_selection, heat_selection, highlight,  # noqa: F401
                    orient_selection, select_all, select_none, unorient_selection)
from ..growth import (Interpolation, free_slots, grow, growth_region,  # noqa: F401
                      interpolation_hook, interpolation_of, stretch, sync_interpolation)
from .base import install, touch  # noqa: F401
from .clamp import Clamp  # noqa: F401
from .dragging import Drag, drag  # noqa: F401
from .knife import Cut, Knife, cut, cut_sides, knife_of  # noqa: F401
from .push import (MAX_GROW_SHELL, MAX_SUBSTEPS, PushSphere, fill_sphere_gaps,  # noqa: F401
                   grow_sphere, push_sphere)
from .select import SelectSphere, inside_sphere, select_sphere  # noqa: F401
from .sweeping import ToolSweep, sweep  # noqa: F401
