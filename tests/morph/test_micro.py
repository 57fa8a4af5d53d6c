"""Interpolation pieces (thesis §4.2.4-4.2.6): morph forces, birth, death."""

import numpy as np

import surfels
from surfels.morph.micro import births, deaths, morph_forces, pick_per_set, update_sweeps
from surfels.morph.morpher import _Destination
from surfels.morph.params import MorphParams
from surfels.system import R11

from numpy_reference import morph_forces_numpy


def test_morph_force_moves_eps_of_the_difference_per_step():
    # one pair of two source particles, destination center 10 units away along x
    pos = np.array([[0.0, 0, 0], [R11, 0, 0]])
    nrm = np.array([[0.0, 0, 1], [0, 0, 1]])
    pair_of = np.array([0, 0])
    dc = np.array([[10.0 + R11 / 2, 0, 0]])
    dn = np.array([[0.0, 1, 0]])
    sim = surfels.Simulation(surfels.ParticleSystem(pos, nrm))
    sim.dynamics = False
    gain = sim.params.damping / sim.params.dt
    f, g, resid, c, n = morph_forces(pos, nrm, np.ones(2), pair_of, dc, dn, 0.03, gain,
                                     np.full(2, 1e9))
    assert np.isclose(resid[0], 10.0)
    assert np.allclose(f, gain * 0.03 * np.array([[10.0, 0, 0]] * 2))
    assert np.allclose(g, gain * 0.03 * np.array([[0.0, 1, -1]] * 2))
    # capped: never more than max_step per iteration
    f2, *_ = morph_forces(pos, nrm, np.ones(2), pair_of, dc, dn, 0.5, gain, np.full(2, 0.2))
    assert np.allclose(np.linalg.norm(f2, axis=1), gain * 0.2)
    # steady drift under the damped integrator is eps * dc per step (EQ 3)
    drift = []
    for _ in range(300):
        before = sim.system.positions.copy()
        sim.add_force(f, None)
        sim.step(1)
        drift.append(sim.system.positions[0, 0] - before[0, 0])
    assert np.isclose(drift[-1], 0.03 * 10.0, rtol=0.02)


def test_sweep_update_eq2():
    s = np.array([[1.0, 0, 0]])
    d = np.array([[0.0, 1, 0]])
    n = np.array([[0.0, 0, 1]])
    out = update_sweeps(s, d, n, 0.5)
    assert np.allclose(out, [[1 / np.sqrt(2), 1 / np.sqrt(2), 0]])


def _sheet_with_hole():
    dst = surfels.plane(9, 9)
    centre = int(np.argmin(np.linalg.norm(dst.positions, axis=1)))
    src = dst.copy()
    src.remove([centre])
    return src, dst, centre


def test_birth_fills_an_empty_wedge_facing_an_unmatched_particle():
    src, dst, centre = _sheet_with_hole()
    # identity pairs for every particle but the missing one (destination index shift)
    d_index = np.delete(np.arange(dst.n), centre)
    pair_of = np.arange(src.n)
    dst_pair = -np.ones(dst.n, dtype=np.int64)
    dst_pair[d_index] = np.arange(src.n)
    sweeps = np.tile([1.0, 0, 0], (src.n, 1))
    p = MorphParams()
    pos, nrm, sz, parent, dj = births(src.positions, src.normals, src.sizes, pair_of, src.n,
                                      _Destination(dst, p.neighbor_r), dst_pair, sweeps, p)
    assert len(pos) == 1 and dj[0] == centre
    assert np.linalg.norm(pos[0] - dst.positions[centre]) < 0.35 * R11
    assert np.allclose(nrm[0], [0, 0, 1], atol=1e-9)
    # its parent neighbours the hole
    assert np.linalg.norm(src.positions[parent[0]] - dst.positions[centre]) < 1.2 * R11


def test_birth_refused_where_normals_scatter():
    src, dst, centre = _sheet_with_hole()
    rng = np.random.default_rng(0)
    src.normals = surfels.system.normalize_rows(rng.normal(size=src.normals.shape))
    d_index = np.delete(np.arange(dst.n), centre)
    dst_pair = -np.ones(dst.n, dtype=np.int64)
    dst_pair[d_index] = np.arange(src.n)
    p = MorphParams()
    out = births(src.positions, src.normals, src.sizes, np.arange(src.n), src.n,
                 _Destination(dst, p.neighbor_r), dst_pair, np.tile([1.0, 0, 0], (src.n, 1)), p)
    assert len(out[0]) == 0  # sigma > 0.7: no growth into a crumpled region


