"""Automatic particle creation: the growing and stretching heuristics (thesis §5.6).

Growing (§5.6.1): around each highlighted particle a, N = circumference(a) / diameter(g)
slots are placed every 360/N degrees in a's tangent plane at distance
rad(a) + rad(g) = r(s_a, s_g); a growth particle g is created in every slot that overlaps
no existing particle (nor one created earlier in the same pass). The growth size is
uniform (then only highlighted particles at least as large as g grow), or equal to each
parent's size.

Stretching (§5.6.2): among the active particles, two neighbors a, b whose gap d lies in
(lower, upper) x r(s_a, s_b) (1.8 and 2.5) and whose normals differ by less than 82 degrees
get a new particle at their midpoint, with the mean normal and the mean size, unless a
particle already lies within clearance x r (0.8) of the midpoint or among the
particles created in the same pass. The neighbor pairs and the clearance check both go
through the spatial hash (``neighbor_pairs``), so a pass is O(N).

Both are pure functions over a ParticleSystem that append particles in place and return
the new indices; ``Interpolation`` is the Simulation hook that runs them while animating
(the thesis' INTERPOLATION GROW / STRETCH MOPS_ON).

Files: ``growing`` (§5.6.1), ``stretching`` (§5.6.2), ``slots`` (where a new particle may
go, shared by both and the grow sphere), ``hook`` (``Interpolation``), ``defaults`` (the
thresholds); this package re-exports them.
"""

from __future__ import annotations

from ..surface_fit import (fit_patches, neighbourhood, patch_points,  # noqa: F401
                          tangent_frames)
from .defaults import (GROW_CLEARANCE, GROW_MAX_NOISE, GROW_MIN_OPENING,  # noqa: F401
                       GROW_MIN_SUPPORT, STRETCH_CLEARANCE, STRETCH_CROWD_REACH, STRETCH_LOWER,
                       STRETCH_MAX_ANGLE, STRETCH_MAX_CROWD, STRETCH_MAX_TILT, STRETCH_UPPER,
                       PairFilter)
from .growing import (COINCIDENT, grow, grow_slots, growth_region,  # noqa: F401
                      local_geometry)
from .hook import (Interpolation, interpolation_hook, interpolation_of,  # noqa: F401
                   sync_interpolation)
from .slots import crowding, free_slots  # noqa: F401
from .stretching import stretch, stretch_candidates, stretch_sites  # noqa: F401
