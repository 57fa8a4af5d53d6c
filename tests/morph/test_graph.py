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


def _mixed_sphere(seed=5):
    """A jittered sphere with sizes 1..1.6 that ran a few steps (its list is then a step old)."""
    s = sphere(7.0)
    rng = np.random.default_rng(seed)
    s.positions = s.positions + rng.normal(0, 0.1, s.positions.shape)
    s.sizes = 1.0 + 0.6 * rng.random(s.n)
    sim = Simulation(s)
    sim.step(3)
    return s, sim


@pytest.mark.parametrize("link", [0.2, 1.0, 1.5])
def test_event_pairs_follow_removals_exactly(link):
    from surfels.morph.graph import EventPairs

    s, sim = _mixed_sphere()
    ev = EventPairs(sim.neighbor_list, s.positions, s.sizes)
    assert ev.valid and ev.identity
    pos, sz = s.positions, s.sizes
    rng = np.random.default_rng(6)
    for _ in range(3):   # three removals in a row, as deaths, strays and balance make them
        keep = rng.random(pos.shape[0]) > 0.1
        pos, sz = pos[keep], sz[keep]
        ev.removed(keep)
        assert not ev.identity
        got = ev.pairs(pos, sz, link)
        ref = neighbor_pairs(pos, sz, cutoff=link)
        assert ev.holds(pos, sz, link)   # read off the list, not a fresh build
        assert _as_set(got) == _as_set(ref) and len(got) == len(ref)
        assert _as_set(ev.stray_pairs(pos, sz, link)) == _as_set(ref)
        # the counts and pieces through the removals, in one pass over the list
        cnt, lab = ev.stray_graph(pos, sz, link)
        np.testing.assert_array_equal(cnt, np.bincount(ref.ravel(), minlength=pos.shape[0]))
        np.testing.assert_array_equal(lab, labels(pos.shape[0], ref))


def test_event_pairs_fall_back_after_additions_and_moves():
    from surfels.morph.graph import EventPairs

    s, sim = _mixed_sphere(7)
    ev = EventPairs(sim.neighbor_list, s.positions, s.sizes)
    pos = np.concatenate([s.positions, s.positions[:4] + 0.3])
    sz = np.concatenate([s.sizes, s.sizes[:4]])
    ev.added()
    assert not ev.holds(pos, sz, 1.0)
    assert _as_set(ev.pairs(pos, sz, 1.0)) == _as_set(neighbor_pairs(pos, sz, cutoff=1.0))
    ev = EventPairs(sim.neighbor_list, s.positions, s.sizes)
    far = s.positions + 3.0 * np.random.default_rng(8).normal(size=s.positions.shape)
    assert not ev.holds(far, s.sizes, 1.0)
    assert _as_set(ev.pairs(far, s.sizes, 1.0)) == _as_set(neighbor_pairs(far, s.sizes, cutoff=1.0))
    # a list of other sizes (a heterogeneous morph's sizes move every iteration) is not used
    ev = EventPairs(sim.neighbor_list, s.positions, s.sizes * 1.01)
    assert not ev.valid
    # nor one whose particles changed sizes after the view opened (an edit between steps)
    ev = EventPairs(sim.neighbor_list, s.positions, s.sizes)
    grown = s.sizes.copy()
    grown[0] *= 1.5
    assert ev.holds(s.positions, s.sizes, 1.0) and not ev.holds(s.positions, grown, 1.0)
    assert _as_set(ev.pairs(s.positions, grown, 1.0)) == _as_set(
        neighbor_pairs(s.positions, grown, cutoff=1.0))


def test_filter_pairs_of_a_wider_list_is_the_narrow_build():
    from surfels.morph.graph import filter_pairs

    s, _ = _mixed_sphere(9)
    wide = neighbor_pairs(s.positions, s.sizes, cutoff=2.6)
    for link in (0.2, 1.0, 1.4, 2.6):
        got = filter_pairs(s.positions, s.sizes, wide, link)
        ref = neighbor_pairs(s.positions, s.sizes, cutoff=link)
        assert _as_set(got) == _as_set(ref) and len(got) == len(ref)


