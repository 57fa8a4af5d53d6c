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
