"""The displacement limiter (issue 17): forces stay exact, the integrator bounds what one
step does; it engages on squeezed particles, is counted, and leaves ordinary motion alone;
a run the limiter has to hold back step after step is stopped (issue 21)."""

import numpy as np
import pytest

import surfels as sf
from surfels.errors import BlowUpError
from surfels.params import Params
from surfels.physics import simulation as simulation_module
from surfels.system import R11

OFF = dict(kick_limit=10.0, step_limit=10.0)  # limits no step of these runs could reach


def unchecked(**fields) -> Params:
    """Params with fields set past validation (what a runaway needs to happen at all)."""
    p = Params()
    for k, v in fields.items():
        object.__setattr__(p, k, v)
    return p


def pair_at(ratio):
    return sf.ParticleSystem([[0, 0, 0], [ratio * R11, 0, 0]], [[0, 0, 1]] * 2)


def squeezed_sphere(factor=0.4):
    s = sf.sphere(10.0)
    s.positions *= factor
    return s


def jittered_sphere(seed=1):
    rng = np.random.default_rng(seed)
    s = sf.sphere(10.0)
    s.positions += rng.normal(0, 0.3 * R11 / np.sqrt(3), s.positions.shape)  # 0.3 r per particle
    return s


def run(sim, n, path):
    if path == "sorted":
        sim.step(n)
    else:
        sim.step(n, callback=lambda done, total: None)


@pytest.mark.parametrize("path", ["sorted", "per-step"])
def test_a_pair_at_half_its_spacing_is_limited_counted_and_stays_finite(path):
    pair = pair_at(0.5)
    p = Params()
    f0, _ = sf.forces(pair, p)
    h = 1e-7  # the force that drives it is exactly -dE/dx, not capped
    e = []
    for dx in (h, -h):
        pair.positions[1, 0] += dx
        e.append(sf.energy(pair, p))
        pair.positions[1, 0] -= dx
    assert f0[1, 0] > 5e4
    assert f0[1, 0] == pytest.approx(-(e[0] - e[1]) / (2 * h), rel=1e-6)
    sim = sf.Simulation(pair, p)
    sim.step(1)
    # from rest the pair-force kick is the whole step: exactly kick_limit x r(s, s) each
    moved = np.linalg.norm(pair.positions - [[0, 0, 0], [0.5 * R11, 0, 0]], axis=1)
    np.testing.assert_allclose(moved, p.kick_limit * R11, rtol=1e-12)
    assert (sim.limited, sim.limited_total) == (2, 2)
    run(sim, 1999, path)
    assert np.isfinite(pair.positions).all() and np.isfinite(pair.velocities).all()
    assert sim.limited == 0 and sim.limited_total > 2 and sim.iteration == 2000
    np.testing.assert_array_equal(sf.forces(pair, p)[0], sf.forces(pair, p.replace(**OFF))[0])
    # with the widest limits the same pair jumps 10 r(1,1) apart in one step (unlimited: 32)
    free = pair_at(0.5)
    sf.Simulation(free, p.replace(**OFF)).step(1)
    assert np.linalg.norm(free.positions[1] - free.positions[0]) > 20 * R11


@pytest.mark.parametrize("path", ["sorted", "per-step"])
def test_a_jittered_sphere_is_limited_but_not_blown_apart(path):
    s = jittered_sphere()
    sim = sf.Simulation(s)
    run(sim, 2000, path)
    assert np.isfinite(s.positions).all() and np.isfinite(s.velocities).all()
    assert sim.limited_total > 100 and sim.limited == 0
    rad = np.linalg.norm(s.positions - s.positions.mean(axis=0), axis=1)
    assert np.mean(np.abs(rad - np.median(rad)) < R11) > 0.9  # most stay on the sphere
    bare = jittered_sphere()  # with the widest limits: radius 10 -> 400 (unlimited: 1e7)
    sf.Simulation(bare, Params(**OFF)).step(200)
    assert np.abs(bare.positions).max() > 100.0


def test_sorted_and_per_step_paths_limit_the_same_particles_bit_for_bit():
    a, b = jittered_sphere(seed=4), jittered_sphere(seed=4)
    fast, slow = sf.Simulation(a), sf.Simulation(b)
    slow.hooks.append(lambda sim: None)
    counts = []
    for sim in (fast, slow):
        sim.step(60)
        counts.append((sim.limited, sim.limited_total))
    assert counts[0] == counts[1] and counts[0][1] > 0
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)


