"""The modeling tools (thesis 6.2): push / grow / select sphere, clamp, knife, drag."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

import surfels
from surfels.edit import delete_selection
from surfels.errors import ValidationError
from surfels.growth import interpolation_of
from surfels.system import R11, ParticleSystem
from surfels.tools.knife import cut_sides
from surfels.tools import (Clamp, Cut, Drag, Knife, PushSphere, SelectSphere, cut, drag,
                           fill_sphere_gaps, grow_sphere, install, knife_of, push_sphere, select_sphere, sweep)


def _components(s: ParticleSystem, reach: float = 1.3) -> int:
    pairs = surfels.neighbor_pairs(s.positions, s.sizes, cutoff=reach)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(s.n, s.n))
    return connected_components(graph, directed=False)[0]


# ------------------------------------------------------------ select sphere
def test_select_sphere_adds_or_replaces():
    s = surfels.plane(6, 6)
    inside = select_sphere(s, [0, 0, 0], 2.0)
    assert inside.sum() > 0
    np.testing.assert_array_equal(inside, np.linalg.norm(s.positions, axis=1) <= 2.0)
    far = select_sphere(s, s.positions[0], 0.1)
    assert s.selected.sum() == inside.sum() + far.sum()
    select_sphere(s, s.positions[0], 0.1, add=False)
    assert s.selected.sum() == 1
    with pytest.raises(ValidationError):
        select_sphere(s, [0, 0], 1.0)
    sim = surfels.Simulation(surfels.plane(8, 3))
    s2 = sim.system
    s2.selected[:] = False
    xs = s2.positions[:, 0]
    sweep(sim, SelectSphere([xs.min(), 0, 0], 1.0), [xs.max(), 0, 0], 20)
    assert s2.selected.sum() >= 8  # a swept tube of radius 1 along the middle row


# -------------------------------------------------------------- push sphere
def test_push_sphere_places_leading_hemisphere_on_surface():
    s = ParticleSystem([[0, 0, 0.5], [0, 0, -0.5], [3, 0, 0]], [[0, 0, 1]] * 3)
    placed = push_sphere(s, [0, 0, 0], 1.0, [0, 0, 1], trailing=False)
    assert placed.tolist() == [0]  # the trailing one and the outside one stay (thesis)
    np.testing.assert_allclose(s.positions[0], [0, 0, 1])
    np.testing.assert_allclose(s.normals[0], [0, 0, 1])
    np.testing.assert_allclose(s.positions[1], [0, 0, -0.5])
    assert push_sphere(s, [0, 0, 0], 1.0, [0, 0, 1]).tolist() == [1]  # by default: out too
    np.testing.assert_allclose(s.positions[1], [0, 0, -1])
    np.testing.assert_allclose(s.normals[1], [0, 0, 1])  # signed like the particle's own
    # pushed from the other side the normal keeps the particle's orientation
    s = ParticleSystem([[0, 0, -0.5]], [[0, 0, 1]])
    push_sphere(s, [0, 0, 0], 1.0, [0, 0, -1])
    np.testing.assert_allclose(s.positions[0], [0, 0, -1])
    np.testing.assert_allclose(s.normals[0], [0, 0, 1])


def test_push_sphere_dent_lies_on_the_sphere_and_the_rest_is_frozen():
    s = surfels.plane(16, 16)
    p0 = s.positions.copy()
    sim = surfels.Simulation(s)
    R = 5.0
    tool = PushSphere([0, 0, R + 0.5], R)
    touched = sweep(sim, tool, [0, 0, R - 2.5], 100, hold=False)
    c = tool.center
    foot = np.sqrt(R ** 2 - c[2] ** 2)  # the sphere's footprint on the original plane
    dent = np.linalg.norm(s.positions[:, :2] - c[:2], axis=1) < 0.8 * foot
    assert dent.sum() >= 8 and touched.sum() >= dent.sum()
    assert s.positions[dent, 2].min() < -2.0  # a real dent, 2.5 deep at the bottom
    err = np.abs(np.linalg.norm(s.positions[dent] - c, axis=1) - R) / R
    assert err.max() < 0.02
    assert np.all(s.normals[dent, 2] > 0.5)  # the sheet keeps its orientation
    moved = np.any(s.positions != p0, axis=1)
    assert moved.sum() < 0.5 * s.n  # the far sheet stayed frozen ...
    far = np.linalg.norm(p0[:, :2], axis=1) > foot + 3 * surfels.Params().heat_radius * R11
    assert not moved[far].any()  # ... bit for bit


def test_grow_sphere_makes_a_bump_with_no_gap():
    def bump(size):
        s = surfels.plane(16, 16)
        sim = surfels.Simulation(s)
        R = 4.0
        tool = PushSphere([0, 0, -R - 0.5], R, grow_size=size)
        sweep(sim, tool, [0, 0, 0], 200, hold=False)
        c = tool.center
        g = np.random.default_rng(0).normal(size=(20000, 3))
        g = c + R * g / np.linalg.norm(g, axis=1)[:, None]
        g = g[g[:, 2] > 0.5]  # the cap raised above the sheet
        gap = cKDTree(s.positions).query(g)[0].max() / R11
        return s, gap

    s, gap = bump(1.0)
    assert s.n > 256 and gap < 1.2
    assert surfels.neighbor_pairs(s.positions, s.sizes, cutoff=0.75).shape[0] == 0
    assert s.positions[:, 2].max() > 3.5  # the bump reaches the sphere's top (z = 4)
    plain, gap_push = bump(None)
    assert plain.n == 256 and gap_push > 1.2  # pushing alone tears the sheet open


def test_fill_sphere_gaps_puts_particles_on_the_sphere():
    R = 4.0
    # two particles on a sphere 2.2 r apart along a great circle
    t = 2.2 * R11 / R
    s = ParticleSystem([[0, 0, R], [R * np.sin(t), 0, R * np.cos(t)]],
                       [[0, 0, 1], [np.sin(t), 0, np.cos(t)]])
    new = fill_sphere_gaps(s, [0, 0, 0], R, [0, 0, 1], 1.0)
    assert new.size == 1
    assert np.linalg.norm(s.positions[new[0]]) == pytest.approx(R)
    np.testing.assert_allclose(s.normals[new[0]], s.positions[new[0]] / R)
    assert grow_sphere([0, 0, 0], 1.0, 0.5).grow_size == 0.5


# -------------------------------------------------------------------- clamp
def test_clamp_moves_its_particles_rigidly():
    s = surfels.plane(12, 12)
    sim = surfels.Simulation(s)
    x0 = s.positions[:, 0].min()
    clamp = Clamp([x0 + 2, 0, 0], 3.0)
    held = clamp.grab(sim)
    assert held.size >= 6
    d0 = pdist(s.positions[held])
    p0 = s.positions.copy()
    sweep(sim, clamp, [x0 + 2, 0, 4.0], 200, turn=([0, 1, 0], 30.0))
    np.testing.assert_allclose(pdist(s.positions[held]), d0, rtol=0, atol=1e-9)
    rot = surfels.rotation_matrix([0, 1, 0], 30.0)
    c0 = np.array([x0 + 2, 0, 0])
    np.testing.assert_allclose(s.positions[held], c0 + [0, 0, 4.0] + (p0[held] - c0) @ rot.T,
                               atol=1e-9)
    assert np.allclose(s.normals[held] @ [0, 0, 1], np.cos(np.radians(30)))
    others = np.setdiff1d(np.arange(s.n), held)
    assert np.any(np.linalg.norm(s.positions[others] - p0[others], axis=1) > 0.5)  # pulled along
    # a deletion renumbers the held particles
    s.selected[:] = False
    s.selected[others[:5]] = True
    kept = np.setdiff1d(np.arange(s.n), others[:5])
    delete_selection(sim)
    np.testing.assert_array_equal(clamp.indices, np.searchsorted(kept, held))
    clamp.release(sim)
    assert clamp.indices.size == 0 and s.active.sum() > 0


# -------------------------------------------------------------------- knife
def test_knife_cut_gives_two_components_that_do_not_heal():
    def run(keep_hook, stretch=False):
        s = surfels.plane(14, 10)
        sim = surfels.Simulation(s)
        if stretch:
            interpolation_of(sim).stretch = True
        c = cut(sim, [0.3, -20, 0], [0.3, 20, 0])
        assert isinstance(c, Cut)
        k = knife_of(sim)
        assert (k.labels[:, 0] > 0).sum() > 10 and (k.labels[:, 0] < 0).sum() > 10
        if not keep_hook:
            sim.hooks.remove(k)
        sim.step(400)
        return s

    assert _components(run(True)) == 2
    assert _components(run(True, stretch=True)) == 2  # stretching never bridges the cut
    assert _components(run(False)) == 1  # separation alone heals


def test_knife_only_cuts_along_its_stroke():
    def run(keep_hook):
        s = surfels.plane(14, 10)
        sim = surfels.Simulation(s)
        y = s.positions[:, 1]
        left = s.positions[:, 0] < 0.3
        low = y < -2.0
        cut(sim, [0.3, y.min() - 2, 0], [0.3, 0.0, 0])  # half way across
        if not keep_hook:
            sim.hooks.remove(knife_of(sim))
        sim.step(300)
        gap = cKDTree(s.positions[left & low]).query(s.positions[~left & low])[0].min()
        return s, gap / R11

    s, gap = run(True)
    assert _components(s) == 1  # a slit, not two pieces
    assert gap > 1.05  # its lips only touch (repel), they never bond again
    _, healed = run(False)
    assert healed < 1.0


def _mesh_pieces(mesh):
    import trimesh

    return len(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).split(only_watertight=False))


def test_a_mesh_keeps_the_knifes_rip_open():
    # 30 steps after the cut the two sides stand only about 2 r(1,1) apart, inside the
    # triangulation's reach: without the labels the mesh bridges the rip
    s = surfels.plane(14, 10)
    sim = surfels.Simulation(s)
    cut(sim, [0.3, -20, 0], [0.3, 20, 0])
    sim.step(30)
    sides = cut_sides(s)
    assert sides.shape == (s.n, 1) and np.array_equal(sides, knife_of(sim).labels)
    assert _mesh_pieces(surfels.triangulate(s)) == 1
    mesh = surfels.triangulate(s, apart=sides)
    assert _mesh_pieces(mesh) == 2
    side = sides[mesh.particle_index, 0]
    face_sides = side[mesh.faces]
    assert not np.any((face_sides.max(axis=1) > 0) & (face_sides.min(axis=1) < 0))
    # a half cut is a slit in one piece, and an uncut system has no labels
    t = surfels.plane(14, 10)
    sim2 = surfels.Simulation(t)
    y = t.positions[:, 1]
    cut(sim2, [0.3, y.min() - 2, 0], [0.3, 0.0, 0])
    sim2.step(30)
    m2 = surfels.triangulate(t, apart=cut_sides(t))
    assert _mesh_pieces(m2) == 1
    assert cut_sides(surfels.plane(4, 4)) is None
    with pytest.raises(ValidationError, match="apart"):
        surfels.triangulate(s, apart=np.zeros((3, 1)))


def test_a_cut_through_a_scanned_bunny_stays_open_in_its_mesh():
    pytest.importorskip("pymeshlab")
    from surfels.morph.specs import real_shape

    s = real_shape("bunny", 0.3)                       # 2,530 particles
    sim = surfels.Simulation(s)
    c, ext = s.positions.mean(axis=0), np.ptp(s.positions, axis=0)
    cut(sim, c - [0, ext[1], 0], c + [0, ext[1], 0], up=[0, 0, 1], depth=ext[2])
    sim.step(30)
    assert _mesh_pieces(surfels.triangulate(s)) == 1    # bridged without the labels
    q = surfels.triangulate(s, apart=cut_sides(s)).quality()
    assert q.components == 2 and q.boundary_edges > 0 and q.non_manifold_edges == 0


def test_triangulate_and_save_keep_a_scripts_cut_open(tmp_path, capsys):
    import trimesh

    ses = surfels.Session()
    ses.run_string(f'DEFAULT s=1\nANIMATE 10\nCUT 0.3 -20 0 TO 0.3 20 0\nANIMATE 30\n'
                   f'TRIANGULATE\nSAVE "{tmp_path / "cut.obj"}"\n')
    out = capsys.readouterr().out
    assert "2 component(s)" in out, out
    saved = trimesh.load(tmp_path / "cut.obj", force="mesh", process=False)
    assert len(saved.split(only_watertight=False)) == 2


def test_knife_labels_follow_added_and_removed_particles():
    s = surfels.plane(8, 4)
    sim = surfels.Simulation(s)
    k = knife_of(sim)
    cut(sim, [0, -10, 0], [0, 10, 0], gap=0.0)
    side = k.labels[:, 0].copy()
    s.add([[-0.5, 0, 0.0], [0.5, 0, 0.0]], [[0, 0, 1]] * 2)
    sim.step(1)
    assert k.labels[-2:, 0].tolist() == [-1, 1]
    s.selected[:] = False
    s.selected[:3] = True
    delete_selection(sim)
    np.testing.assert_array_equal(k.labels[: s.n - 2, 0], side[3:])
    assert k.severed(np.array([[s.n - 2, s.n - 1]])).tolist() == [True]
    with pytest.raises(ValidationError):
        cut(sim, [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValidationError):
        Cut([0, 0, 0], [1, 0, 0], [1, 0, 0], 1.0)  # blade along the stroke


def test_knife_labels_follow_a_removal_nobody_announced():
    """Particles removed behind the knife's back (here ``system.remove``, as the growth or
    the morph do) keep their own labels: the labels are a column of the system, not
    guessed again from the cuts' geometry."""
    s = surfels.plane(8, 4)
    sim = surfels.Simulation(s)
    cut(sim, [0, -10, 0], [0, 10, 0], gap=0.0)
    k = knife_of(sim)
    side = k.labels[:, 0].copy()
    s.positions[:, 0] *= -1.0        # every particle now lies on the other side
    s.remove([0, 5])
    np.testing.assert_array_equal(k.labels[:, 0], np.delete(side, [0, 5]))
    sim.step(1)                      # the hook acts on the same labels
    np.testing.assert_array_equal(k.labels[:, 0], np.delete(side, [0, 5]))


