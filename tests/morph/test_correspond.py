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


def test_moment_matched_points_take_the_reference_moments():
    from surfels.morph.correspond import moment_matched

    rng = np.random.default_rng(3)
    pts = rng.normal(size=(500, 3)) * [1.0, 2.0, 0.5] + [4.0, -1.0, 2.0]
    ref = rng.normal(size=(800, 3)) @ np.array([[5.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.3, 0.2]])
    out = moment_matched(pts, ref)
    assert np.allclose(out.mean(axis=0), ref.mean(axis=0), atol=1e-9)
    assert np.allclose(np.cov(out.T), np.cov(ref.T), atol=1e-9)
    assert np.allclose(moment_matched(ref, ref), ref, atol=1e-9)        # its own moments: unchanged
    # a flat sheet's thickness is not stretched to the reference's depth without bound
    flat = np.column_stack([rng.uniform(-5, 5, (400, 2)), np.zeros(400)])
    assert np.isfinite(moment_matched(flat, ref)).all()
    assert np.array_equal(moment_matched(pts[:1], ref), pts[:1])


def test_the_nearest_map_reaches_the_ends_of_an_elongated_destination():
    """A sphere into a cigar five times as long as it is wide (the sphere stretched): from
    the sphere's own positions the nearest map gives the cigar's long sides to the
    particles about the sphere's poles and leaves the rest orphans; moment-matched, every
    particle gets its own place back (README "Real shapes")."""
    from surfels.morph.correspond import moment_matched, nearest_correspond

    src = surfels.sphere(8.0)
    dst = surfels.sphere(8.0)
    dst.positions = dst.positions * [5.0, 1.0, 1.0]             # a sparse cigar: a map test only
    g = dst.normals / [5.0, 1.0, 1.0]
    dst.normals = g / np.linalg.norm(g, axis=1, keepdims=True)
    raw = nearest_correspond(src, dst)
    matched = nearest_correspond(src, dst, moment_matched(src.positions, dst.positions))
    raw_sets = np.bincount(raw.dst_pair[raw.dst_pair >= 0], minlength=raw.n_pairs)
    assert raw.orphan.mean() > 0.4 and raw_sets.max() > 10        # (measured 56 %, 17 places)
    assert not matched.orphan.any() and np.all(matched.dst_pair == matched.src_pair)
    # each source particle's set lies along its own direction: the poles at the ends
    pole = np.argmax(src.positions[:, 0])
    k = matched.src_pair[pole]
    assert dst.positions[matched.dst_pair == k][:, 0].mean() > 0.9 * dst.positions[:, 0].max()
    assert surfels.Morph(src, dst).correspondence_mode == "nearest"


def test_a_nearly_uniform_stretch_leaves_the_points_alone():
    from surfels.morph.correspond import moment_matched

    rng = np.random.default_rng(4)
    pts = rng.normal(size=(300, 3))
    ref = 1.3 * rng.normal(size=(300, 3)) * [1.05, 1.0, 0.95]      # a uniform scale, nearly
    assert np.array_equal(moment_matched(pts, ref, min_anisotropy=1.5), pts)
    cigar = ref * [4.0, 1.0, 1.0]
    assert not np.allclose(moment_matched(pts, cigar, min_anisotropy=1.5), pts)
