"""Morphing onto real and much larger shapes (README "Real shapes"): the sheet holds.

The destinations here are sparser-source cases the thesis' wedge correspondence cannot
cover (a source of a quarter or a sixth of the destination's particles) and a real
scanned mesh; every written frame is measured as ``surfels morph --every 50`` writes it.
"""

import numpy as np
import pytest

import surfels
from surfels.morph import Morph
from surfels.morph.correspond import auto_seeds, correspond, nearest_correspond
from surfels.morph.metrics import (backface_fraction, flipped_fraction, measure_morph,
                                   opposite_pairs)
from surfels.morph.micro import morph_forces
from surfels.physics.neighbors import neighbor_pairs


def _target_stretch(m: Morph) -> np.ndarray:
    """Distance of neighbouring source particles' targets over their own distance."""
    s = m.system
    pr = neighbor_pairs(s.positions, s.sizes, cutoff=1.2)
    d0 = np.linalg.norm(s.positions[pr[:, 0]] - s.positions[pr[:, 1]], axis=1)
    c = m.dst_center[m.pair_of]
    return np.linalg.norm(c[pr[:, 0]] - c[pr[:, 1]], axis=1) / d0


def test_nearest_correspondence_covers_a_larger_destination_continuously():
    src, dst = surfels.sphere(6.0), surfels.sphere(12.0)       # 4x the area
    wedge = correspond(src, dst, auto_seeds(src, dst))
    assert np.mean(wedge.dst_pair < 0) > 0.25                  # the thesis' map leaves most bare
    near = nearest_correspond(src, dst)
    assert np.all(near.dst_pair >= 0) and np.all(near.src_pair >= 0)
    m = Morph(src, dst)                                         # auto picks the nearest map
    assert np.all(m.dst_pair >= 0)
    ratio = _target_stretch(m)
    # a continuous field: neighbours' targets lie about the area ratio (2x) apart, never 10x
    assert np.percentile(ratio, 99) < 3.0 and np.median(ratio) < 2.5


def test_nearest_correspondence_leaves_a_facing_away_sheet_unmatched():
    src = surfels.sphere(8.0)
    outer, inner = surfels.sphere(10.0), surfels.sphere(5.0)
    inner.normals = -inner.normals                              # a cavity: its wall faces in
    dst = surfels.ParticleSystem.concatenate([outer, inner])
    c = nearest_correspond(src, dst)
    assert np.all(c.dst_pair[: outer.n] >= 0)
    assert np.all(c.dst_pair[outer.n:] < 0)


def test_a_nearest_map_orphan_moves_with_its_own_neighbourhood():
    # a small sphere beside a big one: only the big sphere's cap facing it is nearest to a
    # destination particle; the rest are orphans (§4.2.3), and each joins the set of the
    # nearest source particle holding places, not the set of its own nearest destination
    # particle (whose holder is across the cap: the region would move with far-off sets)
    from scipy.spatial import cKDTree

    src = surfels.sphere(10.0)
    dst = surfels.sphere(3.0, center=(14.0, 0.0, 0.0))
    c = nearest_correspond(src, dst)
    owners = np.flatnonzero(~c.orphan)
    assert 0.5 < c.orphan.mean() < 0.99
    holder = np.full(c.src_pair.max() + 1, -1)
    holder[c.src_pair[owners]] = owners                     # one holder per set
    o = np.flatnonzero(c.orphan)
    d_set = np.linalg.norm(src.positions[o] - src.positions[holder[c.src_pair[o]]], axis=1)
    d_near = cKDTree(src.positions[owners]).query(src.positions[o])[0]
    np.testing.assert_allclose(d_set, d_near, atol=1e-9)


def test_an_inside_out_destination_is_matched_and_its_normals_turned():
    # every destination particle faces away from its nearest source particle: no cavity
    # wall but the whole surface the other way round (a mesh of the wrong winding); it used
    # to end the default morph in an IndexError inside the nearest map
    from surfels.morph.metrics import particle_surface_report

    src, dst = surfels.sphere(6.0), surfels.sphere(9.0)
    dst.normals = -dst.normals
    c = nearest_correspond(src, dst)
    assert np.all(c.dst_pair >= 0) and not c.orphan.all()
    m = Morph(src, dst)
    r = m.run(max_iterations=3000)
    rep = particle_surface_report(m.frame(drift=1.0), dst)
    assert r.converged and rep["flipped"] <= 0.002 and rep["count_error"] <= 0.03, rep
    assert rep["mean"] <= 0.1 and rep["hole"] <= 1.0, rep


