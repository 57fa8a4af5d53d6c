"""The coverage measure of issue 16 and the constraint that keeps coverage while settling."""

import numpy as np
import pytest

import surfels
from surfels.coverage import CoverageConstraint, coverage, covered_mask
from surfels.errors import ValidationError
from surfels.system import R11


def hex_sheet(n=12, size=1.0):
    """Touching discs on a triangular lattice (spacing 2 rad = r(s, s)), normals +z."""
    a = R11 * size
    j, i = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pos = np.stack([((i + 0.5 * (j % 2)) * a).ravel(), (j * a * np.sqrt(3) / 2).ravel(),
                    np.zeros(n * n)], axis=1)
    return surfels.ParticleSystem(pos, np.tile([0.0, 0.0, 1.0], (n * n, 1)), np.full(n * n, size))


def interior_points(sheet, count=4000, seed=0):
    """Random points of the plane well inside the sheet, as a size-1 reference system."""
    rng = np.random.default_rng(seed)
    lo, hi = sheet.positions.min(axis=0) + 3, sheet.positions.max(axis=0) - 3
    p = np.column_stack([rng.uniform(lo[0], hi[0], count), rng.uniform(lo[1], hi[1], count),
                         np.zeros(count)])
    return surfels.ParticleSystem(p, np.tile([0.0, 0.0, 1.0], (count, 1)), np.ones(count))


def test_a_hexagonal_sheet_of_touching_discs_covers_the_plane_at_1_16():
    sheet = hex_sheet()
    ref = interior_points(sheet)
    assert coverage(ref, sheet).fraction == 1.0
    # the sheet's covering radius is 2 rad / sqrt(3) = 1.1547 rad: a smaller reach misses
    assert coverage(ref, sheet, lateral=1.10).fraction < 1.0
    # dropping one disc opens a hole
    holed = sheet.copy()
    holed.remove(np.array([sheet.n // 2 + 6]))
    assert coverage(ref, holed).fraction < 1.0


def test_off_plane_reach_and_centre_distance_in_r11():
    sheet = hex_sheet()
    ref = interior_points(sheet)
    up = sheet.copy()
    up.positions[:, 2] += 0.4 * R11                          # within 0.5 r(1,1)
    c = coverage(ref, up)
    assert c.fraction == 1.0 and c.max_centre_distance == pytest.approx(0.4)
    up.positions[:, 2] += 0.2 * R11                          # 0.6 r(1,1): off every disc
    assert coverage(ref, up).fraction == 0.0


def test_world_units_decide_not_model_units():
    sheet = hex_sheet(size=2.0)
    ref = interior_points(sheet)
    scaled = sheet.copy()
    scaled.positions /= 2.0
    scaled.sizes /= 2.0
    scaled.scale = 2.0                                        # same world geometry
    a, b = coverage(ref, sheet), coverage(ref, scaled)
    assert a.fraction == b.fraction == 1.0
    np.testing.assert_allclose(a.centre_distance, b.centre_distance)
    mask = covered_mask(ref.positions, sheet.positions, sheet.normals, sheet.radii, 0.5, 1.16)
    np.testing.assert_array_equal(mask, a.covered)


def test_validation():
    s = hex_sheet(3)
    with pytest.raises(ValidationError, match="reference"):
        coverage(surfels.ParticleSystem.empty(), s)
    with pytest.raises(ValidationError, match="ParticleSystem"):
        coverage(s, np.zeros((3, 3)))
    with pytest.raises(ValidationError, match="lateral"):
        coverage(s, s, lateral=0)
    assert coverage(s, surfels.ParticleSystem.empty()).fraction == 0.0
    with pytest.raises(ValidationError, match="owner"):
        CoverageConstraint(s, s.positions, np.arange(s.n) + 1, R11)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_constraint_keeps_every_footprint_covered_whatever_the_moves(seed):
    """Wild random moves and turns, clamped by the hook: the footprint stays covered."""
    rng = np.random.default_rng(seed)
    ref = interior_points(hex_sheet(), 600, seed)
    het, owner = surfels.hetero.heterogenize_groups(ref, 0.2, max_ratio=None)
    assert coverage(ref, het).fraction == 1.0
    keep = CoverageConstraint(het, ref.positions, owner, R11, normals=ref.normals)
    moved = het.copy()
    moved.positions += rng.normal(0, 2.0, moved.positions.shape)
    nrm = moved.normals + rng.normal(0, 0.7, moved.normals.shape)
    moved.normals = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    assert coverage(ref, moved).fraction < 0.9
    keep.apply(moved)
    assert coverage(ref, moved).fraction == 1.0
    assert coverage(ref, moved).max_centre_distance <= 0.25 + 1e-9