def test_knife_cancels_exactly_the_severed_pair_forces():
    # two particles across a cut, 1.2 r apart: no force at all between them
    s = ParticleSystem([[-0.6 * R11, 0, 0], [0.6 * R11, 0, 0]], [[0, 0, 1]] * 2)
    sim = surfels.Simulation(s)
    cut(sim, [0, -5, 0], [0, 5, 0], gap=0.0)
    sim.step(20)
    np.testing.assert_allclose(s.positions[:, 0], [-0.6 * R11, 0.6 * R11], atol=1e-12)
    # closer than r they still repel (the sides do not pass through each other)
    s2 = ParticleSystem([[-0.4 * R11, 0, 0], [0.4 * R11, 0, 0]], [[0, 0, 1]] * 2)
    sim2 = surfels.Simulation(s2)
    cut(sim2, [0, -5, 0], [0, 5, 0], gap=0.0)
    sim2.step(20)
    assert s2.positions[1, 0] - s2.positions[0, 0] > 0.8 * R11


# --------------------------------------------------------------------- drag
def test_drag_moves_the_selection_for_its_steps():
    s = surfels.plane(6, 6)
    sim = surfels.Simulation(s)
    s.selected[:] = False
    s.selected[:3] = True
    p0 = s.positions.copy()
    hook = drag(sim, [0, 0, 5.0], steps=30)
    sim.step(40)
    assert hook not in sim.hooks
    assert np.all(s.positions[:3, 2] > p0[:3, 2] + 0.1)
    assert np.all(s.positions[:3, 2] > s.positions[10:, 2].max())
    with pytest.raises(ValidationError):
        drag(sim, [0, 0, 1], steps=0)