def test_a_normal_facing_away_from_its_target_turns():
    pos = np.zeros((1, 3))
    nrm = np.array([[0.0, 0.0, 1.0]])
    f, g, *_ = morph_forces(pos, nrm, np.ones(1), np.zeros(1, dtype=np.int64), np.zeros((1, 3)),
                            np.array([[0.0, 0.0, -1.0]]), 0.03, 40.0, np.full(1, 1.0))
    assert abs(g[0] @ nrm[0]) < 1e-12 and np.linalg.norm(g[0]) > 0.03 * 40.0 * 3.0   # eps x pi


def test_a_sphere_growing_into_one_four_times_larger_stays_one_sheet():
    src, dst = surfels.sphere(6.0), surfels.sphere(12.0)
    r = measure_morph(Morph(src, dst), every=50, max_iterations=1500, backface=False)
    assert r["worst_pieces"] <= r["dst_pieces"] + 3 and r["worst_pieces"] == 1
    assert r["worst_loose"] <= r["dst_loose"] + 0.01, r
    assert r["count_error"] <= 0.03 and r["flipped"] <= 0.002, r
    assert r["mean"] <= 0.1 and r["max"] <= 0.75 and r["hole"] <= 1.0, r


def test_a_sphere_travels_onto_a_scanned_bone_and_lands_on_it():
    """Every figure of the real-shape morph on a real scan, the in-between frames' loose
    share among them (README "Real shapes"): the bone is five times as long as it is
    wide, and from the sphere's own positions the nearest map left its ends bare (25 %
    of it unmatched, 26 % of the pairs pulled apart in the first step; 2.1 % of a frame
    loose at worst); moment-matched, 2.6 % and 5.4 %, 0.2 % loose."""
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape, sphere_for

    dst = real_shape("bone", 0.25)
    src = sphere_for(dst)
    src.translate(dst.positions.mean(0) + [40.0, 0.0, 0.0])     # it has to travel
    r = measure_morph(Morph(src, dst), every=50, max_iterations=3000, backface=False)
    assert r["converged"], r
    assert r["jump"] <= 0.10 and r["path"] <= 1.5, r            # carried, not jumped
    assert r["worst_pieces"] <= r["dst_pieces"] + 3, r
    assert r["worst_loose"] <= r["dst_loose"] + 0.01, r
    assert r["flipped"] <= 0.002 and r["count_error"] <= 0.03, r
    assert r["mean"] <= 0.1 and r["max"] <= 0.75 and r["hole"] <= 1.0, r


def test_measures_see_an_inside_out_region():
    s = surfels.sphere(10.0)
    assert backface_fraction(s) < 0.005 and opposite_pairs(s) == 0.0
    top = s.positions[:, 2] > 5.0
    s.normals[top] *= -1.0
    assert backface_fraction(s) > 0.05 and opposite_pairs(s) > 0.01
    assert np.isclose(flipped_fraction(s, surfels.sphere(10.0)), top.mean())
    # in world units whatever the file's scale (framed in model units, a bone sampled at
    # scale 0.009 covered 12 pixels and read 0 %)
    for scale in (0.009, 4.4):
        t = s.copy()
        t.scale = scale
        assert np.isclose(backface_fraction(t), backface_fraction(s), rtol=0.02)


def test_particles_on_the_destinations_own_specks_are_not_strays():
    # real data has specks (a piece of 1-3 particles) and lone particles; a source particle
    # standing on one is where it should be: the small-piece and sparse stray rules keep it
    main = surfels.sphere(6.0)
    specks = np.array([[20.0, 0, 0], [21.7, 0, 0], [0, 20.0, 0]])   # a pair and a lone one
    dst = surfels.ParticleSystem(np.vstack([main.positions, specks]),
                                 np.vstack([main.normals, np.tile([0, 0, 1.0], (3, 1))]),
                                 np.ones(main.n + 3))
    m = Morph(dst.copy(), dst, macro="none")
    m.step(40)
    near = np.min(np.linalg.norm(m.system.positions[:, None] - specks[None], axis=2), axis=0)
    assert np.all(near < 0.5), near
    # a speck of the source that the destination does not have still goes
    src = surfels.ParticleSystem(np.vstack([main.positions, [[0, 0, 25.0]]]),
                                 np.vstack([main.normals, [[0, 0, 1.0]]]), np.ones(main.n + 1))
    m = Morph(src, main.copy(), macro="none")
    m.step(40)
    assert np.min(np.linalg.norm(m.system.positions - [0, 0, 25.0], axis=1)) > 3.0


