"""Correspondence (thesis §4.2.1-4.2.3)."""

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.morph import Seed, auto_seeds, components, correspond


@pytest.fixture(scope="module")
def ball():
    return surfels.sphere(7.0)


def test_identical_systems_same_seed_give_identity(ball):
    c = correspond(ball, ball.copy(), [Seed(3, 3, (1, 0.3, 0))])
    assert (c.src_pair >= 0).all() and (c.dst_pair >= 0).all()
    assert c.orphan.sum() == 0
    for s, d in c.pairs():
        assert len(s) >= 1 and set(s) == set(d)


def test_sweep_lines_matter(ball):
    # opposite sweep lines in the two systems: a mirror-turned map, not the identity
    c = correspond(ball, ball.copy(), [Seed(3, 3, (1, 0, 0), (-1, 0, 0))])
    same = sum(set(s) == set(d) for s, d in c.pairs())
    assert same < 0.5 * c.n_pairs


def test_orphans_resolved_every_source_particle_paired():
    big, small = surfels.sphere(7.0), surfels.sphere(4.5)
    seeds = auto_seeds(big, small)
    raw = correspond(big, small, seeds, resolve_orphans=False)
    assert (raw.src_pair < 0).any()  # the smaller destination leaves source particles out
    c = correspond(big, small, seeds)
    assert (c.src_pair >= 0).all()
    assert c.orphan.sum() > 0
    assert c.orphan.sum() <= (raw.src_pair < 0).sum()
    # orphans joined existing pairs: no pair is only orphans without a destination set
    for s, d in c.pairs():
        assert len(d) >= 1 and len(s) >= 1


def test_one_pair_per_particle_and_sets_nonempty(ball):
    tor = surfels.torus(6.0, 2.5)
    c = correspond(ball, tor, auto_seeds(ball, tor))
    pairs = c.pairs()
    src_all = np.concatenate([s for s, _ in pairs])
    dst_all = np.concatenate([d for _, d in pairs])
    assert len(np.unique(src_all)) == len(src_all)
    assert len(np.unique(dst_all)) == len(dst_all)
    sizes = [len(s) for s, _ in pairs]
    assert np.median(sizes) <= 3  # thesis: sets rarely exceed three particles


def test_auto_seeds_cover_every_destination_piece():
    one = surfels.sphere(6.0)
    two = surfels.ParticleSystem.concatenate([surfels.sphere(4.2, center=(-7, 0, 0)),
                                              surfels.sphere(4.2, center=(7, 0, 0))])
    seeds = auto_seeds(one, two)
    lab = components(two.positions)
    assert sorted({int(lab[s.destination]) for s in seeds}) == [0, 1]
    c = correspond(one, two, seeds)
    matched = c.dst_pair >= 0
    assert matched[lab == 0].mean() > 0.5 and matched[lab == 1].mean() > 0.5


def test_bad_seeds_raise(ball):
    with pytest.raises(ValidationError):
        correspond(ball, ball, [])
    with pytest.raises(ValidationError):
        correspond(ball, ball, [(ball.n, 0)])
    with pytest.raises(ValidationError):
        correspond(ball, ball, [(0, 0, (np.nan, 0, 0))])
