"""The Edit menu as functions (thesis §6.1.1, Appendix A's HIGHLIGHT and PARTICLE DELETE).

Each function takes a ParticleSystem or a Simulation (``target``) and acts on the
selected (highlighted) particles in place:

    heat_selection      activate them and their neighbors within a radius (§5.2's end)
    cool_selection      freeze them (they keep their place; velocities zeroed)
    delete_selection    remove them (hooks holding indices are told: ``Simulation.removed``)
    unorient_selection  only Lennard-Jones acts on them, e.g. to put a crease in (§6.1.1)
    orient_selection    the orientation potentials act on them again
    select_all / select_none
    highlight           select the particles within r of a point (HIGHLIGHT x y z SIZE = r)
"""

from __future__ import annotations

import numpy as np

from .errors import ValidationError
from .physics.simulation import Simulation
from .system import ParticleSystem


def _system(target) -> ParticleSystem:
    if isinstance(target, ParticleSystem):
        return target
    s = getattr(target, "system", None)
    if not isinstance(s, ParticleSystem):
        raise ValidationError(f"expected a ParticleSystem or a Simulation, got {type(target).__name__}")
    return s


def heat_selection(target, spread: float | None = None) -> np.ndarray:
    """Heat Selected: activate the selection plus neighbors within spread x r(s_a, s_b).

    Args:
        target: ParticleSystem or Simulation.
        spread: neighbor radius in natural spacings (default the Simulation's
            ``params.heat_radius``, or 2.0 for a bare system); 0 heats only the selection.

    Returns:
        (N,) bool mask of the particles heated.
    """
    s = _system(target)
    if spread is not None and not (np.isfinite(spread) and spread >= 0):
        raise ValidationError(f"heat spread must be finite and >= 0, got {spread!r}")
    if isinstance(target, ParticleSystem):
        from .physics.simulation import heat

        return heat(s, s.selected.copy(), 2.0 if spread is None else spread)
    return target.heat(s.selected.copy(), spread)


def cool_selection(target) -> int:
    """Cool Selected: the selected particles stop moving. Returns how many."""
    s = _system(target)
    idx = np.flatnonzero(s.selected)
    s.active[idx] = False
    s.velocities[idx] = 0.0
    s.normal_velocities[idx] = 0.0
    return int(idx.size)


def delete_selection(target) -> int:
    """Delete Selected: remove the selected particles. Returns how many.

    With a Simulation, its hooks are told which particles survive
    (``Simulation.removed``: the clamps', drags', knives' ``on_remove``) so their
    indices stay right.
    """
    s = _system(target)
    if not s.selected.any():
        return 0
    keep = ~s.selected
    n = int(s.selected.sum())
    s.remove(s.selected.copy())
    if isinstance(target, Simulation):
        target.removed(keep)
    return n


def unorient_selection(target) -> int:
    """Unorient Selected: only the distance potential acts on them. Returns how many."""
    s = _system(target)
    idx = np.flatnonzero(s.selected)
    s.oriented[idx] = False
    s.normal_velocities[idx] = 0.0
    return int(idx.size)


def orient_selection(target) -> int:
    """The orientation potentials act on the selected particles again. Returns how many."""
    s = _system(target)
    idx = np.flatnonzero(s.selected)
    s.oriented[idx] = True
    return int(idx.size)


def select_all(target) -> int:
    """Select All. Returns the number selected."""
    s = _system(target)
    s.selected[:] = True
    return s.n


def select_none(target) -> None:
    """Unselect All."""
    _system(target).selected[:] = False


def highlight(target, x, y=None, z=None, radius: float | None = None, add: bool = False) -> int:
    """HIGHLIGHT x y z SIZE = r: select the particles whose centers lie within r of a point.

    Call as ``highlight(s, x, y, z, r)`` or ``highlight(s, (x, y, z), radius=r)``.

    Args:
        add: add to the current selection instead of replacing it (the script's
            HIGHLIGHT replaces, like a click without shift).

    Returns:
        How many particles are selected afterwards.
    """
    s = _system(target)
    if y is None and z is None:
        point = np.asarray(x, dtype=np.float64).reshape(-1)
    else:
        point = np.asarray([x, y, z], dtype=np.float64)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValidationError(f"HIGHLIGHT point must be three finite numbers, got {point.tolist()}")
    if radius is None or not np.isfinite(radius) or radius < 0:
        raise ValidationError(f"HIGHLIGHT size must be finite and >= 0, got {radius!r}")
    inside = np.sum((s.positions - point) ** 2, axis=1) <= float(radius) ** 2
    if add:
        s.selected |= inside
    else:
        s.selected[:] = inside
    return int(s.selected.sum())
