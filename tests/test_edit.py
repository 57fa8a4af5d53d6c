"""The Edit menu (thesis 6.1.1): heat / cool / delete / unorient, select all / none, highlight."""

import numpy as np
import pytest

import surfels
from surfels.edit import (cool_selection, delete_selection, heat_selection, highlight,
                          orient_selection, select_all, select_none, unorient_selection)
from surfels.errors import ValidationError
from surfels.system import R11
from surfels.tools import Drag


def test_highlight_selects_within_radius_and_replaces():
    s = surfels.plane(8, 8)
    n = highlight(s, 0.0, 0.0, 0.0, 3.0)
    expect = np.linalg.norm(s.positions, axis=1) <= 3.0
    assert n == expect.sum() > 0
    np.testing.assert_array_equal(s.selected, expect)
    p = s.positions[0]
    assert highlight(s, p, radius=0.1) == 1  # replaces
    assert highlight(s, (0, 0, 0), radius=3.0, add=True) == expect.sum() + 1
    with pytest.raises(ValidationError):
        highlight(s, 0, 0, 0, -1.0)
    with pytest.raises(ValidationError):
        highlight(s, (0, np.nan, 0), radius=1.0)
    with pytest.raises(ValidationError):
        highlight("not a system", 0, 0, 0, 1.0)


def test_select_all_and_none():
    s = surfels.plane(4, 4)
    assert select_all(s) == 16 and s.selected.all()
    select_none(s)
    assert not s.selected.any()


def test_heat_selection_spreads_to_neighbors():
    s = surfels.plane(10, 10)
    s.active[:] = False
    centre = s.positions[44]
    highlight(s, centre, radius=0.5)
    assert s.selected.sum() == 1
    hot = heat_selection(s, spread=0.0)
    assert hot.sum() == 1 and s.active.sum() == 1
    hot = heat_selection(s, spread=1.5)
    d = np.linalg.norm(s.positions - centre, axis=1)
    np.testing.assert_array_equal(hot, d < 1.5 * R11)
    assert 6 <= hot.sum() <= 19
    sim = surfels.Simulation(s)
    s.active[:] = False
    hot = heat_selection(sim)  # the simulation's heat_radius
    assert hot.sum() == (d < sim.params.heat_radius * R11).sum()


def test_heating_a_patch_leaves_the_rest_bit_identical():
    """Acceptance: heat a patch, animate 1000 steps: the rest did not move at all."""
    rng = np.random.default_rng(0)
    s = surfels.plane(12, 12)
    s.positions[:, 2] += rng.normal(0, 0.2, s.n)  # something to settle
    sim = surfels.Simulation(s)
    select_all(s)
    cool_selection(sim)
    highlight(s, 0, 0, 0, 2.5)
    hot = heat_selection(sim)
    before = s.positions.copy(), s.normals.copy()
    sim.step(1000)
    np.testing.assert_array_equal(s.positions[~hot], before[0][~hot])
    np.testing.assert_array_equal(s.normals[~hot], before[1][~hot])
    assert np.abs(s.positions[hot, 2] - before[0][hot, 2]).max() > 0.01  # the patch moved


def test_cool_selection_freezes_and_zeroes_velocity():
    s = surfels.plane(5, 5)
    s.velocities[:] = 1.0
    s.selected[:3] = True
    assert cool_selection(s) == 3
    assert not s.active[:3].any() and s.active[3:].all()
    assert np.all(s.velocities[:3] == 0) and np.all(s.velocities[3:] == 1)


def test_delete_selection_removes_and_renumbers_hooks():
    s = surfels.plane(5, 5)
    sim = surfels.Simulation(s)
    drag_hook = Drag([0, 0, 1], [2, 10, 20])
    sim.hooks.append(drag_hook)
    s.selected[[0, 1, 10]] = True
    pos_kept = s.positions[~s.selected].copy()
    assert delete_selection(sim) == 3
    assert s.n == 22 and not s.selected.any()
    np.testing.assert_array_equal(s.positions, pos_kept)
    assert drag_hook.indices.tolist() == [0, 17]
    assert delete_selection(sim) == 0


def test_unorient_selection_turns_off_orientation_forces():
    # a tilted particle beside a flat one: oriented it straightens, unoriented it stays
    def tilt_after(unorient):
        s = surfels.ParticleSystem([[0, 0, 0], [R11, 0, 0]], [[0, 0, 1], [0.5, 0, 1]])
        s.selected[1] = True
        if unorient:
            assert unorient_selection(s) == 1
        sim = surfels.Simulation(s)
        sim.step(50)
        return float(np.degrees(np.arccos(np.clip(s.normals[1] @ s.normals[0], -1, 1))))

    assert tilt_after(True) == pytest.approx(np.degrees(np.arctan(0.5)), abs=1e-9)
    assert tilt_after(False) < 20.0
    s = surfels.plane(2, 2)
    s.selected[:] = True
    unorient_selection(s)
    assert orient_selection(s) == 4 and s.oriented.all()