def test_eps_rises_past_eps_max_only_once_the_shape_has_arrived():
    # stall_ratio 0: every window counts as a stall, so only the cap decides
    kw = dict(macro="none", epsilon=0.05, eps_max=0.1, stall_ratio=0.0, schedule_after=0,
              min_iterations=10 ** 6)
    far = Morph(surfels.sphere(3.0), surfels.sphere(9.0), final_r=1e-9, **kw)
    far.step(400)
    assert far.eps == pytest.approx(0.1)   # never arrived: the cap stays eps_max
    near = Morph(surfels.sphere(6.0), surfels.sphere(6.0), final_r=10.0, **kw)
    near.step(400)
    assert 0.1 < near.eps <= near.params.eps_final   # arrived and stalled: eps went on


def test_a_sheet_held_off_its_places_at_eps_max_goes_on_past_it():
    # a destination packed at 0.8 of the rest spacing (a sample settled a few steps):
    # at eps_max the sheet's own repulsion holds the residual at 0.40 r(1,1), between
    # final_r and twice it, and it stayed there; stalled at eps_max that close, eps goes
    # on towards eps_final and the residual falls under final_r
    src, dst = surfels.sphere(6.0), surfels.sphere(6.0)
    dst.positions = dst.positions * 0.8
    m = Morph(src, dst)
    m.run(max_iterations=2500)
    r, p = m.record, m.params
    assert max(r.eps) > p.eps_max
    assert r.residual_mean[-1] < p.final_r * surfels.R11
    # far from its places (a growing sphere) the cap stays eps_max (test above)


def _holed(front_after):
    # the morph force holds the sheet on its places, the residual never counts as nearly
    # arrived (tiny tolerance) and eps stays under eps_max: the late fill never runs, and
    # with balance and stretch births off only the front fill can close the cut hole
    dst = surfels.sphere(8.0)
    src = dst.copy()
    cap = src.positions[:, 2] > 6.5
    src.remove(cap)
    m = Morph(src, dst, macro="none", epsilon=0.3, eps_max=0.5, stall_window=10 ** 6,
              tolerance_r=1e-6, fill_front_after=front_after, stretch_lower=0.0, balance=False)
    return m, dst.positions[cap]


def test_the_front_fill_closes_a_hole_the_sheet_does_not_reach_ring_by_ring():
    from scipy.spatial import cKDTree

    m, places = _holed(30)
    n0 = m.system.n
    counts = []
    for _ in range(12):
        m.step(25)
        counts.append(m.system.n)
    gap = cKDTree(m.system.positions).query(places)[0].max()
    assert gap < 0.6 * surfels.R11, gap            # every place of the hole is covered
    assert m.system.n - n0 <= 1.1 * len(places)    # one particle per place, no more
    assert len(set(counts)) > 2                    # it grew over several events
    off, _ = _holed(0)
    off.step(300)
    assert cKDTree(off.system.positions).query(places)[0].max() > 2 * surfels.R11


def test_a_piece_the_source_lacks_is_filled_once_and_the_morph_converges():
    # a separate piece of five in a row (its ends have one neighbor): late, the fill puts a
    # particle on each place, and a particle on its own place is no stray, however few
    # neighbors it has there (they were removed as strays and born again, for ever)
    main = surfels.sphere(6.0)
    chain = np.array([[15.0 + surfels.R11 * k, 0, 0] for k in range(5)])
    dst = surfels.ParticleSystem(np.vstack([main.positions, chain]),
                                 np.vstack([main.normals, np.tile([0, 0, 1.0], (5, 1))]),
                                 np.ones(main.n + 5))
    r = Morph(main.copy(), dst, macro="none").run(max_iterations=600)
    assert r.converged, r.summary()
    near = np.min(np.linalg.norm(r.final.positions[:, None] - chain[None], axis=2), axis=0)
    assert np.all(near < 0.3 * surfels.R11), near
    assert int(np.sum(r.record.births)) <= 30, r.summary()   # no birth-and-removal cycle


