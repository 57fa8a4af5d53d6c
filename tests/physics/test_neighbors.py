"""The spatial hash finds exactly the brute-force neighbor pairs, for mixed sizes."""

import numpy as np
import pytest

import surfels as sf
from surfels.physics.neighbors import NeighborList, half_list


def brute_force(pos, sizes, cutoff, skin=0.0):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    lim = cutoff * sf.R11 * (sizes[:, None] + sizes[None]) / 2 + skin
    i, j = np.nonzero(np.triu(d < lim, 1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("seed", range(12))
def test_neighbor_pairs_equal_brute_force_mixed_sizes(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 400))
    pos = rng.uniform(-30, 30, (n, 3)) * rng.uniform(0.3, 1.0)
    sizes = rng.uniform(1.0, 10.0, n)
    cutoff = float(rng.choice([1.5, 2.0, 3.0]))
    pairs = sf.neighbor_pairs(pos, sizes, cutoff)
    assert pairs.shape[1] == 2 and np.all(pairs[:, 0] < pairs[:, 1])
    got = set(map(tuple, pairs.tolist()))
    assert len(got) == len(pairs)  # unique
    assert got == brute_force(pos, sizes, cutoff)


def test_small_particle_finds_large_neighbor():
    # thesis §5.4.1: r(1, 10) = 5.5 r(1,1); a KD tree searching 3 r(1,1) misses it
    pos = np.array([[0.0, 0, 0], [14.0, 0, 0]])
    pairs = sf.neighbor_pairs(pos, [1.0, 10.0], cutoff=3.0)
    assert pairs.tolist() == [[0, 1]]
    assert len(sf.neighbor_pairs(pos, [1.0, 1.0], cutoff=3.0)) == 0


def test_skin_list_holds_pairs_within_cutoff_plus_skin():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 15, (300, 3))
    sizes = np.ones(300)
    offsets, nbr = half_list(pos, sizes, 2.0, 0.7)
    i = np.repeat(np.arange(300), np.diff(offsets))
    assert set(zip(i.tolist(), nbr.tolist())) == brute_force(pos, sizes, 2.0, 0.7)


def test_neighbor_list_rebuilds_only_past_half_the_skin():
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 10, (100, 3))
    sizes = np.ones(100)
    nl = NeighborList(cutoff=3.0, skin=0.4)
    assert nl.update(pos, sizes)
    moved = pos.copy()
    moved[5, 0] += 0.19
    assert not nl.update(moved, sizes)
    moved[5, 0] += 0.02
    assert nl.update(moved, sizes)
    assert nl.update(moved[:-1], sizes[:-1])  # particle count changed
    assert nl.builds == 3


def test_degenerate_inputs():
    assert sf.neighbor_pairs(np.zeros((0, 3))).shape == (0, 2)
    assert sf.neighbor_pairs(np.zeros((1, 3))).shape == (0, 2)
    same = sf.neighbor_pairs(np.zeros((3, 3)))
    assert same.tolist() == [[0, 1], [0, 2], [1, 2]]
    with pytest.raises(sf.ValidationError):
        sf.neighbor_pairs(np.full((3, 3), np.nan))
    for bad in (np.inf, -np.inf, np.nan):  # one bad coordinate among finite ones
        with pytest.raises(sf.ValidationError, match="finite"):
            sf.neighbor_pairs([[0.0, 0.0, 0.0], [1.0, bad, 0.0], [2.0, 0.0, 0.0]])
    with pytest.raises(sf.ValidationError):
        sf.neighbor_pairs(np.zeros((3, 2)))
    with pytest.raises(sf.ValidationError):
        sf.neighbor_pairs(np.zeros((3, 3)), sizes=[1, 0, 1])


@pytest.mark.parametrize("seed", range(4))
def test_dense_grid_and_hashed_cells_agree(seed):
    from surfels.physics.neighbors import sorted_half_list

    rng = np.random.default_rng(seed)
    pos = np.concatenate([rng.uniform(0, 20, (200, 3)), rng.uniform(0, 20, (200, 3)) + 1e4])
    sizes = rng.uniform(1, 4, 400)

    def pairs(**kw):
        perm, off, nbr = sorted_half_list(pos, sizes, 2.5, 0.3, **kw)
        i = perm[np.repeat(np.arange(400), np.diff(off))]
        j = perm[nbr]
        return set(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))

    hashed = pairs(force_hash=True)  # two clusters far apart: the dense grid would be huge
    assert hashed == pairs() == brute_force(pos, sizes, 2.5, 0.3)
    compact = pos[:200]
    perm, off, nbr = sorted_half_list(compact, sizes[:200], 2.5, 0.3)
    i = perm[np.repeat(np.arange(200), np.diff(off))]
    j = perm[nbr]
    got = set(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))
    assert got == brute_force(compact, sizes[:200], 2.5, 0.3)


