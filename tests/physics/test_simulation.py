"""Settling, damping, active sets and robustness of the time loop."""

import numpy as np
import pytest

import surfels as sf
from surfels.params import Params

from mixed_sphere import jittered_mixed_sphere


def settle(system, steps, params=None):
    sim = sf.Simulation(system, params)
    sim.step(steps)
    return sim


@pytest.mark.parametrize("sizes", [(1.0, 1.0), (1.0, 3.0)])
def test_pair_settles_at_natural_spacing(sizes):
    pair = sf.ParticleSystem([[0, 0, 0], [1.3 * sf.natural_spacing(*sizes), 0, 0]],
                             [[0, 0, 1], [0, 0, 1]], sizes)
    settle(pair, 4000)
    d = np.linalg.norm(pair.positions[1] - pair.positions[0])
    assert d == pytest.approx(sf.natural_spacing(*sizes), rel=0.005)


def test_energy_never_increases_with_damping():
    rng = np.random.default_rng(4)
    s = sf.plane(8, 8)
    s.positions += rng.normal(0, 0.05, s.positions.shape)
    s.normals = sf.system.normalize_rows(s.normals + rng.normal(0, 0.3, s.normals.shape))
    sim = sf.Simulation(s)
    total = []
    for _ in range(300):
        sim.step(1)
        total.append(sim.energy() + sim.kinetic_energy())
    total = np.array(total)
    rise = np.diff(total)
    assert total[-1] < total[0]
    assert rise.max() <= 1e-9 * abs(total[0])


def test_settled_plane_stays_flat():
    p = sf.plane(20, 20)
    settle(p, 1500)
    spacing = sf.rest_spacing()
    assert np.abs(p.positions[:, 2]).max() < 0.02 * spacing
    np.testing.assert_allclose(p.normals[:, 2], 1.0, atol=1e-6)


def test_settled_sphere_keeps_its_radius():
    s = sf.sphere(10.0)
    settle(s, 1500)
    r = np.linalg.norm(s.positions - s.centroid, axis=1)
    assert r.mean() == pytest.approx(10.0, rel=0.01)
    assert r.std() < 0.05 * 10.0


def test_jittered_sphere_survives_10000_steps():
    s = sf.sphere(10.0)
    rng = np.random.default_rng(0)
    spacing = sf.rest_spacing()
    s.positions += rng.normal(0, 0.1 * spacing, s.positions.shape)
    sim = sf.Simulation(s)
    sim.step(10000)
    assert np.all(np.isfinite(s.positions)) and np.all(np.isfinite(s.normals))
    r = np.linalg.norm(s.positions - s.centroid, axis=1)
    assert np.abs(r - 10.0).max() < spacing


def test_only_active_particles_move_and_cool_freezes():
    p = sf.plane(10, 10)
    rng = np.random.default_rng(1)
    p.positions[:, 2] += rng.normal(0, 0.2, p.n)
    p.active[:] = False
    sim = sf.Simulation(p)
    hot = sim.heat(np.arange(5), spread=1.5)
    assert hot.sum() > 5
    before = p.positions.copy()
    sim.step(200)
    moved = np.any(p.positions != before, axis=1)
    assert np.array_equal(moved, hot)
    sim.cool()
    before = p.positions.copy()
    sim.step(50)
    assert np.array_equal(p.positions, before)


def test_dynamics_off_and_external_force():
    p = sf.plane(4, 4)
    sim = sf.Simulation(p)
    sim.dynamics = False
    p.positions[0, 2] += 0.5
    before = p.positions.copy()
    sim.step(10)
    assert np.array_equal(p.positions, before)
    push = np.zeros((p.n, 3))
    push[3, 0] = 1.0
    sim.add_force(push)
    sim.step(1)
    assert p.positions[3, 0] > before[3, 0]
    assert np.array_equal(np.delete(p.positions, 3, 0), np.delete(before, 3, 0))


def test_small_particles_behave_like_scaled_unit_particles():
    a = sf.plane(6, 6, size=1.0)
    b = sf.plane(6, 6, size=0.5)
    rng = np.random.default_rng(3)
    jitter = rng.normal(0, 0.1, a.positions.shape)
    a.positions += jitter
    b.positions += 0.5 * jitter
    settle(a, 200)
    settle(b, 200)
    np.testing.assert_allclose(b.positions, 0.5 * a.positions, atol=1e-9)


