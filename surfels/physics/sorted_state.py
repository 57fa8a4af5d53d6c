"""The particle state copied into the neighbor list's cell order (thesis §5.5).

The neighbor list sorts particles by cell so that the force kernel reads neighbors that
sit together in memory. For a run of steps that no hook watches, ``Simulation.step``
goes one step further and keeps the whole state in that order: gathered once, stepped
in place, reordered when the list is rebuilt, and written back to the system at the
end. Every array of a step is then read and written in order; in the particles' own
order each step would gather and scatter 100 MB at random for 100k particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import twin
from ..system import ParticleSystem
from .potentials import _pack


@dataclass
class SortedState:
    """Particles in sorted slots, in simulation units (see ``Simulation``).

    Attributes:
        pk: (N, 8) x y z nx ny nz size oriented(0/1), the rows the force kernel reads.
        vk: (N, 6) velocities of positions (0-2) and of normals (3-5).
        act: (N,) bool active flags.
        ref: (N, 3) positions at the last neighbor-list build.
        spare: buffers shaped as (pk, vk, act) that ``reorder`` writes into and swaps
            with (a fresh 10 MB per rebuild would cost page faults).
    """

    pk: np.ndarray
    vk: np.ndarray
    act: np.ndarray
    ref: np.ndarray
    spare: tuple | None = None

    @classmethod
    def gather(cls, system: ParticleSystem, unit: float, perm: np.ndarray,
               reference: np.ndarray) -> "SortedState":
        """Copy ``system`` into the slots of ``perm`` (slot q holds particle perm[q]).

        Args:
            system: the particles, in the user's units.
            unit: the length unit of the simulation (positions are divided by it).
            perm: (N,) the neighbor list's slot order.
            reference: (N, 3) the list's build positions, in the particles' order.
        """
        s = system
        pos, vel, sz = (s.positions, s.velocities, s.sizes) if unit == 1.0 else \
            (s.positions / unit, s.velocities / unit, s.sizes / unit)
        pk = np.empty((s.n, 8))
        _pack(perm, pos, s.normals, sz, s.oriented, pk)
        vk = np.empty((s.n, 6))
        vk[:, :3] = vel[perm]
        vk[:, 3:] = s.normal_velocities[perm]
        return cls(pk, vk, s.active[perm], reference[perm])

    def reorder(self, order: np.ndarray) -> None:
        """Move to new slots: new slot q takes what old slot order[q] held."""
        if self.spare is None:
            self.spare = (np.empty_like(self.pk), np.empty_like(self.vk), np.empty_like(self.act))
        pk, vk, act = self.spare
        _take_rows(order, self.pk, self.vk, self.act, pk, vk, act, self.ref)
        self.spare = (self.pk, self.vk, self.act)
        self.pk, self.vk, self.act = pk, vk, act

    def positions_into(self, perm: np.ndarray, out: np.ndarray) -> None:
        """out[perm[q]] = the position of slot q (simulation units)."""
        _scatter_positions(perm, self.pk, out)

    def write_back(self, system: ParticleSystem, unit: float, perm: np.ndarray) -> None:
        """Store positions, normals and both velocities into ``system`` (user units)."""
        s = system
        s.positions[perm] = self.pk[:, :3] if unit == 1.0 else self.pk[:, :3] * unit
        s.normals[perm] = self.pk[:, 3:6]
        s.velocities[perm] = self.vk[:, :3] if unit == 1.0 else self.vk[:, :3] * unit
        s.normal_velocities[perm] = self.vk[:, 3:]


@twin(size=lambda order, *_: order.shape[0], cache=True)
def _take_rows(order, pk, vk, act, pk2, vk2, act2, ref2):
    """Row q of pk2, vk2, act2 = row order[q] of pk, vk, act; ref2 = the positions of pk2."""
    for q in prange(order.shape[0]):
        o = order[q]
        for a in range(8):
            pk2[q, a] = pk[o, a]
        for a in range(6):
            vk2[q, a] = vk[o, a]
        act2[q] = act[o]
        for a in range(3):
            ref2[q, a] = pk[o, a]


@twin(size=lambda perm, pk, out: perm.shape[0], cache=True)
def _scatter_positions(perm, pk, out):
    for q in prange(perm.shape[0]):
        for a in range(3):
            out[perm[q], a] = pk[q, a]
