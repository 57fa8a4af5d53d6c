"""The UI's disc colors: the particles' own (linearized for the page's sRGB output), the
system palette, the selection on top (no browser needed)."""

import numpy as np
import pytest

import surfels as sf
from surfels.ui.app import SELECTED_COLOR, SYSTEM_COLORS, display_colors


def test_own_colors_are_shown_when_present_and_the_palette_otherwise():
    s = sf.plane(3, 3)
    assert np.all(display_colors(2, s) == SYSTEM_COLORS[1])
    s.set_colors(np.tile([1.0, 0.5, 0.0], (s.n, 1)))
    s.selected[0] = True
    c = display_colors(2, s)
    assert c[0].tolist() == SELECTED_COLOR.tolist()
    # sRGB 0.5 -> linear 0.214: the page's sRGB encoding brings it back to 0.5
    assert c[1].tolist() == [255, round(((0.5 + 0.055) / 1.055) ** 2.4 * 255), 0]
    assert np.all(display_colors(2, s, "system")[1:] == SYSTEM_COLORS[1])
    with pytest.raises(ValueError, match="color mode"):
        display_colors(1, s, "nope")
