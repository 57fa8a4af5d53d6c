"""The spherical correspondence (surfels/morph/spherical.py, README "Real shapes")."""

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.morph import Morph
from surfels.morph.correspond import nearest_correspond
from surfels.morph.spherical import coverage, folded_share, spherical_correspond, spherical_image
from surfels.physics.neighbors import neighbor_pairs


def _folded(radius: float = 10.0, folds: int = 5, depth: float = 0.35) -> surfels.ParticleSystem:
    """A sphere pushed in and out along folds about its z axis (a star-shaped, folded sheet:
    radius x (1 + depth sin(folds phi) sin(theta)^2)), normals from the surface's gradient."""
    s = surfels.sphere(radius)
    u = s.positions / np.linalg.norm(s.positions, axis=1, keepdims=True)
    phi = np.arctan2(u[:, 1], u[:, 0])
    sin2 = 1.0 - u[:, 2] ** 2
    r = radius * (1.0 + depth * np.sin(folds * phi) * sin2)
    # F(x) = |x| - r(u): the gradient is u - grad_u r projected on the tangent plane
    dr_dphi = radius * depth * folds * np.cos(folds * phi) * sin2
    dr_dz = radius * depth * np.sin(folds * phi) * (-2.0 * u[:, 2])
    e_phi = np.column_stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)])
    rho = np.sqrt(np.maximum(sin2, 1e-12))[:, None]
    grad_t = dr_dphi[:, None] * e_phi / rho + dr_dz[:, None] * (np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u)
    n = u - grad_t / r[:, None]
    out = s.copy()
    out.positions = u * r[:, None]
    out.normals = n / np.linalg.norm(n, axis=1, keepdims=True)
    return out


def test_the_image_of_a_sphere_is_its_own_directions():
    s = surfels.sphere(12.0)
    u, facing = spherical_image(s.positions, s.normals, s.sizes)
    radial = s.positions - s.positions.mean(axis=0)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.all(facing == 1.0)
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", u, radial), -1, 1))).max() < 5.0
    assert coverage(u) > 0.99


def test_neighbours_keep_neighbouring_directions_on_a_folded_sheet():
    s = _folded()
    u, _ = spherical_image(s.positions, s.normals, s.sizes)
    pr = neighbor_pairs(s.positions, s.sizes, cutoff=1.4)
    chord = np.linalg.norm(u[pr[:, 0]] - u[pr[:, 1]], axis=1)
    spacing = np.sqrt(4.0 * np.pi / s.n)
    # continuous: every neighbour pair lands within a few even spacings of each other
    assert np.percentile(chord, 99) < 3.0 * spacing and chord.max() < 6.0 * spacing
    assert coverage(u) > 0.95


def test_a_torus_and_two_spheres_do_not_cover_the_sphere():
    torus = surfels.torus(12.0, 4.0)
    a, b = surfels.sphere(6.0), surfels.sphere(6.0)
    b.positions = b.positions + np.array([30.0, 0.0, 0.0])
    two = surfels.ParticleSystem.concatenate([a, b])
    for s in (torus, two):
        u, _ = spherical_image(s.positions, s.normals, s.sizes)
        assert coverage(u) < 0.6
    assert spherical_correspond(surfels.sphere(10.0), torus) is None
    # a sheet with a piece apart (5 % of it): the piece would smooth into a spot of its own
    big, small = surfels.sphere(14.0), surfels.sphere(3.0)
    small.positions = small.positions + np.array([40.0, 0.0, 0.0])
    assert 0.03 < small.n / (big.n + small.n) < 0.08
    two_pieces = surfels.ParticleSystem.concatenate([big, small])
    assert spherical_correspond(surfels.sphere(10.0), two_pieces) is None
    assert spherical_correspond(surfels.sphere(10.0), big) is not None


def test_a_cavity_wall_facing_in_faces_in_on_its_image():
    outer, inner = surfels.sphere(10.0), surfels.sphere(5.0)
    inner.normals = -inner.normals
    dst = surfels.ParticleSystem.concatenate([outer, inner])
    _, facing = spherical_image(dst.positions, dst.normals, dst.sizes)
    assert np.all(facing[: outer.n] == 1.0) and np.all(facing[outer.n:] == -1.0)
    # two sheets: the spherical map declines, and the nearest map leaves the wall unmatched
    assert spherical_correspond(surfels.sphere(8.0), dst) is None


