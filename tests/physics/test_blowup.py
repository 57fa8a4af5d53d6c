"""Hardening of the physics (issue 21): Params ranges, blow-ups stopped at the last finite
state, coincident particles separated."""

import numpy as np
import pytest

import surfels as sf
from surfels.params import LJ_STABILITY, RANGES, Params
from surfels.physics.simulation import BlowUpError


def unchecked(**fields) -> Params:
    """Params with fields set past validation (what a blow-up needs to happen at all)."""
    p = Params()
    for k, v in fields.items():
        object.__setattr__(p, k, v)
    return p


@pytest.mark.parametrize("field,value", [("sigma", 1e-300), ("sigma", 1e300), ("lj_n", 1e6),
                                         ("c_lj", 1e308), ("c_p", 1e308), ("lj_depth", 1e308),
                                         ("dt", 1.0), ("cutoff", 1e9), ("damping", -1.0)])
def test_params_out_of_range_name_the_field_and_the_range(field, value):
    # issue 21: sigma=1e-300 raised ZeroDivisionError, sigma=1e300 and lj_n=1e6
    # OverflowError; c_lj/c_p/lj_depth = 1e308 saved NaN positions; dt = 1 blew a sphere up
    lo, lo_open, hi = RANGES[field]
    with pytest.raises(sf.ValidationError, match=rf"Params\.{field} = .* allowed [\[(]{lo:g}, {hi:g}\]"):
        Params(**{field: value})


def test_every_range_edge_is_accepted_and_just_beyond_refused():
    for field, (lo, lo_open, hi) in RANGES.items():
        other = {"lj_n": 64.0} if field == "lj_m" else {}
        edge = {"dt": 1e-3} if field in ("c_lj", "lj_depth", "c_p", "c_n", "c_c") else {}
        Params(**{field: hi}, **other, **edge)
        with pytest.raises(sf.ValidationError):
            Params(**{field: hi * 1.01 + 1e-9}, **edge)
        if not lo_open:
            Params(**{field: lo, **({"lj_m": 6.0} if field == "lj_n" else {})})
        with pytest.raises(sf.ValidationError):
            Params(**{field: lo - 1e-9 if not lo_open else lo})


def test_stability_limits_couple_dt_and_the_weights():
    Params(c_lj=10.0)  # dt 0.05: 0.025, stable
    with pytest.raises(sf.ValidationError, match=r"dt\^2 x c_lj x lj_depth = 0.05 exceeds"):
        Params(c_lj=20.0)
    Params(c_lj=20.0, dt=(LJ_STABILITY / 20.0) ** 0.5)  # lowering dt makes it valid again
    with pytest.raises(sf.ValidationError, match=r"c_p \+ c_n \+ c_c"):
        Params(c_c=400.0)
    with pytest.raises(sf.ValidationError):
        Params().replace(dt=0.2)


@pytest.mark.parametrize("path", ["sorted", "per-step"])
@pytest.mark.parametrize("field", ["c_lj", "c_p", "lj_depth"])
def test_a_non_finite_step_stops_at_the_last_finite_state(path, field):
    s = sf.sphere(4.0)
    start = s.positions.copy()
    sim = sf.Simulation(s, unchecked(**{field: 1e308}))
    with pytest.raises(BlowUpError, match=r"step 1: the integration blew up .*non-finite.*"
                                          r"likely cause is dt = 0.05 with .*left at step 0") as e:
        if path == "sorted":
            sim.step(20)
        else:
            sim.step(20, callback=lambda done, n: None)
    assert isinstance(e.value, sf.SurfelsError) and (e.value.step, e.value.kept) == (1, 0)
    assert sim.iteration == 0
    assert np.array_equal(s.positions, start)  # nothing non-finite is left to save
    assert np.isfinite(s.velocities).all() and np.isfinite(s.normals).all()


def test_a_blow_up_later_in_a_sorted_run_keeps_every_good_step_bit_for_bit():
    s = sf.sphere(4.0)
    sim = sf.Simulation(s)
    blow_at = 7  # a hook-free run of 30 steps in which step 7 turns one velocity to inf

    real = sim._run_sorted

    def poisoned(n, checked=True):
        if checked:
            real(blow_at - 1, checked=False)  # the good steps...
            s.velocities[3] = np.inf  # ... then a state that cannot stay finite
            real(n - blow_at + 1, checked=True)
        else:
            real(n, checked)

    ref = sf.sphere(4.0)
    ref_sim = sf.Simulation(ref)
    ref_sim.step(blow_at - 1)
    sim._run_sorted = poisoned
    with pytest.raises(BlowUpError) as e:
        sim.step(30)
    assert e.value.kept == blow_at - 1 == sim.iteration
    assert np.array_equal(s.positions, ref.positions)


@pytest.mark.parametrize("count", [2, 50])
@pytest.mark.parametrize("path", ["sorted", "per-step"])
def test_coincident_particles_separate_deterministically(count, path):
    # issue 21: 2 or 50 particles at one point reported energy 0, force 0, stayed put
    def run():
        s = sf.ParticleSystem(np.zeros((count, 3)), np.tile([0.0, 0.0, 1.0], (count, 1)))
        sim = sf.Simulation(s)
        if path == "sorted":
            sim.step(200)
        else:
            sim.step(200, callback=lambda d, n: None)
        return s

    s = run()
    d = np.linalg.norm(s.positions[:, None] - s.positions[None], axis=-1)
    assert d[np.triu_indices(count, 1)].min() > 1.0  # pushed apart to LJ distances
    assert np.array_equal(run().positions, s.positions)  # the offsets are seeded


def test_separation_leaves_distinct_particles_alone_bit_for_bit():
    s = sf.sphere(4.0)
    s.positions[1] = s.positions[0] + 1e-6  # close, not equal: nothing to separate
    t = s.copy()
    sf.Simulation(s).step(5)
    sim = sf.Simulation(t)
    sim._checked_set = (t.version, t.n, id(t.positions))  # as if already checked
    sim.step(5)
    assert np.array_equal(s.positions, t.positions)


def test_a_far_particle_set_in_place_is_refused_not_a_segfault():
    # issue 21: a 73-particle sphere with positions[0] = [1e20, 0, 0]: Simulation.step(1)
    s = sf.sphere(4.0)
    s.positions[0] = [1e20, 0, 0]
    for run in (lambda sim: sim.step(1), lambda sim: sim.step(5)):
        with pytest.raises(sf.ValidationError, match="particle 0 .* too far from the origin"):
            run(sf.Simulation(s))
