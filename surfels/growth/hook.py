"""The ``Interpolation`` Simulation hook: runs stretching and growing while animating
(the thesis' INTERPOLATION GROW / STRETCH MOPS_ON)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..physics.hooks import SimulationHook, pair_filter
from ..system import ParticleSystem
from .defaults import (GROW_CLEARANCE, GROW_MAX_NOISE, GROW_MIN_OPENING, GROW_MIN_SUPPORT,
                       STRETCH_CLEARANCE, STRETCH_LOWER, STRETCH_MAX_ANGLE, STRETCH_MAX_CROWD,
                       STRETCH_MAX_TILT, STRETCH_UPPER)
from .growing import _check_grow_guards, grow, growth_region
from .stretching import _check_stretch, stretch


@dataclass(eq=False)
class Interpolation(SimulationHook):
    """Simulation hook running the particle-creation heuristics during ANIMATE (§6.1.1).

    Add it with ``sim.add_hook`` (``Stage.EDIT``: it creates particles, so it runs before
    the hooks that add forces); toggle ``stretch`` / ``grow`` at any time (the script's
    ``INTERPOLATION STRETCH|GROW MOPS_ON|MOPS_OFF``). The pairs the other hooks exclude
    (``SimulationHook.excluded``: a knife's cuts) are respected: stretching never
    bridges them.

    Attributes:
        stretch: run the stretching pass.
        grow: run the growing pass around the selected particles.
        grow_size: uniform growth size, or None for the parents' sizes.
        grow_select_new: new grown particles join the selection, so the growth
            spreads from pass to pass (§5.6.1: they grow in turn while the area is
            sparse) until no slot is free; within ``grow_within``.
        grow_within: (center, radius) ball bounding the growth, or None: the
            ``growth_region`` of the selection the user made (taken when the hook first
            sees that selection and kept while only its own passes change it; an open
            sheet's rim is sparse forever, so spreading growth always has a bound).
        every: run at the steps whose ``sim.iteration`` is a multiple of this (1 = each
            step, as in the thesis).
        created: particles created so far by this hook.
    """

    stretch: bool = False
    grow: bool = False
    grow_size: float | None = None
    grow_select_new: bool = True
    grow_within: tuple | None = None
    every: int = 1
    lower: float = STRETCH_LOWER
    upper: float = STRETCH_UPPER
    max_angle: float = STRETCH_MAX_ANGLE
    max_tilt: float | None = STRETCH_MAX_TILT
    max_crowd: int | None = STRETCH_MAX_CROWD
    clearance: float = STRETCH_CLEARANCE
    grow_clearance: float = GROW_CLEARANCE
    grow_min_opening: float | None = GROW_MIN_OPENING
    grow_max_noise: float | None = GROW_MAX_NOISE
    grow_min_support: int = GROW_MIN_SUPPORT
    seed: int = 0
    created: int = 0
    _rng: np.random.Generator | None = field(default=None, repr=False)
    _region: tuple | None = field(default=None, repr=False)
    _grown_selection: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if not (isinstance(self.every, (int, np.integer)) and self.every >= 1):
            raise ValidationError(f"Interpolation.every must be an integer >= 1, got {self.every!r}")
        _check_stretch(self.lower, self.upper, self.max_angle, self.clearance)
        if self.grow_size is not None and not (np.isfinite(self.grow_size) and self.grow_size > 0):
            raise ValidationError(f"Interpolation.grow_size must be > 0, got {self.grow_size!r}")
        _check_grow_guards(self.max_angle, self.max_tilt, self.max_crowd, self.grow_min_opening,
                           self.grow_max_noise, self.grow_min_support)

    def __call__(self, sim) -> None:
        if sim.iteration % self.every or not (self.stretch or self.grow):
            return
        s = sim.system
        if self.stretch:
            self.created += stretch(s, self.lower, self.upper, self.max_angle, self.clearance,
                                    exclude=pair_filter(sim.hooks), max_tilt=self.max_tilt,
                                    max_crowd=self.max_crowd).size
        if self.grow:
            if self._rng is None:
                self._rng = np.random.default_rng(self.seed)
            within = self.grow_within
            if self.grow_select_new and within is None:
                within = self._region_of(s)
            self.created += grow(s, None, self.grow_size, self.grow_clearance,
                                 self.grow_select_new, within, self._rng, True,
                                 self.max_angle, self.max_tilt, self.max_crowd,
                                 self.grow_min_opening, self.grow_max_noise,
                                 self.grow_min_support).size
            if self.grow_select_new:
                self._grown_selection = s.selected.copy()

    def _region_of(self, system: ParticleSystem):
        """The growth region: kept while the selection is the one this hook's passes left."""
        last = self._grown_selection
        if (self._region is None or last is None or system.n < last.size
                or not np.array_equal(system.selected[:last.size], last)
                or system.selected[last.size:].any()):
            self._region = growth_region(system, self.grow_size)
        return self._region

    def on_remove(self, keep: np.ndarray) -> None:
        """Follow a deletion (``surfels.edit``): the selection this hook left, renumbered."""
        keep = np.asarray(keep, dtype=bool)
        if self._grown_selection is not None and keep.shape[0] == self._grown_selection.size:
            self._grown_selection = self._grown_selection[keep]


def interpolation_hook(stretch: bool = False, grow: bool = False, **options) -> Interpolation:
    """A new ``Interpolation`` hook (see its attributes for the options)."""
    return Interpolation(stretch=stretch, grow=grow, **options)


def interpolation_of(sim, create: bool = True) -> Interpolation | None:
    """The ``Interpolation`` hook of ``sim`` (appended, both heuristics off, when absent)."""
    for h in sim.hooks:
        if isinstance(h, Interpolation):
            return h
    if not create:
        return None
    h = Interpolation()
    sim.add_hook(h)  # an EDIT hook: a step runs it before the force hooks
    return h


def sync_interpolation(sim, grow: bool, stretch: bool, **options) -> Interpolation:
    """Make ``sim``'s Interpolation hook match the INTERPOLATION toggles (for Session).

    Args:
        sim: the Simulation.
        grow, stretch: the toggles.
        **options: other ``Interpolation`` attributes to set (grow_size, grow_within, ...).
    """
    h = interpolation_of(sim)
    h.grow, h.stretch = bool(grow), bool(stretch)
    for k, v in options.items():
        if not hasattr(h, k) or k.startswith("_"):
            raise ValidationError(f"unknown Interpolation option {k!r}")
        setattr(h, k, v)
    return h