def test_a_lone_destination_particle_joins_the_set_of_its_nearest_source_particle():
    # a destination particle with no neighbor within neighbor_r (a fold's wall facing the
    # other way, a lone particle) has no neighbor set to be adopted by; freed by a stray,
    # it joins the arrived set of the source particle nearest to it
    dst = surfels.sphere(6.0)
    lone = dst.n
    out = dst.positions[0] * (1.0 + 0.5 * surfels.R11 / np.linalg.norm(dst.positions[0]))
    dst = surfels.ParticleSystem(np.vstack([dst.positions, out]),
                                 np.vstack([dst.normals, -dst.normals[:1]]), np.ones(dst.n + 1))
    m = Morph(surfels.sphere(6.0), dst, macro="none")
    assert m._dst.neighbor_csr[0][lone + 1] == m._dst.neighbor_csr[0][lone]   # no neighbor
    m.step(10)
    m.dst_pair[lone] = -1
    m._freed[lone] = True
    nearest = int(np.argmin(np.linalg.norm(m.system.positions - out, axis=1)))
    m._events(m.simulation)
    assert m.dst_pair[lone] == m.pair_of[nearest]


def test_frames_carry_the_centroid_on_the_line_until_the_shape_arrives():
    # the micro state grows lopsided (a sphere onto a sphere with a second one beside it):
    # the frames show its centroid on the straight line, its own offset only as it arrives
    src = surfels.sphere(5.0)
    src.translate([40.0, 0.0, 0.0])
    big, side = surfels.sphere(6.0), surfels.sphere(3.0)
    side.translate([12.0, 0.0, 0.0])
    dst = big.copy()
    dst.add(side.positions, side.normals, side.sizes)
    m = Morph(src, dst, macro_frames=200)
    c0, c1 = src.positions.mean(0), dst.positions.mean(0)
    for _ in range(8):
        m.step(25)
        f = m.macro_fraction
        line = c0 + f * (c1 - c0)
        shown = m.frame().positions.mean(0)
        own = m.system.positions.mean(0)
        lag = np.linalg.norm(shown - line)
        assert lag <= f * m.arrival * np.linalg.norm(own - c1) + 1e-9, (m.iteration, lag)
    assert np.allclose(m.frame(drift=1.0).positions, m.system.positions)   # macro done
    r = m.run(max_iterations=1500)
    assert r.converged and m.arrival > 0.0
    assert np.allclose(r.final.positions, m.system.positions)


def test_a_sphere_shrinking_into_one_a_fifth_its_area_sheds_no_cloud():
    # most of the source must go; while the system has particles to spare the sparse-stray
    # removal never pauses (it paused at once before: 9.3 % loose at worst, now 1.7 %)
    src, dst = surfels.sphere(14.0), surfels.sphere(6.0)
    r = measure_morph(Morph(src, dst), every=50, max_iterations=3000, backface=False)
    assert r["converged"], r
    assert r["converged"] and r["worst_pieces"] <= 2, r
    assert r["worst_loose"] <= r["dst_loose"] + 0.02, r
    assert r["count_error"] <= 0.03 and r["hole"] <= 1.0 and r["max"] <= 0.75, r


def test_an_inside_out_patch_is_regrown_facing_out():
    # a patch of the source faces inwards: the nearest map leaves it in no pair (no morph
    # force turns it) and its own alignment holds it; late in the morph a particle facing
    # away from its nearest destination particle leaves and its place is grown back
    dst = surfels.sphere(8.0)
    src = dst.copy()
    cap = src.positions[:, 2] > 6.0
    src.normals[cap] *= -1.0
    r = Morph(src, dst, macro="none").run(max_iterations=600)
    assert r.converged, r.summary()
    assert flipped_fraction(r.final, dst) == 0.0
    assert abs(r.final.n - dst.n) <= 0.03 * dst.n


