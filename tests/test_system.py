"""ParticleSystem validation, editing and rigid transforms."""

import numpy as np
import pytest

import surfels as sf


def make(n=5):
    rng = np.random.default_rng(0)
    return sf.ParticleSystem(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), np.arange(1, n + 1))


def test_construction_normalizes_and_defaults():
    s = sf.ParticleSystem([[0, 0, 0], [1, 0, 0]], [[0, 0, 2], [3, 0, 0]])
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert s.sizes.tolist() == [1.0, 1.0]
    assert s.active.all() and s.oriented.all() and not s.selected.any()
    assert s.velocities.shape == (2, 3)


@pytest.mark.parametrize("kwargs, words", [
    (dict(positions=[[0, 0]], normals=[[0, 0, 1]]), "shape"),
    (dict(positions=[[0, 0, np.nan]], normals=[[0, 0, 1]]), "non-finite"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 0]]), "zero"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 1]], sizes=[-1.0]), "> 0"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 1], [0, 0, 1]]), "rows"),
    (dict(positions="abc", normals=[[0, 0, 1]]), "numeric"),
])
def test_bad_input_raises_surfels_error(kwargs, words):
    with pytest.raises(sf.ValidationError, match=words):
        sf.ParticleSystem(**kwargs)


def test_add_remove_subset_copy_concatenate():
    s = make(5)
    idx = s.add([[9, 9, 9]], [[0, 1, 0]], 2.0, selected=True)
    assert idx.tolist() == [5] and s.n == 6 and s.selected[5] and s.sizes[5] == 2.0
    c = s.copy()
    c.positions[0] += 1
    assert not np.allclose(c.positions[0], s.positions[0])
    sub = s.subset(s.sizes > 3)
    assert sub.sizes.tolist() == [4.0, 5.0]
    s.remove([0, 1])
    assert s.n == 4 and s.sizes[0] == 3.0
    both = sf.ParticleSystem.concatenate([s, sub])
    assert both.n == 6
    with pytest.raises(sf.ValidationError):
        s.remove([99])


