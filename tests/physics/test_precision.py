"""Params(precision="mixed"): float32 pair arithmetic, float64 sums and integration."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels as sf
from surfels.params import Params

from test_potentials import WEIGHTS, cluster, direct_energy, numeric_gradient

MIXED = dict(precision="mixed")


def test_precision_is_validated():
    assert Params().precision == "double"
    for bad in ("single", "", 1, None, 32.0):
        with pytest.raises(sf.ValidationError, match="precision"):
            Params(precision=bad)
    assert Params().replace(precision="mixed").precision == "mixed"


@pytest.mark.parametrize("name", list(WEIGHTS))
def test_mixed_forces_match_finite_differences_of_the_double_energy(name):
    # float32 carries about 7 digits: each pair's force is good to a few 1e-7, their
    # float64 sums lose nothing more; the double kernel's bound is 1e-5, mixed 1e-4
    system = cluster(seed=3)
    double = Params(force_cap=1e12, **WEIGHTS[name])
    mixed = double.replace(**MIXED)
    f, g = sf.forces(system, mixed)
    fd_p, fd_n = numeric_gradient(system, double)
    f64, g64 = sf.forces(system, double)
    assert np.abs(f).max() > 1e-3
    assert np.abs(f - fd_p).max() / np.abs(f).max() < 1e-4
    assert 0.0 < np.abs(f - f64).max() / np.abs(f).max() < 1e-5  # float32, not double again
    if name != "lj":
        assert np.abs(g - fd_n).max() / np.abs(g).max() < 1e-4
        assert 0.0 < np.abs(g - g64).max() / np.abs(g).max() < 1e-5
    assert sf.energy(system, mixed) == pytest.approx(sf.energy(system, double), rel=1e-5)


@pytest.mark.parametrize("overrides", [{}, dict(sigma=0.35), dict(sigma=2.5, cutoff=4.0),
                                       dict(sigma=20.0, cutoff=10.0)])
def test_mixed_psi_polynomial_holds_over_the_widths(overrides):
    # mixed evaluates psi by a degree-8 Taylor polynomial squared nsq times (double: 12),
    # against libm's exp over every pair (measured: 8e-8 at the defaults, 1.7e-6 at sigma
    # 0.35; narrower widths square more often and lose more in float32 with either degree)
    system = cluster(seed=11)
    system.oriented[::5] = False
    params = Params(**overrides)
    for c_lj in (1.0, 0.0):  # with c_lj 0 only the psi-weighted orientation terms are left
        p = params.replace(c_lj=c_lj)
        direct = direct_energy(system, p)
        assert abs(direct) > 1e-6
        assert sf.energy(system, p.replace(**MIXED)) == pytest.approx(direct, rel=1e-5)


def test_mixed_squeezed_pair_stays_finite_and_capped():
    # (k/d)^12 at d = 0.01 k is 1e24, beyond float32 squared: the mixed kernel clamps
    # below k / 10, where the force is clamped to the cap in both precisions
    for gap in (0.5, 0.05, 0.01, 1e-4):
        two = sf.ParticleSystem([[0, 0, 0], [gap, 0.0, 0.0]], [[0, 0, 1], [0, 0, 1]], [1.0, 1.0])
        f32, g32 = sf.forces(two, Params(**MIXED))
        f64, g64 = sf.forces(two, Params())
        assert np.isfinite(f32).all() and np.isfinite(g32).all()
        np.testing.assert_allclose(f32, f64, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(f32, axis=1), Params().force_cap, rtol=1e-6)


def test_other_exponents_run_in_double():
    system = cluster(seed=4)
    p = Params(lj_n=10.0, lj_m=5.0)
    for a, b in zip(sf.forces(system, p), sf.forces(system, p.replace(**MIXED))):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("sizes", [(1.0, 1.0), (1.0, 3.0)])
def test_mixed_pair_settles_at_natural_spacing(sizes):
    pair = sf.ParticleSystem([[0, 0, 0], [1.3 * sf.natural_spacing(*sizes), 0, 0]],
                             [[0, 0, 1], [0, 0, 1]], sizes)
    sf.Simulation(pair, Params(**MIXED)).step(4000)
    d = np.linalg.norm(pair.positions[1] - pair.positions[0])
    assert d == pytest.approx(sf.natural_spacing(*sizes), rel=0.005)


def test_mixed_plane_settles_at_the_rest_spacing_of_double():
    spacing = {}
    for prec in ("double", "mixed"):
        p = sf.plane(16, 16)
        p.positions += np.random.default_rng(2).normal(0, 0.03, p.positions.shape)
        sim = sf.Simulation(p, Params(precision=prec))
        sim.step(1500)
        d, _ = cKDTree(p.positions).query(p.positions, k=2)
        spacing[prec] = np.median(d[:, 1])
        assert np.abs(p.positions[:, 2]).max() < 0.02 * sf.rest_spacing()
    assert spacing["mixed"] == pytest.approx(sf.rest_spacing(), rel=0.01)
    assert spacing["mixed"] == pytest.approx(spacing["double"], rel=1e-4)


def test_mixed_runs_are_deterministic_and_sorted_equals_per_step():
    s = sf.sphere(6.0)
    s.positions += np.random.default_rng(1).normal(0, 0.05, s.positions.shape)
    runs = []
    for hook in (False, False, True):
        sim = sf.Simulation(s.copy(), Params(**MIXED))
        if hook:
            sim.hooks.append(lambda sim: None)
        sim.step(60)
        runs.append(sim.system)
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0].positions, other.positions)
        np.testing.assert_array_equal(runs[0].normals, other.normals)