def test_a_sphere_morphs_onto_a_heterogeneous_scan_and_takes_its_sizes():
    # issue 16 item 4 at small size: the bunny scan merged by §7.1 (sizes 1-3), as
    # `surfels sample --hetero 0.25` makes it; the morph ends on it with its sizes, its
    # count, one piece, and covering the homogeneous surface the merge stood for (the
    # cover hold: 97.5 % before it), and its frames keep their sheet closed (size_room:
    # lowest closure 0.71 before it, the destination's own 0.89)
    pytest.importorskip("pymeshlab")
    from scipy.spatial import cKDTree

    from surfels.coverage import coverage
    from surfels.hetero import heterogeneous_stage
    from surfels.morph.specs import real_shape, sphere_for

    hom = real_shape("bunny", 0.12)
    dst = heterogeneous_stage(hom, 0.25, 20)
    assert dst.sizes.max() > 1.8 * dst.sizes.min()           # a heterogeneous destination
    m = Morph(sphere_for(hom), dst)
    r = measure_morph(m, every=50, max_iterations=3000, backface=False)
    assert r["converged"] and r["count_error"] <= 0.03, r
    assert r["mean"] <= 0.1 and r["max"] <= 0.75 and r["hole"] <= 1.0, r
    assert r["flipped"] <= 0.002 and r["worst_pieces"] <= r["dst_pieces"] + 3, r
    assert r["worst_closure"] >= 0.75 and r["worst_loose"] <= r["dst_loose"] + 0.02, r
    fin = m.frame(drift=1.0)
    j = cKDTree(dst.positions).query(fin.positions)[1]
    assert np.allclose(fin.sizes, dst.sizes[j], rtol=1e-3)   # the destination's sizes
    assert coverage(hom, fin).fraction >= 0.99               # 100 % (before the hold 97.5)


def test_a_sphere_onto_a_merged_bone_keeps_its_sheet_through_the_nearest_map():
    # the wedge growth matches particle for particle, so onto discs of sizes 1-3.5 it
    # matches counts, not areas: the sheet fell to a fifth of its count with 14 % of its
    # particles loose at worst (this case forced onto it: 0.140); auto takes the nearest
    # map wherever a side's sizes vary (0.005)
    pytest.importorskip("pymeshlab")
    from surfels.hetero import heterogeneous_stage
    from surfels.morph.spherical import uneven_sizes
    from surfels.morph.specs import real_shape, sphere_for

    hom = real_shape("bone", 0.5)
    dst = heterogeneous_stage(hom, 0.25, 10)
    src = sphere_for(hom)
    assert uneven_sizes(dst) and not uneven_sizes(src) and not uneven_sizes(hom)
    m = Morph(src, dst)
    assert m.correspondence_mode == "nearest"
    r = measure_morph(m, every=50, max_iterations=3000, backface=False)
    assert r["converged"] and r["count_error"] <= 0.03, r
    assert r["worst_loose"] <= r["dst_loose"] + 0.01 and r["worst_pieces"] <= r["dst_pieces"] + 3, r


def _merged_sphere():
    from surfels.hetero import heterogeneous_stage

    hom = surfels.sphere(12.0)
    return hom, heterogeneous_stage(hom, 0.25, 10)           # 699 -> 115, sizes 1-3.2


def test_a_heterogeneous_morph_ends_held_on_its_destination_discs():
    from surfels.coverage import coverage
    from surfels.morph.micro import one_to_one

    hom, dst = _merged_sphere()
    m = Morph(surfels.sphere(9.0), dst)
    r = m.run(max_iterations=3000)
    assert r.converged and m._hold_from is not None, r.summary()
    assert m.iteration - m._hold_from >= m.params.cover_hold   # converged after the glide
    j = one_to_one(m.pair_of, m.dst_pair, m.n_pairs)
    i = np.flatnonzero(j >= 0)
    assert np.array_equal(np.sort(j[i]), np.arange(dst.n))     # every place one-to-one
    off = np.linalg.norm(m.system.positions[i] - dst.positions[j[i]], axis=1)
    assert np.all(off <= m.params.cover_hold_rad * dst.radii[j[i]] + 1e-9), off.max()
    tilt = np.degrees(np.arccos(np.clip(np.sum(m.system.normals[i] * dst.normals[j[i]], 1), -1, 1)))
    assert np.all(tilt <= m.params.cover_hold_deg + 1e-6)
    assert np.allclose(m.system.sizes[i], dst.sizes[j[i]])
    assert coverage(hom, r.final).fraction >= 0.999
    free = Morph(surfels.sphere(9.0), dst, cover_hold=0)
    rf = free.run(max_iterations=3000)
    assert rf.converged and free._hold_from is None
    jf = one_to_one(free.pair_of, free.dst_pair, free.n_pairs)
    k = np.flatnonzero(jf >= 0)
    far = np.linalg.norm(free.system.positions[k] - dst.positions[jf[k]], axis=1) / dst.radii[jf[k]]
    assert far.max() > 10 * m.params.cover_hold_rad           # the physics' equilibrium
    assert coverage(hom, rf.final).fraction < 0.999