def test_death_removes_tightly_surrounded_candidates_only():
    rad = R11 / 2
    core = np.zeros((1, 3))
    close = 0.3 * rad * np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0]])
    far = np.array([[5.0, 0, 0], [5.0 + 0.3 * rad, 0, 0]])
    pos = np.concatenate([core, close, far])
    cand = np.zeros(len(pos), bool)
    cand[0] = True
    cand[-1] = True  # only one close particle: stays
    dead = deaths(pos, np.ones(len(pos)), cand, 0.4, 3)
    assert dead.tolist() == [True] + [False] * 5
    assert not deaths(pos, np.ones(len(pos)), np.zeros(len(pos), bool)).any()
    # a tight cluster of candidates is thinned, not wiped out
    cluster = 0.1 * rad * np.eye(3)
    pos2 = np.concatenate([np.zeros((1, 3)), cluster])
    d2 = deaths(pos2, np.ones(4), np.ones(4, bool), 0.4, 3)
    assert 1 <= d2.sum() < 4


def test_pick_per_set():
    labels = np.array([0, 0, 1, 1, 1, 2])
    score = np.array([1.0, 5.0, 2.0, 2.0, 0.0, 9.0])
    elig = np.array([True, True, True, True, True, False])
    assert pick_per_set(labels, score, elig).tolist() == [1, 2]


def test_compiled_morph_forces_are_numpys_bits():
    from surfels.morph.micro import morph_forces

    rng = np.random.default_rng(11)
    n, p = 400, 90
    pos = rng.normal(size=(n, 3)) * 5
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    pair_of = rng.integers(-1, p - 5, n)        # some particles in no pair, some sets empty
    dc = rng.normal(size=(p, 3)) * 3
    dn = rng.normal(size=(p, 3))
    dn /= np.linalg.norm(dn, axis=1)[:, None]
    sizes = 1.0 + rng.random(n)
    max_step = 0.3 * sizes                        # some steps capped, some not
    for eps, gain in ((0.05, 20.0), (0.7, 3.3), (2.0, 1.0)):
        f, g, resid, _, _ = morph_forces(pos, nrm, sizes, pair_of, dc, dn, eps, gain, max_step)
        rf, rg, rr, _, _ = morph_forces_numpy(pos, nrm, pair_of, dc, dn, eps, gain, max_step)
        assert f.tobytes() == rf.tobytes()
        np.testing.assert_array_equal(np.isnan(resid), np.isnan(rr))
        assert np.nan_to_num(resid).tobytes() == np.nan_to_num(rr).tobytes()
        # the normals facing away are turned along the great circle (not EQ 4's blend)
        ok = pair_of >= 0
        same = np.zeros(n, bool)
        same[np.flatnonzero(ok)] = np.einsum("ij,ij->i", nrm[ok], dn[pair_of[ok]]) >= 0
        same |= ~ok
        assert g[same].tobytes() == rg[same].tobytes()


def test_births_from_one_wide_list_equal_the_two_fresh_lists():
    """births' partitions list filtered out of the wide one gives the same births as the
    two fresh full_neighbors lists it replaced (the partitions only ask which wedges are
    filled, so the rows' order is free)."""
    import surfels
    from surfels.morph import Morph
    from surfels.morph.correspond import full_neighbors
    from surfels.morph.micro import _birth_kernel, births, linked_sets

    m = Morph(surfels.sphere(radius=9.0), surfels.torus(major=8, minor=3.5))
    checked = 0
    for _ in range(8):
        m.step(5)
        s, p = m.system, m.params
        if not (m.dst_pair < 0).any():
            continue
        may = np.ones(m.n_pairs, dtype=bool)
        got = births(s.positions, s.normals, s.sizes, m.pair_of, m.n_pairs, m._dst, m.dst_pair,
                     m.src_sweep, p, may_grow=may, dst_sweep=m.dst_sweep)
        sh, sn = linked_sets(m.pair_of, m.n_pairs)
        dh, dn = linked_sets(m.dst_pair, m.n_pairs)
        soff, snbr = full_neighbors(s.positions, s.sizes, p.neighbor_r, s.normals)
        woff, wnbr = full_neighbors(s.positions, s.sizes, 2.6)
        doff, dnbr = m._dst.neighbor_csr
        ref = _birth_kernel(s.positions, s.normals, s.sizes, sh, sn, soff, snbr, woff, wnbr,
                            m._dst.positions, m._dst.normals, m._dst.sizes, dh, dn, doff, dnbr,
                            m.dst_pair, m.src_sweep, m.dst_sweep, may, int(p.wedges),
                            float(p.birth_search_rad), float(p.birth_sigma_max),
                            float(p.birth_clearance_r), float(p.birth_link_r),
                            int(p.birth_min_links), max(1, int((m.dst_pair < 0).sum())))
        for a, b in zip(got, ref):
            assert a.tobytes() == b.tobytes()
        checked += len(ref[0])
    assert checked > 0   # some births were compared