def test_csr_from_pairs_keeps_the_stable_argsort_order():
    from surfels.morph.correspond import csr_from_pairs, full_neighbors

    s, _ = _mixed_sphere(10)
    pairs = neighbor_pairs(s.positions, s.sizes, cutoff=2.6)
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    off, nbr = csr_from_pairs(s.n, pairs)
    np.testing.assert_array_equal(nbr, b[np.argsort(a, kind="stable")])
    np.testing.assert_array_equal(off[1:], np.cumsum(np.bincount(a, minlength=s.n)))
    off2, nbr2 = full_neighbors(s.positions, s.sizes, 1.4, s.normals)
    sel = pairs[np.einsum("ij,ij->i", s.normals[pairs[:, 0]], s.normals[pairs[:, 1]]) >= 0]
    assert off2[-1] == 2 * len(_as_set(sel) & _as_set(neighbor_pairs(s.positions, s.sizes, 1.4)))


@pytest.mark.parametrize("moved", [0.0, 3.0])
def test_stray_graph_is_the_counts_and_pieces_of_pairs_within(moved):
    """One pass over the list (or a fresh build when it cannot be exact) gives what
    bincount and labels of pairs_within's pairs give."""
    from surfels.morph.graph import stray_graph

    s, sim = _mixed_sphere(13)
    nl = sim.neighbor_list
    pos = s.positions + moved * np.random.default_rng(14).normal(size=s.positions.shape)
    keep = np.ones(s.n, bool)
    keep[::7] = False
    for link in (0.6, 1.5):   # (at 0.6 r the sphere is many pieces)
        cnt, lab = stray_graph(pos, s.sizes, link, nl, float(s.sizes.min()))
        pairs = pairs_within(pos, s.sizes, link, nl, float(s.sizes.min()))
        np.testing.assert_array_equal(cnt, np.bincount(pairs.ravel(), minlength=s.n))
        np.testing.assert_array_equal(lab, labels(s.n, pairs))
        assert len(pairs) > 0 and (lab.max() > 0 or link > 1.0)
        cnt, lab = stray_graph(pos[keep], s.sizes[keep], link, nl, 1.0)   # other count: fresh
        pairs = neighbor_pairs(pos[keep], s.sizes[keep], cutoff=link)
        np.testing.assert_array_equal(cnt, np.bincount(pairs.ravel(), minlength=int(keep.sum())))
        np.testing.assert_array_equal(lab, labels(int(keep.sum()), pairs))


@pytest.mark.parametrize("mixed", [False, True])
def test_ordered_pairs_are_neighbor_pairs_rows_and_order(mixed):
    """Pairs found some other way, put in order (and newcomers' pairs found on the grid
    and merged in) are ``neighbor_pairs`` itself, row for row: births and stretch read
    their order."""
    from surfels.morph.graph import ordered_pairs

    rng = np.random.default_rng(7)
    from surfels.shapes import torus

    s = torus(major=12, minor=5)
    pos = s.positions + rng.normal(scale=0.2, size=s.positions.shape)
    sz = rng.uniform(0.8, 1.4, s.n) if mixed else np.ones(s.n)
    for cut in (1.0, 2.6):
        ref = neighbor_pairs(pos, sz, cutoff=cut)
        assert np.array_equal(ordered_pairs(pos, sz, cut, ref[rng.permutation(len(ref))]), ref)
        # newcomers inside the box (the merge) and beyond it (a new grid: the sort)
        for shift in (0.3, 40.0):
            p2 = pos.copy()
            n_old = s.n - 25
            p2[n_old:] = pos[:25] + shift
            ref = neighbor_pairs(p2, sz, cutoff=cut)
            old = neighbor_pairs(p2[:n_old], sz[:n_old], cutoff=cut)
            assert np.array_equal(ordered_pairs(p2, sz, cut, old, first_new=n_old), ref)
            shuffled = old[rng.permutation(len(old))]
            assert np.array_equal(ordered_pairs(p2, sz, cut, shuffled, first_new=n_old), ref)


def test_ordered_pairs_of_size_classes_are_the_fresh_build():
    """Sizes beyond the dense grid's ratio: the classed grid's own build is returned."""
    from surfels.morph.graph import ordered_pairs

    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 30, (400, 3))
    sz = np.where(rng.uniform(size=400) < 0.5, 1.0, 9.0)
    ref = neighbor_pairs(pos, sz, cutoff=2.6)
    assert np.array_equal(ordered_pairs(pos, sz, 2.6, ref[::-1].copy()), ref)
