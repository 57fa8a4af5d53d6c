"""The compiled per-iteration passes give numpy's bits (surfels.morph.passes)."""

import numpy as np

import surfels
from surfels.morph.graph import set_means
from surfels.morph.passes import destination_sets, largest_move, source_sets, sweeps

from numpy_reference import morph_forces_numpy, unit_rows_numpy


def _random_state(seed, n=500, p=120):
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, 3)) * 7
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    pair_of = rng.integers(-1, p - 7, n)          # unpaired particles and empty sets
    dc = rng.normal(size=(p, 3)) * 3
    dn = rng.normal(size=(p, 3))
    dn /= np.linalg.norm(dn, axis=1)[:, None]
    dn[:3] = 0.0                                   # sets with no normal (norm under 1e-12)
    return rng, pos, nrm, pair_of, dc, dn


def test_morph_forces_are_the_numpy_forms_bits_facing_away_included():
    from surfels.morph.micro import morph_forces

    for seed in range(4):
        rng, pos, nrm, pair_of, dc, dn = _random_state(seed)
        sizes = 1.0 + rng.random(pos.shape[0])
        for eps, gain in ((0.05, 20.0), (0.7, 3.3), (2.0, 1.0)):
            got = morph_forces(pos, nrm, sizes, pair_of, dc, dn, eps, gain, 0.3 * sizes)
            ref = morph_forces_numpy(pos, nrm, pair_of, dc, dn, eps, gain, 0.3 * sizes)
            for a, b in zip(got, ref):
                assert np.nan_to_num(a).tobytes() == np.nan_to_num(b).tobytes()
            # about half the normals face away from random targets: the turn was tested
            ok = pair_of >= 0
            assert np.mean(np.einsum("ij,ij->i", nrm[ok], dn[pair_of[ok]]) < 0) > 0.3


def test_source_sets_and_sweeps_are_numpys_bits():
    rng, pos, nrm, pair_of, dc, dn = _random_state(7)
    p = dc.shape[0]
    cnt, c, nm = source_sets(pair_of, pos, nrm, p)
    rc, rcen = set_means(pair_of, pos, p)
    _, rn = set_means(pair_of, nrm, p)
    assert cnt.tobytes() == rc.tobytes() and c.tobytes() == rcen.tobytes()
    assert nm.tobytes() == unit_rows_numpy(rn).tobytes()
    src = rng.normal(size=(p, 3))
    dst = rng.normal(size=(p, 3))
    for eps in (0.01, 0.5, 1.0):
        s = src + eps * (dst - src)
        s -= np.sum(s * nm, axis=1, keepdims=True) * nm
        assert sweeps(src, dst, nm, eps).tobytes() == unit_rows_numpy(s).tobytes()


def test_destination_sets_are_the_set_means_bits():
    rng = np.random.default_rng(3)
    nd, p = 700, 200
    stacked = np.column_stack([rng.normal(size=(nd, 3)) * 9, rng.normal(size=(nd, 3)),
                               1.0 + rng.random(nd)])
    stacked[:5, 3:6] = 0.0
    dst_pair = rng.integers(-1, p - 3, nd)
    dst_pair[:5] = p - 1                          # a set whose mean normal is 0
    cnt, center, normal, size = destination_sets(dst_pair, stacked, p)
    rc, means = set_means(dst_pair, stacked, p)
    assert cnt.tobytes() == rc.tobytes()
    assert center.tobytes() == np.ascontiguousarray(means[:, 0:3]).tobytes()
    assert normal.tobytes() == unit_rows_numpy(means[:, 3:6]).tobytes()
    assert size.tobytes() == np.ascontiguousarray(means[:, 6]).tobytes()
    assert np.all(normal[p - 1] == 0.0)


def test_largest_move():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(300, 3)), rng.normal(size=(300, 3))
    ref = float(np.sqrt(np.max(np.sum((a - b) ** 2, axis=1))))
    assert largest_move(a, b) == ref
    assert largest_move(a[:0], b[:0]) == 0.0


def test_stretch_sites_by_compiled_passes_are_growths_openings():
    """The morph's stretch sites (``events._stretch_sites``: the candidate filter, the
    free-slot and crowding tests as compiled passes) are ``growth.stretch_sites``'
    openings with the morph's exclusion and priority, in the same order, on a spreading
    morph's states (and with a random lack, so that ties and exclusions vary)."""
    import surfels
    from surfels.growth import stretch_sites
    from surfels.morph import Morph
    from surfels.morph.events import _stretch_sites
    from surfels.morph.micro import WIDE_R
    from surfels.physics.neighbors import neighbor_pairs

    m = Morph(surfels.sphere(radius=6.0), surfels.torus(major=9, minor=4))
    seen = 0
    for step in range(6):
        m.step(15)
        s = m.system
        wide = neighbor_pairs(s.positions, s.sizes, cutoff=WIDE_R)
        rng = np.random.default_rng(step)
        pair_of = m.pair_of.copy()
        pair_of[rng.random(s.n) < 0.1] = -1
        deficit = rng.integers(-1, 3, m.n_pairs).astype(np.float64)

        def lack(pairs):
            pa, pb = pair_of[pairs[:, 0]], pair_of[pairs[:, 1]]
            da = np.where(pa >= 0, deficit[np.maximum(pa, 0)], -np.inf)
            db = np.where(pb >= 0, deficit[np.maximum(pb, 0)], -np.inf)
            return np.maximum(da, db), np.where(da >= db, pa, pb)

        got = _stretch_sites(s, 1.6, WIDE_R, 60.0, 0.78, pair_of, deficit,
                             wide if step % 2 else None)
        ref = stretch_sites(s, 1.6, WIDE_R, max_angle=60.0, clearance=0.78,
                            exclude=lambda pr: lack(pr)[0] < 1,
                            priority=lambda pr, gap: np.lexsort((-gap, -lack(pr)[0])), pairs=wide)
        for a, b in zip(got[:5], ref):
            assert a.tobytes() == b.tobytes()
        room, target = lack(ref[0])
        assert got[5].tobytes() == room.tobytes() and got[6].tobytes() == target.tobytes()
        seen += got[0].shape[0]
    assert seen > 0


