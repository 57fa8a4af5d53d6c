"""Simulation hooks with declared stages (surfels.physics.hooks): a step runs the EDIT
hooks, then the FORCE hooks, each in the order added; deletions and pair exclusions go
through the declared methods, not attributes looked up by name."""

from __future__ import annotations

import numpy as np
import pytest

import surfels
from surfels.physics.hooks import SimulationHook, Stage, ordered, pair_filter, stage_of


class Recorder(SimulationHook):
    def __init__(self, name, log, stage=Stage.EDIT, grow_by=0, force=None):
        self.name, self.log, self.grow_by, self.force = name, log, grow_by, force
        self.stage = stage
        self.kept = None

    def __call__(self, sim):
        self.log.append((self.name, sim.system.n))
        if self.grow_by:
            sim.system.extend(surfels.ParticleSystem(
                sim.system.positions[:self.grow_by] + 5.0, sim.system.normals[:self.grow_by]))
        if self.force is not None:
            f = np.zeros((sim.system.n, 3))
            f[:, 2] = self.force
            sim.add_force(f)

    def on_remove(self, keep):
        self.kept = keep.copy()


def test_a_step_runs_edit_hooks_then_force_hooks_in_the_order_added():
    s = surfels.plane(3, 3)
    sim = surfels.Simulation(s)
    log: list = []
    push = Recorder("push", log, Stage.FORCE, force=0.5)
    sim.add_hook(push)                                    # added first ...
    sim.add_hook(Recorder("grow", log, grow_by=2))
    sim.hooks.append(lambda sim: log.append(("plain", sim.system.n)))   # a plain callable
    sim.add_hook(Recorder("late force", log, Stage.FORCE))
    sim.step(1)
    # ... but runs after the particle set is final, and sizes its force to it
    assert log == [("grow", 9), ("plain", 11), ("push", 11), ("late force", 11)]
    assert s.n == 11


def test_a_force_hook_listed_before_an_edit_hook_still_fits_the_step():
    """Listed in the wrong order (the force hook first), the force still covers the
    particles the edit hook added: before the stages this stopped with 'a hook removed
    particles' or left the new particles unforced."""
    s = surfels.plane(3, 3)
    sim = surfels.Simulation(s)
    sim.dynamics = False
    log: list = []
    sim.hooks[:] = [Recorder("force", log, Stage.FORCE, force=1.0),
                    Recorder("edit", log, grow_by=3)]
    sim.step(1)
    assert s.n == 12 and np.all(s.velocities[9:, 2] > 0)   # the new ones were pushed too


def test_removed_tells_the_hooks_that_follow_the_particle_set():
    s = surfels.plane(3, 3)
    sim = surfels.Simulation(s)
    rec = Recorder("r", [])
    sim.add_hook(rec)
    sim.add_hook(lambda sim: None)       # a plain hook holds nothing: nothing to tell
    s.selected[[1, 4]] = True
    surfels.delete_selection(sim)
    assert rec.kept.tolist() == [k not in (1, 4) for k in range(9)]


def test_pair_filter_joins_every_hooks_exclusions():
    class Forbid(SimulationHook):
        def __init__(self, bad):
            self.bad = bad

        def __call__(self, sim):
            pass

        def excluded(self, pairs):
            return np.isin(pairs[:, 0], self.bad)

    assert pair_filter([Recorder("r", []), lambda sim: None]) is None
    f = pair_filter([Forbid([0]), Recorder("r", []), Forbid([2])])
    pairs = np.array([[0, 1], [1, 2], [2, 3]])
    assert f(pairs).tolist() == [True, False, True]


def test_add_hook_refuses_a_non_callable_and_adds_once():
    sim = surfels.Simulation(surfels.plane(2, 2))
    with pytest.raises(surfels.ValidationError, match="callable"):
        sim.add_hook(3)
    rec = Recorder("r", [])
    sim.add_hook(rec)
    sim.add_hook(rec)
    assert sim.hooks == [rec]


def test_the_old_adds_force_flag_still_orders_but_warns():
    class Old:
        adds_force = True

        def __call__(self, sim):
            pass

    old, plain = Old(), (lambda sim: None)
    with pytest.warns(DeprecationWarning, match="adds_force is deprecated"):
        assert stage_of(old) is Stage.FORCE
    with pytest.warns(DeprecationWarning):
        assert ordered([old, plain]) == [plain, old]
