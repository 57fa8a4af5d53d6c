"""The thresholds of the growing and stretching heuristics (thesis §5.6, and the guards
beyond it), shared by ``stretch``, ``grow`` and the ``Interpolation`` hook."""

from __future__ import annotations

from typing import Callable

import numpy as np


STRETCH_LOWER = 1.8
"""Stretch when the gap exceeds this x r(s_a, s_b) (§5.6.2, dist_lower)."""
STRETCH_UPPER = 2.5
"""... and is below this x r(s_a, s_b) (§5.6.2, dist_upper)."""
STRETCH_MAX_ANGLE = 82.0
"""Largest angle between the two normals, degrees (§5.6.2, the "critical" angle)."""
STRETCH_MAX_TILT = 30.0
"""The opening must lie within this many degrees of both tangent planes (beyond the thesis)."""
STRETCH_MAX_CROWD = 8
"""A new particle may have at most this many particles within 1.5 r (beyond the thesis)."""
STRETCH_CROWD_REACH = 1.5
STRETCH_CLEARANCE = 0.8
"""No particle may lie within this x r of the new particle (§5.6.2)."""
GROW_CLEARANCE = 0.9
"""A growth slot is taken when an existing particle lies within this x r(s_g, s_c)."""
GROW_MIN_OPENING = 100.0
"""A slot must see an opening of at least this many degrees between its neighbours within
1.5 r (beyond the thesis): a site inside a covered sheet sees 60°, a hole's next site 120°
or more, so a covered (or noisy) surface does not breed."""
GROW_MAX_NOISE = 0.15
"""A parent whose surface fit leaves its neighbours an RMS height residual above this
x r(s_a, s_a) is in a noisy area and does not grow (a settled sphere: 0.02, a settled
torus 8/3: 0.10 at most, positions jittered by 0.1 r: 0.08 median, by 0.2 r: 0.17)."""
GROW_MIN_SUPPORT = 2
"""The Interpolation hook grows only around particles with this many neighbours in their
surface fit (a stray particle thrown off a surface is no sparse area of it)."""

PairFilter = Callable[[np.ndarray], np.ndarray]
"""Maps (M, 2) index pairs to an (M,) bool mask of pairs that must not be bridged."""