def test_quantile_linear_is_numpys():
    from surfels.morph.passes import quantile_linear

    rng = np.random.default_rng(9)
    for n in list(range(1, 60)) + [100, 1000, 2193, 8000]:
        for kind in range(3):
            v = rng.random(n) if kind == 0 else rng.normal(size=n) * 1e-3
            if kind == 2:
                v = np.round(v * 4) / 4          # ties
            for q in (0.98, 0.5, 0.0, 1.0, 0.25, 0.999):
                assert quantile_linear(v, q) == float(np.quantile(v, q)), (n, kind, q)


def test_same_sheet_pairs_are_the_filtered_pairs_of_csr_from_pairs():
    from surfels.morph.correspond import csr_from_pairs
    from surfels.morph.graph import filter_pairs
    from surfels.morph.passes import same_sheet_pairs
    from surfels.physics.neighbors import neighbor_pairs

    rng = np.random.default_rng(4)
    n = 800
    pos = rng.random((n, 3)) * 12
    sizes = 1.0 + 0.3 * rng.random(n)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    wide = neighbor_pairs(pos, sizes, cutoff=2.6)
    # some pairs exactly perpendicular (dot 0) and nearly so: the exact test decides
    a, b = wide[:40, 0], wide[:40, 1]
    t = np.cross(nrm[a], rng.normal(size=(40, 3)))
    nrm[b] = t / np.linalg.norm(t, axis=1)[:, None]
    got = csr_from_pairs(n, same_sheet_pairs(pos, sizes, nrm, wide, 1.4))
    ref = csr_from_pairs(n, filter_pairs(pos, sizes, wide, 1.4), nrm)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(got, ref))


def test_nearest_is_the_kd_trees_query_bits():
    """The scanned nearest query gives cKDTree's distances and indices exactly (ties and
    large queries go to the tree itself)."""
    from scipy.spatial import cKDTree

    from surfels.morph.passes import nearest

    rng = np.random.default_rng(5)
    for trial in range(60):
        n = int(rng.integers(1, 2500))
        pos = rng.normal(size=(n, 3)) * rng.uniform(0.1, 50)
        k = int(rng.integers(1, 80))
        pts = rng.normal(size=(k, 3)) * rng.uniform(0.1, 50)
        if trial % 3 == 0:   # points on and near particles
            m = min(k, n)
            pts[:m] = pos[rng.integers(0, n, m)] + rng.normal(scale=1e-3, size=(m, 3)) * (trial % 2)
        d0, i0 = cKDTree(pos).query(pts)
        d1, i1 = nearest(pos, pts)
        assert np.array_equal(d0, d1) and np.array_equal(i0, i1)
    tied = np.array([[0.0, 0, 0], [2.0, 0, 0]])   # a point halfway: the tree's pick
    assert np.array_equal(nearest(tied, [[1.0, 0, 0]])[1], cKDTree(tied).query([[1.0, 0, 0]])[1])


def test_open_slots_dense_grid_is_the_hashed_tables_answer():
    """The dense-grid form of the slot tests (points beyond the particles' box included)
    accepts exactly what the hashed cell tables accept."""
    from surfels.growth.slots import crowding, free_slots
    from surfels.morph.graph import _reach
    from surfels.morph.passes import _slots, open_slots
    from surfels.shapes import torus

    rng = np.random.default_rng(11)
    s = torus(major=12, minor=5)
    for trial in range(8):
        pos = s.positions + rng.normal(scale=0.2, size=s.positions.shape)
        sz = rng.uniform(0.8, 1.3, s.n) if trial % 2 else np.ones(s.n)
        k = int(rng.integers(50, 1500))
        i, j = rng.integers(0, s.n, k), rng.integers(0, s.n, k)
        pts = 0.5 * (pos[i] + pos[j]) + rng.normal(scale=0.5, size=(k, 3))
        pts[:3] += 60.0 * (trial % 3)   # beyond the box; far enough for the hashed path
        psz = 0.5 * (sz[i] + sz[j])
        order = rng.permutation(k)
        crowd = int(rng.integers(2, 12))
        h = 2.0 * max(_reach(psz, 0.78).max(), _reach(psz, 1.5).max(),
                      _reach(sz, 0.78).max(), _reach(sz, 1.5).max())
        ref = _slots(pos, _reach(sz, 0.78), _reach(sz, 1.5), pts, _reach(psz, 0.78),
                     _reach(psz, 1.5), order, h, crowd)
        got = open_slots(pos, sz, pts, psz, 0.78, order, 1.5, crowd)
        assert np.array_equal(got, ref) and 0 < got.sum() < k
        # and both are growth's free-slot then crowding tests (numpy, neighbour lists)
        sys_ = surfels.ParticleSystem(pos, s.normals, sz)
        free = free_slots(sys_, pts, psz, 0.78, order=order)
        assert np.array_equal(got, free & (crowding(sys_, pts, psz, 1.5) <= crowd))
