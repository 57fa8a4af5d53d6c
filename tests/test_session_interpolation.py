"""INTERPOLATION toggles act during a plain ANIMATE, and PARTICLE DELETE keeps tools in step."""

import numpy as np

import surfels as sf


def gapped_session(stretch: bool) -> sf.Session:
    s = sf.Session()
    s.run_string("DEFAULT s=1\n")
    sheet = s.system
    # open a gap: pull the right half 1.6 spacings away
    right = sheet.positions[:, 0] > 0
    sheet.positions[right, 0] += 1.6 * sf.rest_spacing()
    s.run_string(f"INTERPOLATION STRETCH {'MOPS_ON' if stretch else 'MOPS_OFF'}\nANIMATE 5\n")
    return s


def test_stretch_toggle_fills_a_gap_during_animate():
    assert gapped_session(True).particle_count() > 100
    assert gapped_session(False).particle_count() == 100


def test_particle_delete_removes_the_highlighted_particles():
    s = sf.Session()
    s.run_string("DEFAULT s=1\nHIGHLIGHT 0 0 0 SIZE = 3\n")
    chosen = s.system.selected.copy()
    keep = s.system.positions[~chosen].copy()
    s.run_string("PARTICLE DELETE\n")
    assert s.particle_count() == 100 - chosen.sum() and chosen.sum() > 0
    np.testing.assert_array_equal(s.system.positions, keep)