def test_a_sheet_facing_its_centre_is_one_sheet_not_a_cavity():
    # an open or inside-out sheet (anatomical.nii's slab, cut by its volume's edges, faces
    # its centre) is the surface itself: its way is the largest piece's, and its image
    # matches a destination facing out (the absolute test left 96 % of the bunny unmatched)
    src, dst = _folded(depth=0.2), _folded(depth=0.2, folds=3)
    src.normals = -src.normals
    _, facing = spherical_image(src.positions, src.normals, src.sizes)
    assert np.all(facing == 1.0)
    c = spherical_correspond(src, dst)
    assert c is not None and np.mean(c.dst_pair >= 0) > 0.99
    # a cavity inside an inside-out sheet is still the other way
    outer, inner = surfels.sphere(10.0), surfels.sphere(5.0)
    outer.normals = -outer.normals
    _, facing = spherical_image(*(np.concatenate([a, b]) for a, b in zip(
        (outer.positions, outer.normals, outer.sizes), (inner.positions, inner.normals, inner.sizes))))
    assert np.all(facing[: outer.n] == 1.0) and np.all(facing[outer.n:] == -1.0)


def test_the_spherical_map_is_continuous_where_the_nearest_map_jumps():
    """Folds turned against each other (the folded sheet and its copy turned by half a
    fold): the nearest map sends neighbouring destination particles on a fold's walls to
    source particles far apart; through the images they stay neighbours."""
    src, dst = _folded(depth=0.2), _folded(depth=0.2)
    ang = np.pi / 5
    rot = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    dst.positions = dst.positions @ rot.T
    dst.normals = dst.normals @ rot.T

    def jump(c):
        # destination neighbours' source sets: the distance between their mean centres
        pr = neighbor_pairs(dst.positions, dst.sizes, cutoff=1.4)
        pr = pr[(c.dst_pair[pr[:, 0]] >= 0) & (c.dst_pair[pr[:, 1]] >= 0)]
        cen = np.zeros((c.n_pairs, 3))
        cnt = np.bincount(c.src_pair[c.src_pair >= 0], minlength=c.n_pairs)
        for k in range(3):
            cen[:, k] = np.bincount(c.src_pair[c.src_pair >= 0], src.positions[c.src_pair >= 0, k],
                                    minlength=c.n_pairs)
        cen /= np.maximum(cnt, 1)[:, None]
        d = np.linalg.norm(cen[c.dst_pair[pr[:, 0]]] - cen[c.dst_pair[pr[:, 1]]], axis=1)
        return np.percentile(d, 99)

    sph, near = spherical_correspond(src, dst), nearest_correspond(src, dst)
    # (measured: 3.8 and 6.1 spacings; the nearest map leaves 10 % of the walls unmatched)
    assert np.mean(sph.dst_pair >= 0) > 0.99 > np.mean(near.dst_pair >= 0)
    assert jump(sph) < 0.7 * jump(near)


def test_auto_takes_the_spherical_map_for_a_folded_source_and_the_nearest_one_otherwise():
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape

    folded, big = real_shape("bunny", 0.12), real_shape("brain", 0.3)   # 1,012 -> 2,684
    assert folded_share(folded.positions, folded.normals) > 0.05        # its folds' walls
    assert folded_share(big.positions, big.normals) > 0.05
    assert Morph(folded, big).correspondence_mode == "spherical"
    assert Morph(folded, big, correspondence="nearest").correspondence_mode == "nearest"
    sphere = surfels.sphere(6.0)                            # star-shaped: the maps of §4.2 keep it
    assert folded_share(sphere.positions, sphere.normals) == 0.0
    assert Morph(sphere, big).correspondence_mode == "nearest"
    # a folded source onto a star-shaped sheet: the spherical map where the wedge map
    # would pull the sheet apart, the wedge map where it would not
    # (its wedge map pulls 0.2-1.1 % of the pairs apart, about tear_slowdown's 1 %, as
    # the settle of the sampled brain goes: the test sets the threshold on either side)
    assert Morph(big, sphere, tear_slowdown=0.001).correspondence_mode == "spherical"
    assert Morph(big, sphere, correspondence="wedge").correspondence_mode == "wedge"
    assert Morph(big, sphere, tear_slowdown=0.5).correspondence_mode == "wedge"
    assert Morph(surfels.torus(14.0, 5.0), sphere).correspondence_mode == "wedge"  # no image
    assert Morph(sphere, big, correspondence="spherical").correspondence_mode == "spherical"
    torus = surfels.torus(14.0, 5.0)
    assert Morph(folded, torus).correspondence_mode in ("wedge", "nearest")
    with pytest.raises(ValidationError, match="spherical image"):
        Morph(folded, torus, correspondence="spherical")
    for bad in ({"spherical_coverage": 1.5}, {"spherical_folded": 2.0}, {"correspondence": "round"}):
        with pytest.raises(ValidationError):
            Morph(sphere, big, **bad)