def test_a_held_morph_that_cannot_meet_the_tolerance_starts_its_hold_soon():
    # its physics holds the discs off the covering arrangement (the tolerance made
    # unreachable here): it settles after held_settle_window iterations at eps' cap, not
    # the homogeneous settle_window, and the hold brings the discs on
    _, dst = _merged_sphere()
    m = Morph(surfels.sphere(9.0), dst, tolerance_r=1e-4)
    r = m.run(max_iterations=3000)
    assert r.converged and m.settled and m._hold_from is not None, r.summary()
    eps = np.asarray(m.record.eps)
    cap = max(m.params.eps_final, m.params.eps_max)
    at_cap = int(np.argmax(eps >= cap)) + 1                     # the first iteration there
    assert eps[-1] >= cap
    waited = m._hold_from - at_cap
    assert m.params.held_settle_window <= waited < m.params.settle_window, waited


def test_a_homogeneous_morph_is_not_held():
    m = Morph(surfels.sphere(6.0), surfels.sphere(7.0))
    r = m.run(max_iterations=1500)
    assert r.converged and m._hold_from is None


def test_sizes_that_follow_the_room_keep_a_heterogeneous_morphs_frames_closed():
    _, dst = _merged_sphere()
    on = measure_morph(Morph(surfels.sphere(9.0), dst), every=50, max_iterations=3000,
                       backface=False)
    off = measure_morph(Morph(surfels.sphere(9.0), dst, size_room=False), every=50,
                        max_iterations=3000, backface=False)
    assert on["converged"] and off["converged"]
    assert on["worst_closure"] >= off["worst_closure"] + 0.1, (on, off)
    # (before a nearest map's orphans moved with their own neighbourhood, off was 21 % loose)
    assert on["worst_loose"] <= 0.05 and on["worst_loose"] < off["worst_loose"], (on, off)


def test_sheet_closure_sees_gaps_between_discs():
    from surfels.morph.metrics import sheet_closure

    sphere = surfels.sphere(10.0)
    assert sheet_closure(sphere) > 0.99
    torn = sphere.copy()
    torn.remove(np.abs(torn.positions[:, 2]) < 1.0)           # a band cut out
    assert sheet_closure(torn) < sheet_closure(sphere) - 0.03
    small = sphere.copy()                                     # every other disc shrunk
    small.sizes[::2] = 0.5
    assert sheet_closure(small) < 0.9
    spread = sphere.copy()                                    # the sheet stretched 1.3x
    spread.positions *= 1.3
    assert sheet_closure(spread) < 0.9
    assert sheet_closure(surfels.ParticleSystem(np.zeros((1, 3)), np.array([[0, 0, 1.0]]),
                                                np.ones(1))) == 1.0
    grown = measure_morph(Morph(surfels.sphere(6.0), surfels.sphere(7.0)), every=50,
                          max_iterations=1500, backface=False)
    assert 0.0 < grown["worst_closure"] <= min(grown["src_closure"], 1.0)
    assert grown["dst_closure"] > 0.99


def test_the_cover_hold_and_size_room_parameters_are_checked():
    from surfels.morph.params import MorphParams

    for bad in ({"cover_hold": 1.5}, {"cover_hold": -1}, {"cover_hold_rad": -0.1},
                {"cover_hold_deg": 91.0}, {"cover_hold_deg": float("nan")},
                {"size_room": "yes"}, {"held_settle_window": 1.5}):
        with pytest.raises(surfels.ValidationError):
            MorphParams(**bad)
    assert MorphParams(cover_hold=0, size_room=False).cover_hold == 0


def test_a_growing_morph_keeps_its_newborns_in_the_sheet():
    # sphere -> the scanned bunny, 979 -> 2,952 particles: at the thesis' eps the sheet
    # stretches faster than births fill it and the newborns at its tears leave as strays
    # (first 300 iterations: 49 % of the destination's count removed, the sheet at 60 % of
    # it); a growing morph starts at growing_epsilon (22 %, 79 %)
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape, sphere_for

    dst = real_shape("bunny", 0.35)
    src = sphere_for(dst)
    m = Morph(src, dst)
    assert m.eps == m.params.growing_epsilon < m.params.epsilon
    m.step(300)
    assert np.sum(m.record.deaths) <= 0.3 * dst.n, np.sum(m.record.deaths)
    assert m.system.n >= 0.7 * dst.n, m.system.n
    assert m.eps >= m.params.epsilon          # grown past half the count: the thesis' pace


