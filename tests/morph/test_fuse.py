"""Face-to-face walls fuse while a morph has particles to spare (MorphParams.fuse_r)."""

import surfels
from surfels.morph import Morph
from surfels.morph.metrics import backface_fraction, opposite_pairs


def _worst(m: Morph, iterations: int) -> tuple[float, float]:
    opp = bf = 0.0
    while m.iteration < iterations:
        m.step(50)
        f = m.frame()
        opp, bf = max(opp, opposite_pairs(f)), max(bf, backface_fraction(f))
    return opp, bf


def test_a_shrinking_brains_closing_folds_fuse():
    # MNI brain (894 and 1,074 particles) -> sphere through the wedge map: the sulci close
    # as it shrinks, their walls meet face to face (0.27 and 0.23 of the neighbour pairs
    # opposite at worst, first 400 iterations); fusing them: 0.06 and 0.07. (The share of
    # the picture seen from behind is no steady figure at this size: 11.7 -> 4.7 % but
    # 9.3 -> 9.8 %, and 8.1 -> 9.1 % at 1,342 particles; README "Real shapes" measures it
    # at full size.)
    # ('auto' takes the spherical map here: test_spherical.py)
    from surfels.morph.specs import real_shape, sphere_for

    for scale in (0.1, 0.12):
        brain = real_shape("brain", scale)
        ball = sphere_for(brain)
        opp0 = _worst(Morph(brain, ball, fuse_r=0, correspondence="wedge"), 400)[0]
        opp1 = _worst(Morph(brain, ball, correspondence="wedge"), 400)[0]
        assert opp1 < opp0 - 0.1, (scale, opp0, opp1)


def test_only_a_shrinking_morph_fuses_and_the_parameters_are_validated():
    import pytest

    assert Morph(surfels.sphere(9.0), surfels.sphere(4.0))._fusing           # 5x the particles
    assert not Morph(surfels.sphere(9.0), surfels.sphere(8.0))._fusing       # 1.3x
    assert not Morph(surfels.sphere(9.0), surfels.sphere(4.0), fuse_r=0)._fusing
    assert not Morph(surfels.sphere(9.0), surfels.sphere(4.0), shrinking_ratio=0)._fusing
    with pytest.raises(surfels.ValidationError, match="shrinking_ratio"):
        surfels.MorphParams(shrinking_ratio=0.5)
    with pytest.raises(surfels.ValidationError, match="fuse_r"):
        surfels.MorphParams(fuse_r=-1.0)
    with pytest.raises(surfels.ValidationError, match="fuse_max_fraction"):
        surfels.MorphParams(fuse_max_fraction=0.0)


def test_fusing_never_takes_a_set_below_its_destination_count(monkeypatch):
    import numpy as np

    from surfels.morph.graph import set_means
    from surfels.morph.specs import real_shape, sphere_for

    brain = real_shape("brain", 0.1)
    m = Morph(brain, sphere_for(brain))
    orig = Morph._fuse_walls
    seen = []

    def checked(self):
        before, _ = set_means(self.pair_of, self.system.positions, self.n_pairs)
        n = orig(self)
        after, _ = set_means(self.pair_of, self.system.positions, self.n_pairs)
        seen.append((n, int(np.min(after - np.minimum(before, self.dst_count)))))
        return n

    monkeypatch.setattr(Morph, "_fuse_walls", checked)
    m.step(300)
    assert sum(n for n, _ in seen) > 50                   # it fused
    assert min(low for _, low in seen) >= 0               # and no set went below its count