def test_a_step_runs_creating_hooks_before_forcing_ones():
    from surfels.physics.hooks import Stage, ordered, stage_of

    sim = surfels.Simulation(surfels.plane(3, 3))
    k = Knife()
    install(sim, k)
    h = interpolation_of(sim)

    def other(sim):
        pass

    install(sim, other)
    install(sim, other)                     # once
    assert sim.hooks == [k, h, other]       # as added ...
    assert ordered(sim.hooks) == [h, other, k]   # ... run by stage
    assert [stage_of(x) for x in (k, h, other)] == [Stage.FORCE, Stage.EDIT, Stage.EDIT]
    assert stage_of(Drag([0, 0, 1], [0])) is Stage.FORCE


# ------------------------------------------------------------------- script
def test_script_tool_commands_replay_a_modeling_session():
    from surfels.errors import ScriptError

    ses = surfels.Session()
    ses.run_string("""
DEFAULT s=1
PUSH_SPHERE 0 0 4 RADIUS 3 TO 0 0 1.5 STEPS 40
""")
    s = ses.system
    d = np.linalg.norm(s.positions - [0, 0, 1.5], axis=1)
    assert s.positions[:, 2].min() < -1.0 and d.min() > 3 * (1 - 0.02)
    n0 = s.n
    ses.run_string("""
GROW_SPHERE 0 0 -4 RADIUS 3 TO 0 0 -1 STEPS 40 s=1
SELECT_SPHERE 0 0 2 RADIUS 3
UNORIENT
""")
    assert s.n > n0 and s.selected.any() and not s.oriented[s.selected].any()
    ses.run_string("""
ORIENT
SELECT ALL
COOL
SELECT NONE
HIGHLIGHT 4 0 0 SIZE = 1.5
HEAT SPREAD 0
""")
    assert s.oriented.all() and s.active.sum() == s.selected.sum() > 0
    ses.run_string("""
COOL ALL
CUT 0.3 -20 0 TO 0.3 20 0
CLAMP -6 0 0 RADIUS 2 TO -6 0 3 STEPS 10 TURN 0 1 0 ANGLE 10
""")
    sim = ses.simulation()
    assert any(isinstance(h, Knife) for h in sim.hooks)
    assert any(isinstance(h, Clamp) for h in sim.hooks)
    ses.run_string("RELEASE\nGROW_SIZE s=0.5\nGROW_PARTICLES 2 s=1\nSTRETCH_PARTICLES")
    assert not any(isinstance(h, Clamp) for h in sim.hooks)
    assert interpolation_of(sim).grow_size == 0.5
    for bad in ("PUSH_SPHERE 0 0 4 RADIUS 3 STEPS 10", "PUSH_SPHERE 0 0 RADIUS 3",
                "CUT 0 0 0 TO 0 0 0", "SELECT SOME", "DRAG 0 0 1 STEPS 0",
                "GROW_SPHERE 0 0 0 RADIUS 1 TO 0 0 1 STEPS 3",
                "CLAMP 100 100 100 RADIUS 1 TO 0 0 0 STEPS 2", "GROW_SIZE s=-1"):
        before = s.positions.copy(), s.n
        with pytest.raises(ScriptError):
            ses.run_string(bad)
        assert ses.system.n == before[1]