@pytest.mark.parametrize("make,jitter", [(lambda: sf.sphere(10.0), 0.0),
                                         (lambda: sf.torus(8.0, 3.0), 0.0),
                                         (lambda: sf.plane(20, 20), 0.05)],
                         ids=["sphere", "torus", "jittered plane"])
def test_ordinary_motion_never_engages_the_limiter(make, jitter):
    # settling from generation: the very same floats as with no limit at all (a jitter of
    # 0.05 on the generated sphere or torus brings pairs to 0.81 r(1,1), where the old
    # per-pair force cap engaged on 4 and 20 particles; the limiter then holds back 4
    # and 17 particle-steps in 400 steps)
    s, t = make(), make()
    offset = np.random.default_rng(2).normal(0, jitter, s.positions.shape)
    s.positions += offset
    t.positions += offset
    sim = sf.Simulation(s)
    sim.step(400)
    sf.Simulation(t, Params(**OFF)).step(400)
    assert sim.limited_total == 0
    np.testing.assert_array_equal(s.positions, t.positions)


def test_the_step_limit_bounds_a_driven_particle_and_its_velocity():
    # a huge external force (not limited as a kick): the step and velocity are capped
    s = sf.particle([0, 0, 0])
    sim = sf.Simulation(s)
    p = sim.params
    reach = p.step_limit * R11 * s.sizes[0]
    for _ in range(5):
        before = s.positions.copy()
        sim.add_force([[1e6, 0, 0]])
        sim.step(1)
        assert np.linalg.norm(s.positions - before) == pytest.approx(reach, rel=1e-12)
        assert np.linalg.norm(s.velocities) * p.dt == pytest.approx(reach, rel=1e-12)
        assert sim.limited == 1
    assert sim.limited_total == 5


def test_the_limits_scale_with_the_particle_size():
    # a size-2 pair at half its spacing moves kick_limit x r(2, 2) in its first step
    pair = sf.ParticleSystem([[0, 0, 0], [0.5 * 2 * R11, 0, 0]], [[0, 0, 1]] * 2, [2.0, 2.0])
    small = sf.ParticleSystem([[0, 0, 0], [0.5 * R11, 0, 0]], [[0, 0, 1]] * 2, [1.0, 1.0])
    sf.Simulation(pair).step(1)
    sf.Simulation(small).step(1)
    # both are their own unit (smallest size 1): the same motion in units of their size
    np.testing.assert_allclose(pair.positions, 2 * small.positions, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("field,value", [("kick_limit", 0.0), ("step_limit", -1.0),
                                         ("step_limit", 11.0)])
def test_limits_are_validated(field, value):
    with pytest.raises(sf.ValidationError, match=rf"Params\.{field} = .* allowed"):
        Params(**{field: value})


def test_blow_up_error_lives_in_errors_and_the_old_import_still_works():
    from surfels.physics.simulation import BlowUpError as old

    assert old is BlowUpError and issubclass(BlowUpError, sf.SurfelsError)


@pytest.mark.parametrize("path", ["sorted", "per-step"])
@pytest.mark.parametrize("fields,cause", [(dict(dt=0.5), r"dt = 0\.5 with c_lj x lj_depth = 1"),
                                          (dict(c_lj=40.0), r"c_lj x lj_depth = 40")])
def test_a_run_the_limiter_holds_back_for_good_is_stopped(path, fields, cause):
    # issue 21: dt = 1 had blown a sphere apart without a word; the limiter keeps such a
    # run finite, so it is caught by the limiter holding most particles step after step
    s = sf.sphere(4.0)
    sim = sf.Simulation(s, unchecked(**fields))
    steps = simulation_module.RUNAWAY_STEPS
    with pytest.raises(BlowUpError, match=r"step (\d+): the run is blowing up: the "
                                          rf"displacement limiter held back .*{cause}.*"
                                          r"left at step \1, finite") as e:
        run(sim, 3 * steps, path)
    assert steps <= e.value.step == e.value.kept == sim.iteration < steps + 5
    assert np.isfinite(s.positions).all() and np.isfinite(s.velocities).all()


@pytest.mark.parametrize("make", [
    lambda: sf.ParticleSystem(np.zeros((300, 3)), np.tile([0.0, 0.0, 1.0], (300, 1))),
    squeezed_sphere,
    jittered_sphere,
], ids=["300 coincident", "sphere squeezed to 0.4", "jittered sphere"])
def test_legitimate_squeezes_are_no_runaway(make):
    s = make()
    sim = sf.Simulation(s)
    sim.step(400)
    assert sim.limited_total > 0 and sim.limited == 0
    assert np.isfinite(s.positions).all()