def test_rotate_about_centroid_and_translate():
    s = sf.ParticleSystem([[1, 0, 0], [3, 0, 0]], [[1, 0, 0], [1, 0, 0]])
    s.rotate([0, 0, 1], 90)
    np.testing.assert_allclose(s.positions, [[2, -1, 0], [2, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(s.normals, [[0, 1, 0], [0, 1, 0]], atol=1e-12)
    s.translate([1, 1, 1])
    np.testing.assert_allclose(s.centroid, [3, 1, 1])
    with pytest.raises(sf.ValidationError):
        s.rotate([0, 0, 0], 10)


def test_rotation_matrix_is_orthonormal():
    r = sf.rotation_matrix([1, 2, 3], 71)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


# ---------------------------------------------------------------- colors and attributes
def colored(n=6):
    rng = np.random.default_rng(3)
    pos = rng.uniform(-5, 5, (n, 3))
    cols = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    return sf.ParticleSystem(pos, np.tile([0.0, 0, 1], (n, 1)), colors=cols,
                             attributes={"label": np.arange(n, dtype=float)})


def test_colors_uint8_become_unit_floats_and_bad_colors_raise():
    s = colored()
    assert s.colors.dtype == np.float64 and 0 <= s.colors.min() and s.colors.max() <= 1
    assert sf.ParticleSystem(np.zeros((0, 3)), np.zeros((0, 3))).colors is None
    for bad, words in [(np.full((6, 3), 1.5), r"\[0, 1\]"), (np.zeros((5, 3)), "rows"),
                       (np.zeros((6, 2)), "shape")]:
        with pytest.raises(sf.ValidationError, match=words):
            sf.ParticleSystem(s.positions, s.normals, colors=bad)
    with pytest.raises(sf.ValidationError, match="identifier"):
        sf.ParticleSystem(s.positions, s.normals, attributes={"red": np.zeros(6)})
    with pytest.raises(sf.ValidationError, match="shape"):
        sf.ParticleSystem(s.positions, s.normals, attributes={"t": np.zeros(5)})


def test_looks_follow_their_particles_through_every_edit():
    s = colored()
    key = s.attributes["label"].astype(int)  # row -> original particle
    ref_col = s.colors.copy()
    s.remove([1, 4])
    key = s.attributes["label"].astype(int)
    np.testing.assert_array_equal(s.colors, ref_col[key])
    sub = s.subset([3, 0])
    np.testing.assert_array_equal(sub.colors, ref_col[sub.attributes["label"].astype(int)])
    c = s.copy()
    c.colors[0] = 0.0
    assert s.colors[0].tolist() == ref_col[key[0]].tolist()
    both = sf.ParticleSystem.concatenate([s, sub])
    np.testing.assert_array_equal(both.colors, ref_col[both.attributes["label"].astype(int)])


def test_add_takes_given_parents_or_nearest_look():
    s = colored()
    near = s.positions[2] + 0.01
    s.add([near], [[0, 0, 1]])  # no look given: the nearest particle's
    np.testing.assert_array_equal(s.colors[-1], s.colors[2])
    assert s.attributes["label"][-1] == 2.0
    s.add([[50, 50, 50]], [[0, 0, 1]], parents=[4])  # a birth: the parent's
    np.testing.assert_array_equal(s.colors[-1], s.colors[4])
    assert s.attributes["label"][-1] == 4.0
    s.add([[0, 0, 0]], [[0, 0, 1]], colors=[255, 0, 0], attributes={"label": 9.0})
    assert s.colors[-1].tolist() == [1.0, 0.0, 0.0] and s.attributes["label"][-1] == 9.0
    i = s.append_one(s.positions[0] + 0.001, np.array([0, 0, 1.0]), 1.0)
    np.testing.assert_array_equal(s.colors[i], s.colors[0])
    assert s.colors.shape == (s.n, 3) and s.attributes["label"].shape == (s.n,)


def test_system_without_looks_stays_without():
    s = make(5)
    s.add([[9, 9, 9]], [[0, 1, 0]])
    s.remove([0])
    assert s.colors is None and s.attributes == {} and not s.has_looks
    s.add([[1, 1, 1]], [[0, 1, 0]], colors=[0, 255, 0])  # a colored arrival: the rest grey
    assert s.colors.shape == (s.n, 3) and s.colors[0].tolist() == [0.5] * 3
    assert s.colors[-1].tolist() == [0.0, 1.0, 0.0]


def test_grow_births_take_the_parents_colors_and_stretch_the_pairs_mean():
    from scipy.spatial import cKDTree

    from surfels.growth import grow, stretch

    full = sf.plane(8, 8)
    left = full.positions[:, 0] < 0
    full.set_colors(np.where(left[:, None], [1.0, 0, 0], [0, 0, 1.0]))
    full.set_attribute("side", left.astype(float))
    hole = np.linalg.norm(full.positions[:, :2], axis=1) < 2.6
    s = full.subset(~hole)
    s.selected[:] = np.linalg.norm(s.positions[:, :2], axis=1) < 4.5
    n0 = s.n
    parents_tree = cKDTree(s.positions.copy())
    old = s.colors.copy()
    new = grow(s, select_new=True, within=(np.zeros(3), 4.5))
    assert len(new) > 0 and s.colors.shape == (s.n, 3)
    # every newborn is red or blue (a parent's colour), never a blend, and its side
    # attribute agrees with its colour
    assert set(map(tuple, s.colors[n0:])) <= {(1.0, 0.0, 0.0), (0.0, 0.0, 1.0)}
    np.testing.assert_array_equal(s.attributes["side"][n0:], s.colors[n0:, 0])
    # ... and a parent is near: some old particle within r(1,1) has the same colour
    near = parents_tree.query_ball_point(s.positions[n0:], 1.1 * sf.system.R11)
    assert all(any((old[j] == s.colors[n0 + k]).all() for j in js) for k, js in enumerate(near))
    pair = sf.ParticleSystem([[0, 0, 0], [2.0 * sf.system.R11, 0, 0]], [[0, 0, 1], [0, 0, 1]],
                             colors=[[1.0, 0, 0], [0, 0, 1.0]], attributes={"t": [0.0, 4.0]})
    assert stretch(pair).tolist() == [2]
    np.testing.assert_allclose(pair.colors[2], [0.5, 0, 0.5])
    assert pair.attributes["t"][2] == 2.0


def test_removal_keeps_looks_in_step_with_the_particles():
    from surfels.edit import delete_selection

    s = colored(10)
    s.selected[[2, 5, 7]] = True
    label_before = s.attributes["label"].copy()
    col_before = s.colors.copy()
    assert delete_selection(s) == 3
    keep = np.setdiff1d(np.arange(10), [2, 5, 7])
    np.testing.assert_array_equal(s.attributes["label"], label_before[keep])
    np.testing.assert_array_equal(s.colors, col_before[keep])


def test_assign_copies_every_array_and_the_looks_into_the_same_object():
    s, frame = make(3), colored(5)
    same = s
    v = s.version
    s.assign(frame)
    assert same is s and s.n == 5 and s.version == v + 1
    np.testing.assert_array_equal(s.colors, frame.colors)
    frame.colors[0] = 0.0
    frame.attributes["label"][0] = -1
    assert s.colors[0].tolist() != [0.0, 0.0, 0.0] and s.attributes["label"][0] == 0.0


def test_registered_columns_follow_every_add_and_remove():
    """A tool's per-particle column stays in step with the particle set, whoever edits it:
    ``remove`` drops rows, ``add`` / ``extend`` / ``append_one`` fill new ones (a value,
    or a function of the system before the append and the new positions)."""
    from surfels.columns import NearestRows

    s = sf.plane(3, 3)
    s.add_column("mark", np.arange(9) * 10, fill=-1)
    s.add_column("side", np.where(s.positions[:, 0] < 0, 1, 2), fill=NearestRows("side"))
    s.add([[-50.0, 0, 0], [50.0, 0, 0]], [[0, 0, 1]] * 2)
    s.append_one((-60.0, 1.0, 0.0), (0.0, 0.0, 1.0), 1.0)
    s.extend(sf.ParticleSystem([[70.0, 0, 0]], [[0, 0, 1]]))
    assert s.column("mark").tolist() == [0, 10, 20, 30, 40, 50, 60, 70, 80, -1, -1, -1, -1]
    assert s.column("side")[9:].tolist() == [1, 2, 1, 2]     # the nearest old particle's
    s.remove([0, 9, 12])
    assert s.column("mark").tolist() == [10, 20, 30, 40, 50, 60, 70, 80, -1, -1]
    assert s.column("side").shape == (s.n,)
    copy = s.copy()
    assert copy.column("mark") is None                      # a copy is another system
    s.set_column("mark", np.zeros(s.n, dtype=int))
    s.drop_column("mark")
    assert s.column("mark") is None
    with pytest.raises(sf.ValidationError, match="rows"):
        s.add_column("bad", np.zeros(3))


def test_columns_roll_back_with_a_failed_command():
    from surfels.script.commands import register_command, unregister_command
    from surfels.session import Session

    sess = Session()
    sess.run_string("MAKE_SPHERE s=1 RADIUS_EQUAL 3")
    s = sess.system
    s.add_column("mark", np.arange(s.n), fill=7)
    before = s.column("mark")

    def grows_then_fails(session, command):
        session.system.remove([0, 1])
        session.system.add([[40.0, 0, 0]], [[0, 0, 1]])
        raise command.error("failed on purpose")

    register_command("GROW_AND_FAIL", grows_then_fails)
    try:
        with pytest.raises(sf.ScriptError):
            sess.run_string("GROW_AND_FAIL")
    finally:
        unregister_command("GROW_AND_FAIL")
    np.testing.assert_array_equal(s.column("mark"), before)
    assert s.column("mark").shape == (s.n,)
