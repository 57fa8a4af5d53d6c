"""Forces are -grad E (central differences), invariances, Newton's third law."""

import numpy as np
import pytest

import surfels as sf
from surfels.params import Params

WEIGHTS = {
    "lj": dict(c_lj=1.0, c_p=0.0, c_n=0.0, c_c=0.0),
    "coplanarity": dict(c_lj=0.0, c_p=1.0, c_n=0.0, c_c=0.0),
    "conormality": dict(c_lj=0.0, c_p=0.0, c_n=1.0, c_c=0.0),
    "cocircularity": dict(c_lj=0.0, c_p=0.0, c_n=0.0, c_c=1.0),
    "all": dict(c_lj=1.0, c_p=0.7, c_n=0.3, c_c=1.3),
}


def cluster(seed=0, mixed=True):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3) * 2.6
    pos = g + rng.normal(0, 0.25, g.shape)
    nrm = rng.normal(size=g.shape)
    sizes = rng.uniform(1.0, 1.6, len(g)) if mixed else np.ones(len(g))
    return sf.ParticleSystem(pos, nrm, sizes)


def numeric_gradient(system, params, h=1e-6):
    fd_p = np.zeros_like(system.positions)
    fd_n = np.zeros_like(system.normals)
    for arr, out in ((system.positions, fd_p), (system.normals, fd_n)):
        for i in range(system.n):
            for a in range(3):
                old = arr[i, a]
                arr[i, a] = old + h
                ep = sf.energy(system, params)
                arr[i, a] = old - h
                em = sf.energy(system, params)
                arr[i, a] = old
                out[i, a] = -(ep - em) / (2 * h)
    return fd_p, fd_n


@pytest.mark.parametrize("name", list(WEIGHTS))
def test_forces_match_finite_differences(name):
    system = cluster(seed=3)
    params = Params(force_cap=1e12, **WEIGHTS[name])
    f, g = sf.forces(system, params)
    fd_p, fd_n = numeric_gradient(system, params)
    assert np.abs(f).max() > 1e-3
    assert np.abs(f - fd_p).max() / np.abs(f).max() < 1e-5
    if name != "lj":
        assert np.abs(g).max() > 1e-3
        assert np.abs(g - fd_n).max() / np.abs(g).max() < 1e-5
    else:
        assert np.abs(g).max() == 0.0


def test_energy_and_forces_invariant_under_rigid_motion():
    system = cluster(seed=5)
    params = Params(force_cap=1e12)
    e0 = sf.energy(system, params)
    f0, g0 = sf.forces(system, params)
    rot = sf.rotation_matrix([0.3, -1.0, 0.5], 37.0)
    moved = system.copy()
    moved.apply_rotation(rot, center=[1.0, 2.0, 3.0])
    moved.translate([10.0, -4.0, 2.5])
    e1 = sf.energy(moved, params)
    f1, g1 = sf.forces(moved, params)
    assert e1 == pytest.approx(e0, rel=1e-10)
    np.testing.assert_allclose(f1, f0 @ rot.T, atol=1e-9 * np.abs(f0).max())
    np.testing.assert_allclose(g1, g0 @ rot.T, atol=1e-9 * np.abs(g0).max())


def test_newtons_third_law():
    system = cluster(seed=7)
    for weights in (WEIGHTS["lj"], WEIGHTS["all"]):
        f, _ = sf.forces(system, Params(**weights))
        assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).max()
    two = sf.ParticleSystem([[0, 0, 0], [2.0, 0.3, 0.1]], [[0, 0, 1], [0, 1, 0]], [1.0, 2.5])
    f, _ = sf.forces(two, Params(**WEIGHTS["lj"]))
    np.testing.assert_allclose(f[0], -f[1])
    # central force: along the line joining the centers
    r = two.positions[1] - two.positions[0]
    assert np.linalg.norm(np.cross(f[0], r)) < 1e-12 * np.linalg.norm(f[0])


def test_lj_minimum_at_natural_spacing_for_any_sizes():
    params = Params(c_p=0, c_n=0, c_c=0)
    for sa, sb in ((1.0, 1.0), (1.0, 3.0), (0.5, 2.0)):
        r_nat = sf.natural_spacing(sa, sb)
        energies = []
        for d in r_nat * np.array([0.99, 1.0, 1.01]):
            pair = sf.ParticleSystem([[0, 0, 0], [d, 0, 0]], [[0, 0, 1]] * 2, [sa, sb])
            energies.append(sf.energy(pair, params))
        assert energies[1] < energies[0] and energies[1] < energies[2]
        shift = 3.0 ** -12 - 2 * 3.0 ** -6  # phi_LJ at the cutoff, 3 r(s_a, s_b)
        assert energies[1] == pytest.approx(-params.lj_depth - shift, rel=1e-9)
    assert Params().lj_b == pytest.approx(729.0)
    assert Params().lj_a == pytest.approx(54.0)


def compressed_cluster(seed=0, n=40, closest=0.7):
    """n particles of sizes 1-3 in a ball, no pair closer than ``closest`` x r(a, b) and
    each within 0.8 r(a, b) of an earlier one; what a morph, a push or a grow produces
    (issue 17)."""
    rng = np.random.default_rng(seed)
    pos, sizes = [], []
    while len(pos) < n:
        p = rng.uniform(-4.0, 4.0, 3)
        s = rng.uniform(1.0, 3.0)
        if pos:
            d = np.linalg.norm(np.array(pos) - p, axis=1)
            r_ab = sf.natural_spacing(np.array(sizes), s)
            if np.any(d < closest * r_ab) or not np.any(d < 0.8 * r_ab):
                continue
        pos.append(p)
        sizes.append(s)
    return sf.ParticleSystem(np.array(pos), rng.normal(size=(n, 3)), np.array(sizes))