def test_a_folded_source_shrinking_onto_a_sphere_opens_no_seams_through_the_spherical_map():
    # MNI brain (894 particles) -> sphere (149), first 400 iterations: through the wedge
    # map's seams 4.7 % of the picture is seen from behind at worst and 6.4 % of the
    # neighbour pairs face opposite ways, through the spherical map 3.5 % and 3.2 % (at
    # full size, scanned bunny -> sphere: 18.9 % -> 8.5 %, README "Real shapes")
    from surfels.morph.metrics import backface_fraction, opposite_pairs
    from surfels.morph.specs import real_shape, sphere_for

    brain = real_shape("brain", 0.1)
    worst = {}
    for mode in ("auto", "wedge"):
        m = Morph(brain, sphere_for(brain), correspondence=mode)
        bf = opp = 0.0
        while m.iteration < 400:
            m.step(50)
            f = m.frame()
            bf, opp = max(bf, backface_fraction(f)), max(opp, opposite_pairs(f))
        worst[m.correspondence_mode] = (bf, opp)
    assert worst["spherical"][0] < 0.85 * worst["wedge"][0], worst
    assert worst["spherical"][1] < 0.7 * worst["wedge"][1], worst


def test_two_folded_sheets_slow_down_on_the_strays_they_shed():
    # stray removal takes torn particles every iteration, so the loose share alone can
    # stay under the torn-sheet bound while a folded sheet tears; on the spherical map the
    # sheet's own particles removed as strays over the last tear_window iterations count
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape

    brain, bunny = real_shape("brain", 0.3), real_shape("bunny", 0.3)

    def torn_off(**kw):
        m = Morph(brain, bunny, stray_max_fraction=0.5, **kw)
        s = m.system
        far = np.argsort(s.positions[:, 0])[:40]               # forty torn off, far out
        s.positions[far] += 60.0 * s.normals[far]
        return m, far.size

    def settle(m):                                             # until none is loose any more
        removed = [m._strays() for _ in range(5)]
        assert removed[-1] == 0
        return sum(removed)

    m, k = torn_off()
    assert m.correspondence_mode == "spherical" and m.eps == m.params.epsilon
    assert settle(m) >= k and m._loose_now < 0.01
    assert int(m._torn.sum()) >= k
    m._pace(m.system.n)
    assert m.eps == m.params.growing_epsilon
    for kw in ({"tear_window": 0}, {"correspondence": "nearest"}):
        q, k = torn_off(**kw)
        assert settle(q) >= k
        q._pace(q.system.n)
        assert q.eps == q.params.epsilon                         # only the loose count
    young, k = torn_off()
    young._born_at[:] = young.iteration                          # newborns that did not land
    assert settle(young) > 0 and int(young._torn.sum()) == 0
    # the window forgets: tear_window iterations later the burst is no longer counted
    m._torn[:] = 0
    m._torn[m.iteration % m._torn.size] = 10 ** 6
    m.step(m.params.tear_window)
    assert int(m._torn.sum()) < 10 ** 6
    for bad in (-1, 2.5):
        with pytest.raises(ValidationError, match="tear_window"):
            Morph(brain, bunny, tear_window=bad)