def test_stretch_stays_bounded_while_tools_crumple_the_sheet():
    # a dent, then a grow sphere from below that starts inside the dent: the sheet
    # crumples; stretching must fill gaps in the surface, not breed a cloud
    s = surfels.plane(16, 16)
    sim = surfels.Simulation(s)
    interpolation_of(sim).stretch = True
    sweep(sim, PushSphere([0, 0, 5.5], 5.0), [0, 0, 2.5], steps=100)
    sweep(sim, PushSphere([0, 0, -4.5], 4.0, grow_size=1.0), [0, 0, 0], steps=200)
    assert s.n < 1.3 * 256
    sim.step(100)
    assert s.n < 1.3 * 256


# ---------------------------------------------------------------- hardening (issue 21)
def test_a_move_from_far_away_takes_substeps_only_near_the_particles():
    # issue 21: PUSH_SPHERE 1e20 ... TO 0 -1.3 1.35 STEPS 4 split the move into 1e20 / 0.2
    # substeps; coordinates beyond 1e12 are refused, and a move from 1e11 away is
    # substepped only where it can touch a particle
    calls = []
    s = surfels.plane(10, 10)
    far = PushSphere([1e11, -1.56, 3.49], 1.33)
    real_apply = far.apply
    far.apply = lambda target, d: calls.append(1) or real_apply(target, d)
    far.move_to(s, [0.0, -1.3, 1.35])
    assert 0 < len(calls) < 200
    assert np.allclose(far.center, [0.0, -1.3, 1.35])
    near = PushSphere([0.0, -1.56, 3.49], 1.33)
    near.move_to(s.copy(), [0.0, -1.3, 1.35])  # inside the box: the old substeps exactly
    miss = PushSphere([50.0, 50.0, 50.0], 1.0)
    assert not miss.move_to(s, [60.0, 60.0, 60.0]).any()
    with pytest.raises(ValidationError, match="coordinate limit"):
        PushSphere([1e20, -1.56, 3.49], 1.33)