def test_hooks_run_every_step_and_particle_set_may_change():
    p = sf.plane(5, 5)
    sim = sf.Simulation(p)
    calls = []

    def hook(s):
        calls.append(s.iteration)
        if s.iteration == 3:
            s.system.add([[0.0, 0.0, 3.0]], [[0, 0, 1]])

    sim.hooks.append(hook)
    sim.step(6)
    assert calls == [0, 1, 2, 3, 4, 5] and p.n == 26


def test_bad_arguments():
    sim = sf.Simulation(sf.plane(2, 2))
    with pytest.raises(sf.ValidationError):
        sim.step(-1)
    with pytest.raises(sf.ValidationError):
        sim.add_force(np.zeros((3, 3)))
    with pytest.raises(sf.ValidationError):
        Params(dt=-1)
    with pytest.raises(sf.ValidationError):
        Params(c_p=float("nan"))
    with pytest.raises(sf.ValidationError, match="unknown"):
        Params().replace(bogus=1)
    with pytest.raises(sf.ValidationError):
        sf.Simulation("not a system")




@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_steps_on_the_sorted_copy_equal_steps_on_the_system_bit_for_bit(scale):
    # step(n) without hooks runs on a cell-sorted copy of the state; a hook forces the
    # per-step path on the system itself; both must give the very same floats,
    # neighbor-list rebuilds, inactive, unoriented and larger particles included
    s, f, g = jittered_mixed_sphere(scale)
    fast, slow = sf.Simulation(s.copy()), sf.Simulation(s.copy())
    slow.hooks.append(lambda sim: None)
    for sim in (fast, slow):
        sim.add_force(f, g)
        sim.step(120)
    assert fast.neighbor_list.builds == slow.neighbor_list.builds > 3
    for name in ("positions", "normals", "velocities", "normal_velocities"):
        np.testing.assert_array_equal(getattr(fast.system, name), getattr(slow.system, name))
    assert fast.last_energy == slow.last_energy
    assert fast.iteration == slow.iteration == 120


def test_interrupted_steps_leave_the_system_at_the_last_finished_step(monkeypatch):
    from surfels.physics import simulation as simulation_module

    s, _, _ = jittered_mixed_sphere()
    ref = sf.Simulation(s.copy())
    ref.hooks.append(lambda sim: None)
    ref.step(37)

    calls = []
    integrate = simulation_module.integrate_sorted

    def interrupt_at_38(*args):  # Ctrl-C in the middle of a run on the sorted copy
        calls.append(1)
        if len(calls) == 38:
            raise KeyboardInterrupt
        return integrate(*args)

    monkeypatch.setattr(simulation_module, "integrate_sorted", interrupt_at_38)
    sim = sf.Simulation(s.copy())
    with pytest.raises(KeyboardInterrupt):
        sim.step(100)
    monkeypatch.undo()
    assert sim.iteration == 37
    np.testing.assert_array_equal(sim.system.positions, ref.system.positions)
    np.testing.assert_array_equal(sim.system.normal_velocities, ref.system.normal_velocities)
    sim.step(5)  # and it goes on from there
    ref.step(5)
    np.testing.assert_array_equal(sim.system.normals, ref.system.normals)


def test_callback_sees_the_system_up_to_date_and_may_edit_it():
    s, _, _ = jittered_mixed_sphere()
    ref = sf.Simulation(s.copy())
    ref.hooks.append(lambda sim: None)
    seen = []

    def look(done, total):
        seen.append(done)
        ref.step(done - ref.iteration)
        np.testing.assert_array_equal(sim.system.positions, ref.system.positions)
        if done == 20:  # an edit between reports takes effect from the next step
            sim.system.remove(np.arange(10))
            ref.system.remove(np.arange(10))

    sim = sf.Simulation(s.copy())
    sim.step(45, callback=look, every=10)
    assert seen == [10, 20, 30, 40, 45]
    assert sim.system.n == s.n - 10
    np.testing.assert_array_equal(sim.system.velocities, ref.system.velocities)
    with pytest.raises(sf.ValidationError):
        sim.step(3, callback=look, every=0)