# ---------------------------------------------------------------- hardening (issue 21)
def _sorted_pairs(pos, sizes, cutoff, skin=0.0, **kw):
    from surfels.physics.neighbors import sorted_half_list

    perm, off, nbr = sorted_half_list(pos, sizes, cutoff, skin, **kw)
    i = perm[np.repeat(np.arange(len(perm)), np.diff(off))]
    j = perm[nbr]
    pairs = list(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))
    assert len(pairs) == len(set(pairs))  # each pair once
    return set(pairs)


@pytest.mark.parametrize("seed", range(6))
def test_size_classes_equal_brute_force(seed):
    # ratios beyond 8 go through one grid per size class; up to the 1e4 limit
    rng = np.random.default_rng(seed)
    n = 300
    ratio = [20.0, 300.0, 1e4][seed % 3]
    sizes = np.exp(rng.uniform(0, np.log(ratio), n))
    sizes[:2] = [1.0, ratio]
    pos = rng.uniform(-1, 1, (n, 3)) * rng.uniform(5, 60) * sizes[:, None] ** 0.5
    assert _sorted_pairs(pos, sizes, 2.5, 0.4) == brute_force(pos, sizes, 2.5, 0.4)


@pytest.mark.timeout(120)
def test_one_huge_particle_among_small_ones_is_listed_in_bounded_work():
    # issue 21: one size-1e4 particle among 170 cost 17 s per build; sizes 1 and 1e4 now
    # go through size classes whose stencils are a few cells wide
    s = sf.plane(13, 13)
    pos = np.concatenate([s.positions, [[0.0, 0.0, 3.0]]])
    sizes = np.concatenate([s.sizes, [1e4]])
    pairs = _sorted_pairs(pos, sizes, 3.0)
    assert pairs == brute_force(pos, sizes, 3.0)
    assert sum(1 for a, b in pairs if b == len(pos) - 1) == s.n  # it reaches every one


def test_size_ratio_beyond_the_limit_names_the_particles():
    from surfels.physics.neighbors import MAX_SIZE_RATIO

    with pytest.raises(sf.ValidationError, match=r"particle 0\).*particle 1\).*10000"):
        sf.neighbor_pairs(np.zeros((2, 3)) + [[0, 0, 0], [5, 0, 0]], [1.0, 1e5])
    rng = np.random.default_rng(3)  # issue 21: 300 particles sized 1e-3 .. 1e3
    with pytest.raises(sf.ValidationError, match="ratio"):
        sf.neighbor_pairs(rng.uniform(-50, 50, (300, 3)), np.geomspace(1e-3, 1e3, 300))
    assert len(sf.neighbor_pairs([[0, 0, 0], [1, 0, 0]], [1.0, MAX_SIZE_RATIO])) == 1


def test_far_outlier_is_refused_or_costs_nothing():
    # issue 21: positions[0] = 1e20 overflowed the int64 grid size (segfault)
    p = sf.sphere(4).positions.copy()
    p[0] = [1e20, 0, 0]
    with pytest.raises(sf.ValidationError, match=r"particle 0 at \(1e\+20, 0, 0\) is too far"):
        sf.neighbor_pairs(p)
    with pytest.raises(sf.ValidationError):
        sf.neighbor_pairs([[1e308, 0, 0], [0, 0, 0]], [1.0, 1.0])
    p[0] = [1e11, 0, 0]  # far but inside the grid: the hashed cells take it
    assert brute_force(p, np.ones(len(p)), 3.0) == set(map(tuple, sf.neighbor_pairs(p).tolist()))
    tiny = sf.sphere(4).positions * 1e-38  # sizes 1e-38: 'negative dimensions' before
    assert len(sf.neighbor_pairs(tiny, 1e-38)) == len(sf.neighbor_pairs(tiny * 1e38))


@pytest.mark.parametrize("offset", [0.0, 1e6])  # dense grid, then hashed cells
def test_piles_are_listed_or_refused_by_their_size(offset):
    pile = np.zeros((50, 3))
    assert len(sf.neighbor_pairs(pile)) == 50 * 49 // 2
    big = np.zeros((100_000, 3))
    big[0] = [offset, 0, 0]
    with pytest.raises(sf.ValidationError, match="candidate pairs.*lie within"):
        sf.neighbor_pairs(big)


def test_cell_candidates_are_the_used_points_of_the_stencil_cells():
    from surfels.physics.neighbors import build_cell_table, cell_candidates

    rng = np.random.default_rng(3)
    pos = rng.uniform(-5.0, 5.0, (3000, 3))
    use = rng.random(3000) < 0.7
    h = 0.9
    cells, start, order = build_cell_table(pos, h, 64)      # few buckets: many shared
    out = np.empty(3000, dtype=np.int64)
    own = np.floor(pos / h).astype(np.int64)
    for i in (0, 17, 999):
        for span in (0, 1, 2):
            k = cell_candidates(own[i, 0], own[i, 1], own[i, 2], span, cells, start, order,
                                np.int64(63), use, out)
            brute = np.flatnonzero(use & np.all(np.abs(own - own[i]) <= span, axis=1))
            assert k == len(np.unique(out[:k])) and set(out[:k]) == set(brute)