def test_only_a_growing_morph_starts_at_growing_epsilon():
    same = Morph(surfels.sphere(8.0), surfels.sphere(9.0))
    assert same.eps == same.params.epsilon                     # 1.3x the particles
    big = Morph(surfels.sphere(4.0), surfels.sphere(9.0))      # 5x
    assert big.eps == big.params.growing_epsilon
    off = Morph(surfels.sphere(4.0), surfels.sphere(9.0), growing_ratio=0)
    assert off.eps == off.params.epsilon
    with pytest.raises(surfels.ValidationError):
        Morph(surfels.sphere(4.0), surfels.sphere(9.0), growing_epsilon=0)
    with pytest.raises(surfels.ValidationError, match="growing_ratio"):
        Morph(surfels.sphere(9.0), surfels.sphere(4.0), growing_ratio=0.5)   # would slow a shrink


def test_a_shrinking_morph_that_tears_at_its_first_step_starts_slow_until_it_has_shed():
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape, sphere_for

    same = Morph(surfels.sphere(9.0), surfels.sphere(8.0))       # 1.3x the area
    assert same.eps == same.params.epsilon and not same._shrinking
    for big in (9.0, 21.0, 30.0):                                 # 5x-9x: each set straight in
        m = Morph(surfels.sphere(big), surfels.sphere(big / 3 if big > 9 else 4.0))
        assert m._fusing and not m._shrinking and m.eps == m.params.epsilon
    src = real_shape("bunny", 0.35)                               # ears and paws onto a ball:
    dst = sphere_for(src)                                         # neighbours pulled apart
    m = Morph(src, dst, correspondence="wedge")                   # (by the wedge map)
    assert m._fusing and m._shrinking and m.eps == m.params.shrinking_epsilon < m.params.epsilon
    assert not Morph(src, dst, correspondence="wedge", tear_slowdown=0.5)._shrinking  # 3.7 %
    assert not Morph(src, dst, correspondence="wedge", shrinking_epsilon=1.0)._shrinking
    # 'auto' takes the spherical map there, which pulls no sheet apart: the thesis' pace
    auto = Morph(src, dst)
    assert auto.correspondence_mode == "spherical" and not auto._shrinking
    m.step(5)
    assert m._shrinking and m.eps == m.params.shrinking_epsilon
    # the full pace once the area is within shrinking_until of the destination's
    extra = m.system.n - int(m.params.shrinking_until * dst.n)
    dead = np.zeros(m.system.n, dtype=bool)
    dead[np.random.default_rng(0).choice(m.system.n, extra, replace=False)] = True
    m._remove_particles(dead)
    m._pace(m.system.n)
    assert not m._shrinking and m.eps >= m.params.epsilon
    with pytest.raises(surfels.ValidationError, match="shrinking_ratio"):
        Morph(surfels.sphere(9.0), surfels.sphere(4.0), shrinking_ratio=0.5)  # would slow a growth
    with pytest.raises(surfels.ValidationError, match="shrinking_until"):
        Morph(surfels.sphere(9.0), surfels.sphere(4.0), shrinking_until=0.9)
    with pytest.raises(surfels.ValidationError, match="shrinking_epsilon"):
        Morph(surfels.sphere(9.0), surfels.sphere(4.0), shrinking_epsilon=0)


def test_while_the_stray_removal_pauses_a_sets_spare_orphan_still_goes():
    dst = surfels.sphere(6.0)
    m = Morph(dst.copy(), dst, macro="none", stray_component=1)   # specks rule off
    s = m.system
    a, b, c = 0, 1, 2
    for i in (a, c):                      # two particles far off the sheet: loose
        s.positions[i] = s.positions[i] + 6.0 * s.normals[i]
    m.pair_of[a] = m.pair_of[b]           # a: an orphan in b's set, one source too many
    m.orphan[a] = True
    m.orphan[c] = True                    # c: an orphan alone in its set, none to spare
    m._refresh_destination_sets()
    cnt = np.bincount(m.pair_of[m.pair_of >= 0], minlength=m.n_pairs)
    assert cnt[m.pair_of[a]] > m.dst_count[m.pair_of[a]]
    assert cnt[m.pair_of[c]] <= m.dst_count[m.pair_of[c]]
    m._stray_debt = 10 ** 6               # the sparse-stray removal pauses
    keep = s.positions[c].copy()
    n0 = s.n
    assert m._strays(small_components=True) == 1
    assert s.n == n0 - 1 and m._stray_debt == 10 ** 6       # a went, owed by no one
    assert np.any(np.all(s.positions == keep, axis=1))      # c stays while paused