@pytest.mark.parametrize("text,match", [
    ("GROW_SPHERE 0 0 3 RADIUS 2 TO -1e308 0 0 STEPS 3 s=1", "coordinate limit"),  # OverflowError
    ("GROW_SPHERE 0 0 3 RADIUS 2 TO 0 0 1 STEPS 3 s=1e-320", "within"),  # ValueError
    ("PUSH_SPHERE 1e20 -1.56 3.49 RADIUS 1.33 TO 0 -1.3 1.35 STEPS 4", "coordinate limit"),
    ("PUSH_SPHERE 0 0 3 RADIUS 1e300 TO 0 0 1 STEPS 2", "at most"),
])
def test_tool_commands_refuse_out_of_range_numbers(text, match):
    from surfels.errors import ScriptError
    from surfels.session import Session

    s = Session()
    s.run_string("DEFAULT s=1")
    before = s.snapshot()
    with pytest.raises(ScriptError, match=match):
        s.run_string(text)
    assert s.snapshot() == before


def _refused_before_it_moves(setup: str, line: str, match: str):
    """Run ``setup`` in a Session, then ``line``: a ScriptError matching ``match`` within
    5 s of CPU that leaves the session as it was. Returns the session."""
    import time

    from surfels.errors import ScriptError
    from surfels.session import Session

    s = Session()
    s.run_string(setup)
    before = s.snapshot()
    cpu = time.process_time()
    with pytest.raises(ScriptError, match=match):
        s.run_string(line)
    assert time.process_time() - cpu < 5.0  # refused before it moves
    assert s.snapshot() == before
    return s


