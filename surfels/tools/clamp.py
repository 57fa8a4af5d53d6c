"""The clamp (thesis §6.2): grabs the particles inside its sphere and moves them rigidly."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..physics.hooks import SimulationHook
from ..system import ParticleSystem
from .base import _positive, _system_of, _vec3, install, touch
from .select import inside_sphere


@dataclass(eq=False)
class Clamp(SimulationHook):
    """The clamp: grabs the particles inside its sphere and moves them rigidly (§6.2).

    Held particles are cooled (driven kinematically, the physics does not move them);
    their neighbors are heated when the clamp moves. ``release`` lets go and heats them.
    As a hook (``Stage.EDIT``) it puts them back where it holds them every step.

    Attributes:
        center: (3,) current center.
        radius: grab radius.
        indices: (K,) the held particles.
        offsets: (K, 3) their positions relative to the center at the grab.
        normals0: (K, 3) their normals at the grab.
        rotation: (3, 3) current rotation relative to the grab.
    """

    center: np.ndarray
    radius: float
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normals0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self):
        self.center = _vec3("clamp center", self.center)
        self.radius = _positive("clamp radius", self.radius)

    def grab(self, target) -> np.ndarray:
        """Hold the particles inside now; returns their indices.

        With a Simulation the clamp installs itself as a hook (it keeps its particles
        in place every step and follows deletions) until ``release``.
        """
        s = _system_of(target)
        if not isinstance(target, ParticleSystem):
            install(target, self)
        self.indices = np.flatnonzero(inside_sphere(s, self.center, self.radius))
        self.offsets = s.positions[self.indices] - self.center
        self.normals0 = s.normals[self.indices].copy()
        self.rotation = np.eye(3)
        s.active[self.indices] = False
        s.velocities[self.indices] = 0.0
        s.normal_velocities[self.indices] = 0.0
        return self.indices

    def place(self, target) -> None:
        """Put the held particles where the clamp says (rigid: p = c + R offset)."""
        s = _system_of(target)
        i = self.indices
        s.positions[i] = self.center + self.offsets @ self.rotation.T
        s.normals[i] = self.normals0 @ self.rotation.T
        s.velocities[i] = 0.0
        s.normal_velocities[i] = 0.0
        s.active[i] = False

    def move_to(self, target, to, rotation=None) -> np.ndarray:
        """Move (and optionally turn) the clamp; returns the (N,) bool mask of held particles.

        Args:
            to: (3,) new center.
            rotation: (3, 3) rotation relative to the grab, or None to keep the current.
        """
        self.center = _vec3("clamp target", to)
        if rotation is not None:
            rot = np.asarray(rotation, dtype=np.float64)
            if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
                raise ValidationError("clamp rotation must be a 3x3 rotation matrix")
            self.rotation = rot
        self.place(target)
        s = _system_of(target)
        mask = np.zeros(s.n, dtype=bool)
        mask[self.indices] = True
        if not isinstance(target, ParticleSystem) and self.indices.size:
            touch(target, mask)
            s.active[self.indices] = False
        return mask

    def apply(self, target, direction=None) -> np.ndarray:
        return self.move_to(target, self.center)

    def __call__(self, sim) -> None:
        """Hook: hold the particles where the clamp is."""
        if self.indices.size:
            self.place(sim)

    def release(self, target) -> None:
        """Let go: the held particles are heated and move with the physics again."""
        if not isinstance(target, ParticleSystem) and self in target.hooks:
            target.hooks.remove(self)
        if self.indices.size:
            touch(target, self.indices)
        self.indices = np.zeros(0, dtype=np.int64)
        self.offsets = np.zeros((0, 3))
        self.normals0 = np.zeros((0, 3))

    def on_remove(self, keep: np.ndarray) -> None:
        """Follow a deletion: drop removed particles, renumber the rest."""
        keep = np.asarray(keep, dtype=bool)
        new_index = np.cumsum(keep) - 1
        alive = keep[self.indices]
        self.indices = new_index[self.indices[alive]]
        self.offsets = self.offsets[alive]
        self.normals0 = self.normals0[alive]
