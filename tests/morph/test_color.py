"""Colors and attributes through the morph (issue 23 item 4, surfels/morph/looks.py)."""

import numpy as np
import pytest

import surfels
from surfels.morph import Morph
from surfels.morph.looks import UNCOLORED, parent_looks, progress, trip_for
from surfels.render.colors import PALETTE

RED, BLUE = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])


def _red_sphere_blue_torus(**kw):
    src = surfels.sphere(6.0)
    src.set_colors(RED)
    dst = surfels.torus(6.0, 2.4)
    dst.set_colors(BLUE)
    return Morph(src, dst, epsilon=0.3, **kw), dst


@pytest.fixture(scope="module")
def red_to_blue(tmp_path_factory):
    """The red sphere -> blue torus morph run to convergence with a frame every 10
    iterations; every birth is recorded with the colors of its parent set just before."""
    out = tmp_path_factory.mktemp("red_blue")
    m, dst = _red_sphere_blue_torus()
    births = []
    add = m._add_particles

    def recording_add(pos, nrm, sz, parent, dst_j):
        # the parent set's mean color, computed here from the system as it stands
        before = m.system.colors.copy()
        pair = m.pair_of.copy()
        want = np.array([before[pair == k].mean(axis=0) if np.any(pair == k) else np.nan * RED
                         for k in np.asarray(parent)]).reshape(-1, 3)
        n0 = m.system.n
        k = add(pos, nrm, sz, parent, dst_j)
        births.append((m.iteration, np.arange(n0, n0 + k), want, m.system.colors[n0:].copy()))
        return k

    m._add_particles = recording_add
    res = m.run(every=10, out_dir=out)
    return m, dst, res, births


def test_red_sphere_to_blue_torus_blends_on_the_segment_and_ends_blue(red_to_blue):
    m, dst, res, _ = red_to_blue
    assert res.converged and 100 <= m.system.n <= 400
    fractions = []
    for path in res.frames:   # the written frames, as a viewer reads them (uchar colors)
        c = surfels.load(path).colors
        assert c is not None
        # on the red-blue segment: no green, red + blue = 1 (within the uchar rounding)
        assert np.abs(c[:, 1]).max() <= 1 / 255 and np.abs(c[:, 0] + c[:, 2] - 1).max() <= 1.5 / 255
        fractions.append(float(c[:, 2].mean()))   # the blend fraction is the blue share
    f = np.array(fractions)
    assert f[0] == 0.0 and np.all(np.diff(f) >= 0.0), np.round(f, 3)
    assert np.count_nonzero(np.diff(f) > 0) >= 0.8 * (f.size - 1)   # it rises, not jumps
    final = surfels.load(res.frames[-1])
    assert np.abs(final.colors - BLUE).max() <= 2 / 255
    assert np.abs(surfels.load(res.frames[-1].parent / "final.ply").colors - BLUE).max() <= 2 / 255


def test_a_newborn_takes_its_parent_sets_color(red_to_blue):
    m, _, res, births = red_to_blue
    assert int(np.sum(res.record.births)) > 20 and births
    mid = [b for b in births if b[1].size and 0 < b[2][:, 2].min() and b[2][:, 2].max() < 0.99]
    assert mid, "no birth while the parents were between red and blue"
    for _, rows, want, got in births:
        ok = np.isfinite(want[:, 0])
        assert np.allclose(got[ok], want[ok], atol=1e-9)


def test_the_blend_follows_progress_not_the_iteration_count():
    """Two morphs after the same 20 iterations: the faster one (eps 0.3 against 0.05) has
    come further and is bluer; an iteration-driven blend would make them equal."""
    means = []
    for eps in (0.05, 0.3):
        m, _ = _red_sphere_blue_torus(macro="none")
        m.eps = eps
        m.step(20)
        means.append(float(m.frame().colors[:, 2].mean()))
    assert 0.0 < means[0] < 0.8 * means[1] < 1.0, means


def test_uncolored_sides_count_as_the_default_render_color():
    assert np.allclose(UNCOLORED, PALETTE[0], atol=1e-3)
    src, dst = surfels.sphere(4.0), surfels.torus(4.0, 1.6)
    dst.set_colors(BLUE)
    m = Morph(src, dst, macro="none", epsilon=0.3)
    assert np.allclose(m.frame().colors, UNCOLORED)      # frame 0: the uncolored source
    m.step(10)
    c = m.frame().colors   # between the default color and blue
    t = (c - UNCOLORED) @ (BLUE - UNCOLORED) / np.sum((BLUE - UNCOLORED) ** 2)
    assert np.allclose(c, UNCOLORED + np.clip(t, 0, 1)[:, None] * (BLUE - UNCOLORED), atol=1e-9)
    assert t.min() >= -1e-9 and t.max() > 0.3   # under way
    src.set_colors(RED)
    res = Morph(src, surfels.torus(4.0, 1.6), macro="none", epsilon=0.3).run(max_iterations=800)
    assert res.converged and np.allclose(res.final.colors, UNCOLORED)   # fades to the default