def test_hold_on_brings_centres_normals_and_sizes_within_their_slack():
    from surfels.morph.micro import hold_on

    rng = np.random.default_rng(1)
    a_pos = rng.normal(size=(50, 3))
    a_nrm = rng.normal(size=(50, 3))
    a_nrm /= np.linalg.norm(a_nrm, axis=1, keepdims=True)
    a_sz = rng.uniform(1.0, 3.0, 50)
    pos = a_pos + rng.normal(size=(50, 3))
    nrm = rng.normal(size=(50, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm[0] = -a_nrm[0]                                    # exactly opposite: still turns
    sz = a_sz + rng.normal(size=50)
    reach = np.full(50, 0.3)
    before = pos.copy()
    hold_on(pos, nrm, sz, a_pos, a_nrm, a_sz, reach, np.radians(5.0), 0.1)
    off = np.linalg.norm(pos - a_pos, axis=1)
    assert np.all(off <= 0.3 + 1e-12)
    inside = np.linalg.norm(before - a_pos, axis=1) <= 0.3
    assert np.array_equal(pos[inside], before[inside])    # inside the slack: untouched
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    ang = np.degrees(np.arccos(np.clip(np.sum(nrm * a_nrm, axis=1), -1, 1)))
    assert np.all(ang <= 5.0 + 1e-9), ang.max()
    assert np.all(np.abs(sz - a_sz) <= 0.1 + 1e-12)


def test_one_to_one_names_the_destination_of_single_pairs_only():
    from surfels.morph.micro import one_to_one

    pair_of = np.array([0, 1, 1, 2, -1, 3])
    dst_pair = np.array([0, 1, 2, 2, -1, 3, 3])
    # set 0: 1 source, 1 destination (0); set 1: 2 sources; set 2: 2 destinations;
    # set 3: 1 source, 2 destinations
    assert one_to_one(pair_of, dst_pair, 4).tolist() == [0, -1, -1, -1, -1, -1]


def test_a_size_moves_only_into_the_room_its_neighbours_leave():
    from surfels.morph.micro import room_sizes, size_step

    sheet = surfels.plane(12, 12)                         # settled at the natural spacing
    room = room_sizes(sheet.positions, sheet.sizes)
    inner = np.linalg.norm(sheet.positions - sheet.positions.mean(0), axis=1) < 5.0
    assert np.allclose(room[inner], 1.0, atol=0.05)
    wide = room_sizes(1.5 * sheet.positions, sheet.sizes)   # spread 1.5x: room for size 2
    assert np.allclose(wide[inner], 2.0, atol=0.1)
    s = np.array([1.0, 1.0, 3.0, 3.0])
    target = np.array([3.0, 3.0, 1.0, 1.0])
    room = np.array([1.5, 5.0, 2.0, 0.5])
    out = size_step(s, target, 1.0, room)
    assert out.tolist() == [1.5, 3.0, 2.0, 1.0]           # up to the room, never past target
    assert size_step(s, target, 1.0, np.array([0.5, 0.5, 4.0, 4.0])).tolist() == s.tolist()
    assert np.allclose(size_step(s, target, 0.5), [2.0, 2.0, 2.0, 2.0])   # no room given


def test_linked_sets_lists_each_set_in_index_order():
    """head is each set's first element, next the following one of its set (-1 ends),
    as the stable argsort form built them."""
    from surfels.morph.micro import linked_sets

    rng = np.random.default_rng(9)
    for _ in range(20):
        lab = rng.integers(-1, 40, int(rng.integers(0, 300)))
        head, nxt = linked_sets(lab, 42)
        for k in range(42):
            walk, i = [], head[k]
            while i >= 0:
                walk.append(i)
                i = nxt[i]
            assert walk == np.flatnonzero(lab == k).tolist()
        assert np.all(nxt[lab < 0] == -1)
