"""The morph's particle graph: pairs read off the simulation's list equal a fresh build,
and the union-find labels equal scipy's connected components."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from surfels.morph.graph import labels, pairs_within
from surfels.physics.neighbors import neighbor_pairs
from surfels.physics.simulation import Simulation
from surfels.shapes import sphere


def _as_set(pairs):
    return set(map(tuple, np.sort(pairs, axis=1).tolist()))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_labels_match_scipy(seed):
    rng = np.random.default_rng(seed)
    n = 300
    pairs = rng.integers(0, n, size=(200, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, ref = connected_components(g, directed=False)
    got = labels(n, np.ascontiguousarray(pairs, dtype=np.int64))
    np.testing.assert_array_equal(got, ref)


def test_labels_without_pairs_are_singletons():
    np.testing.assert_array_equal(labels(4, np.zeros((0, 2), dtype=np.int64)), np.arange(4))


@pytest.mark.parametrize("scale", [1.0, 2.5])
def test_pairs_from_the_simulation_list_equal_a_fresh_build(scale):
    s = sphere(6.0 * scale, size=scale)
    rng = np.random.default_rng(3)
    s.positions = s.positions + rng.normal(0, 0.1 * scale, s.positions.shape)
    sim = Simulation(s)
    sim.step(5)
    nl = sim.neighbor_list
    assert nl.perm.shape[0] == s.n
    for link in (1.0, 1.5, 2.6):
        got = pairs_within(s.positions, s.sizes, link, nl, float(s.sizes.min()))
        ref = neighbor_pairs(s.positions, s.sizes, cutoff=link)
        assert _as_set(got) == _as_set(ref)
        assert len(got) == len(ref)


def test_pairs_fall_back_when_the_list_cannot_be_exact():
    s = sphere(5.0)
    sim = Simulation(s)
    sim.step(2)
    nl = sim.neighbor_list
    moved = s.positions + 3.0 * np.random.default_rng(4).normal(size=s.positions.shape)
    got = pairs_within(moved, s.sizes, 1.5, nl, 1.0)   # moved far past the skin
    assert _as_set(got) == _as_set(neighbor_pairs(moved, s.sizes, cutoff=1.5))
    fewer = s.positions[:-3]                            # another particle count
    got = pairs_within(fewer, s.sizes[:-3], 1.5, nl, 1.0)
    assert _as_set(got) == _as_set(neighbor_pairs(fewer, s.sizes[:-3], cutoff=1.5))