def test_a_torn_sheet_is_pulled_on_slowly_while_the_macro_runs():
    # a source with a tenth of its particles torn off (alone, far from the sheet): above
    # the destination's loose share + tear_slowdown the morph drops to growing_epsilon
    dst = surfels.sphere(8.0)
    src = dst.copy()
    rng = np.random.default_rng(3)
    torn = rng.random(src.n) < 0.1
    src.positions[torn] += 4.0 * src.normals[torn] + rng.normal(size=(int(torn.sum()), 3))
    src.translate([30.0, 0.0, 0.0])                           # a macro to run
    m = Morph(src, dst)
    assert m.eps == m.params.epsilon
    m.step(2)
    assert m.eps == m.params.growing_epsilon
    off = Morph(src, dst, tear_slowdown=0)
    off.step(2)
    assert off.eps == off.params.epsilon
    whole = dst.copy()
    whole.translate([30.0, 0.0, 0.0])
    calm = Morph(whole, dst)                                   # an untorn sheet keeps its pace
    calm.step(20)
    assert calm.eps == calm.params.epsilon


def test_a_merged_case_starts_from_its_homogeneous_rows_sphere():
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import case_shapes

    plain = case_shapes("sphere", "bunny", 0.12)
    merged = case_shapes("sphere", "bunny-merged", 0.12)
    assert np.array_equal(plain["sphere"].positions, merged["sphere"].positions)
    assert merged["bunny-merged"].n < 0.6 * plain["bunny"].n          # merged: fewer, larger
    assert merged["bunny-merged"].sizes.max() > 1.8
    with pytest.raises(surfels.ValidationError, match="real shape"):
        case_shapes("sphere", "sphere")


def test_a_real_volume_morphs_onto_a_real_scan_as_one_sheet():
    # issue 14 item 3 at small size: the MNI brain onto the scanned bunny (2,684 -> 2,530),
    # both folded, through their spherical images (README "Real shapes"); measured worst
    # frame 0.4 % loose (the destination's own 0.1 %), 1 piece; correspondence="wedge"
    # gives 6.1 % loose, back faces 26.9 %
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import case_shapes

    sh = case_shapes("brain", "bunny", 0.3)
    m = Morph(sh["brain"], sh["bunny"])
    assert m.correspondence_mode == "spherical"
    r = measure_morph(m, every=50, max_iterations=3000, backface=False)
    assert r["converged"] and r["iterations"] <= 3000 and r["count_error"] <= 0.03, r
    assert r["mean"] <= 0.1 and r["max"] <= 0.75 and r["hole"] <= 1.0 and r["flipped"] <= 0.002, r
    assert r["worst_loose"] <= r["dst_loose"] + 0.01, r
    assert r["worst_pieces"] <= r["dst_pieces"] + 3, r
    assert r["jump"] <= 0.1 and r["path"] <= 1.5, r


def test_measure_morph_reports_both_ends_figures():
    from surfels.morph.metrics import component_count, sparse_fraction

    two = surfels.ParticleSystem.concatenate([surfels.sphere(4.0, center=(-6.0, 0.0, 0.0)),
                                              surfels.sphere(4.0, center=(6.0, 0.0, 0.0))])
    two.remove(np.arange(two.n) % 7 == 0)                     # a sparser source than its end
    one = surfels.sphere(7.0)
    rep = measure_morph(Morph(two, one), every=50, max_iterations=100, backface=False)
    assert (rep["src_pieces"], rep["dst_pieces"]) == (2, 1)
    assert rep["src_loose"] == sparse_fraction(two) and rep["dst_loose"] == sparse_fraction(one)
    assert rep["src_pieces"] == component_count(two) and rep["worst_pieces"] >= 1