def test_a_morph_without_looks_builds_nothing_and_frames_stay_uncolored():
    m = Morph(surfels.sphere(4.0), surfels.torus(4.0, 1.6))
    assert m._looks is None
    m.step(5)
    assert m.frame().colors is None and m.frame().attributes == {}


def test_attributes_blend_where_both_sides_have_them():
    src, dst = surfels.sphere(4.0), surfels.torus(4.0, 1.6)
    src.set_attribute("heat", np.zeros(src.n))
    src.set_attribute("only_src", np.full(src.n, 7.0))
    dst.set_attribute("heat", np.full(dst.n, 10.0))
    dst.set_attribute("only_dst", np.ones(dst.n))
    m = Morph(src, dst, macro="none", epsilon=0.3)
    assert m._looks is not None and m.frame().colors is None   # no colors made up
    m.step(10)
    fr = m.frame()
    assert set(fr.attributes) == {"heat", "only_src"}
    assert np.all(fr.attributes["only_src"] == 7.0)          # carried as it is
    heat = fr.attributes["heat"]
    assert 0.0 <= heat.min() and heat.max() <= 10.0 and 0.5 < heat.mean() < 9.5
    res = m.run(max_iterations=800)
    assert res.converged and np.allclose(res.final.attributes["heat"], 10.0)


def test_progress_and_trip_functions():
    r = np.array([4.0, 2.0, 0.05, 0.05, 3.0])
    trip = np.array([4.0, 4.0, 4.0, 0.05, 1.0])
    tol = np.full(5, 0.1)
    p = progress(r, trip, tol)
    assert np.allclose(p, [0.0, 2.0 / 3.9, 1.0, 1.0, 0.0])
    w = np.array([0.0, 0.3, 0.9])
    r = np.array([2.0, 2.0, 1.0])
    tol = np.full(3, 0.1)
    assert np.allclose(progress(r, trip_for(r, w, tol), tol), w)   # a newborn goes on from w


def test_parent_looks_take_the_parent_sets_mean_else_the_nearest():
    pair = np.array([0, 0, 1, -1])
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [5, 0, 0], [9, 0, 0]])
    vals = np.array([[0.0, 1.0], [1.0, 1.0], [0.5, 0.0], [0.2, 0.2]])
    w = np.array([0.2, 0.4, 0.9, 0.0])
    got_v, got_w = parent_looks(pair, 3, np.array([0, 1, 2]), pos,
                                np.array([[0.5, 0, 0], [5, 1, 0], [8.5, 0, 0]]), vals, w)
    assert np.allclose(got_v, [[0.5, 1.0], [0.5, 0.0], [0.2, 0.2]])   # set 2 empty: nearest
    assert np.allclose(got_w, [0.3, 0.9, 0.0])


def test_remaining_distances_are_the_shown_set_centres_distances():
    # the compiled pass against its definition: set means of the paired particles, shown
    # through the macro's display at a fraction, to the destination set centres
    from scipy.spatial.transform import Rotation

    from surfels.morph.looks import remaining_distances
    from surfels.morph.macro import MacroTransform
    from surfels.morph.micro import set_means

    rng = np.random.default_rng(3)
    pos = rng.normal(size=(500, 3)) * 5
    pair = rng.integers(-1, 60, size=500)
    pair[pair == 7] = -1   # an empty set
    dst_c = rng.normal(size=(60, 3)) * 5
    mac = MacroTransform(Rotation.from_rotvec([0.4, -0.2, 0.9]).as_matrix(),
                         np.array([1.0, 2.0, 3.0]), np.array([-2.0, 0.5, 1.0]))
    center = pos.mean(axis=0)
    got = remaining_distances(pair, pos, dst_c, *mac.display_map(0.37, center, 0.6))
    shown = mac.display(set_means(pair, pos, 60)[1], 0.37, center=center, drift=0.6)
    want = np.linalg.norm(shown - dst_c, axis=1)[np.maximum(pair, 0)]
    assert np.isnan(got[pair < 0]).all()
    np.testing.assert_allclose(got[pair >= 0], want[pair >= 0], rtol=1e-12, atol=1e-12)
