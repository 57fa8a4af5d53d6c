"""File input and output: particle PLY files and atomic writes."""

from .atomic import atomic_path
from .ply import estimate_normals, load, save

__all__ = ["atomic_path", "estimate_normals", "load", "save"]
