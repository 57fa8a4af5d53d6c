"""Morphing (thesis §4): macro alignment, correspondence, interpolation with birth and death."""

from .correspond import Correspondence, Seed, auto_seeds, components, correspond
from .macro import MacroTransform, eigen_align, principal_axes, rigid_align
from .morpher import Morph, MorphRecord, MorphResult, morph
from .params import MorphParams

__all__ = ["Correspondence", "MacroTransform", "Morph", "MorphParams", "MorphRecord", "MorphResult",
           "Seed", "auto_seeds", "components", "correspond", "eigen_align", "morph",
           "principal_axes", "rigid_align"]