@pytest.mark.timeout(300)
def test_a_sweep_through_tiny_particles_is_bounded_as_a_whole():
    # the long fuzz run of 2026-12-21: the substep bound held per step, so STEPS 5 of
    # ~50,000 substeps each (0.25 x a radius of 4.3e-5) ran for 36-80 s
    s = _refused_before_it_moves(
        "DEFAULT s=5e-5\nDEFAULT s=.25",
        "PUSH_SPHERE 0 1e-320 -1 RADIUS 1.5 TO 2.816e-05 -6.289e-41 2 STEPS 5",
        r"path of 2.72 through the particles needs 250,941 substeps .* more than 100,000")
    s.run_string("PUSH_SPHERE 0 0 -1 RADIUS 1.5 TO 0 0 -0.9 STEPS 5")  # a short push runs


@pytest.mark.timeout(300)
def test_a_grow_sphere_of_tiny_particles_too_big_to_fill_is_refused_before_it_moves():
    # the long fuzz run of 2026-12-21: a grow sphere of radius 23 with s = 0.13 filled its
    # gaps with tens of thousands of particles, one substep at a time, for minutes
    from surfels.tools import MAX_GROW_SHELL, PushSphere

    _refused_before_it_moves(
        "MAKE_TORUS 25.43 1 SIZE = 1",
        "GROW_SPHERE -46.44 1.5 -0.8345 RADIUS 22.97 TO 11.22 0 0 STEPS 5 s=0.1347",
        r"grow sphere of radius 22.97 .* up to 140,652 particles .* more than 100,000")
    # the bound is the shell's capacity: just under it is a grow sphere, just over is not
    r = (MAX_GROW_SHELL * (np.sqrt(3) / 2) * (R11 * 0.5) ** 2 / (4 * np.pi)) ** 0.5
    PushSphere(np.zeros(3), 0.99 * r, grow_size=0.5)
    with pytest.raises(ValidationError, match="grow sphere"):
        PushSphere(np.zeros(3), 1.01 * r, grow_size=0.5)
    PushSphere(np.zeros(3), 1.01 * r)   # a push sphere creates nothing: no bound