@pytest.mark.parametrize("name", list(WEIGHTS))
def test_the_kernel_is_exact_on_a_compressed_cluster_without_the_cap(name):
    """Issue 17: with the cap out of reach the kernel's forces are -grad E also where
    pairs are squeezed to 0.7 r(a, b) (with the default cap of 50 they are not: the cap
    engages below about 0.83 r(1,1); issue 17 item 1 is open)."""
    system = compressed_cluster(seed=1)
    i, j = np.triu_indices(system.n, 1)
    ratio = (np.linalg.norm(system.positions[i] - system.positions[j], axis=1)
             / sf.natural_spacing(system.sizes[i], system.sizes[j]))
    assert ratio.min() >= 0.7 and np.sum(ratio < 0.8) >= 10
    params = Params(force_cap=1e12, **WEIGHTS[name])
    f, g = sf.forces(system, params)
    fd_p, fd_n = numeric_gradient(system, params)
    assert np.abs(f - fd_p).max() / np.abs(f).max() < 1e-5
    if name != "lj":
        assert np.abs(g - fd_n).max() / np.abs(g).max() < 1e-5
    if name in ("lj", "all"):  # far beyond the cap of 50 on one pair
        assert np.abs(f).max() > 200.0


def test_force_cap_limits_close_pairs():
    pair = sf.ParticleSystem([[0, 0, 0], [0.3, 0, 0]], [[0, 0, 1]] * 2)
    f, _ = sf.forces(pair, Params(force_cap=7.5))
    assert np.linalg.norm(f[0]) == pytest.approx(7.5)


def test_unoriented_particles_feel_only_lj():
    system = cluster(seed=9)
    system.oriented[:] = False
    f_all, g_all = sf.forces(system, Params(force_cap=1e12))
    f_lj, _ = sf.forces(system, Params(force_cap=1e12, **WEIGHTS["lj"]))
    np.testing.assert_allclose(f_all, f_lj)
    assert np.abs(g_all).max() == 0.0


def direct_energy(system, params):
    """E of the module docstring, summed over all pairs with numpy (libm exp, pow)."""
    i, j = np.triu_indices(system.n, 1)
    r = system.positions[j] - system.positions[i]
    d = np.linalg.norm(r, axis=1)
    k = 0.5 * (system.sizes[i] + system.sizes[j])
    rc = params.cutoff * params.r11
    inside = d < rc * k
    lj = params.lj_b * (k / d) ** params.lj_n - params.lj_a * (k / d) ** params.lj_m
    shift = params.lj_b * rc ** -params.lj_n - params.lj_a * rc ** -params.lj_m
    ni, nj = system.normals[i], system.normals[j]
    psi = np.exp(-(d / k) ** 2 / (2 * params.sigma ** 2))
    ai, aj = np.sum(ni * r, axis=1), np.sum(nj * r, axis=1)
    orient = (params.c_p * (ai ** 2 + aj ** 2) + params.c_n * np.sum((ni - nj) ** 2, axis=1)
              + params.c_c * np.sum((ni + nj) * r, axis=1) ** 2) * psi
    both = system.oriented[i] & system.oriented[j]
    return float(np.sum(np.where(inside, params.c_lj * (lj - shift) + np.where(both, orient, 0.0),
                                 0.0)))


@pytest.mark.parametrize("overrides", [{}, dict(sigma=0.35), dict(sigma=2.5, cutoff=4.0),
                                       dict(lj_n=9.0, lj_m=5.0)])
def test_energy_equals_direct_sum_over_all_pairs(overrides):
    # the kernel's psi is a squared Taylor polynomial and its pair loop skips nothing but
    # pairs beyond the cutoff: compare with libm exp over every pair, for several widths
    system = cluster(seed=11)
    system.oriented[::5] = False
    params = Params(**overrides)
    assert sf.energy(system, params) == pytest.approx(direct_energy(system, params), rel=1e-11)


@pytest.mark.parametrize("force_hash", [False, True])
def test_forces_do_not_depend_on_how_the_pairs_are_chunked(force_hash):
    # many chunks (several per thread, each with its own force rows) against one
    import numba

    from surfels.physics.neighbors import sorted_half_list
    from surfels.physics.potentials import coefficients, pair_forces

    rng = np.random.default_rng(3)
    s = sf.sphere(7.0)
    s.positions += rng.normal(0, 0.1, s.positions.shape)
    s.sizes[::3] = 1.7
    p = Params()
    lst = sorted_half_list(s.positions, s.sizes, p.cutoff, p.skin, force_hash=force_hash)
    before = numba.get_num_threads()
    results = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        results.append(pair_forces(s.positions, s.normals, s.sizes, s.oriented, *lst,
                                   coefficients(p)))
    numba.set_num_threads(before)
    (e1, f1, g1), (e2, f2, g2) = results
    assert e2 == pytest.approx(e1, rel=1e-12)
    scale = np.abs(f1).max()
    assert np.abs(f2 - f1).max() < 1e-12 * scale
    assert np.abs(g2 - g1).max() < 1e-12 * np.abs(g1).max()
