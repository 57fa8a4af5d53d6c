"""surfels: topology-free 3D surface modeling and morphing with oriented particles.

The public API, re-exported flat. See README.md for a tour.
"""

import os as _os

# numba's threading layer: TBB (the ``tbb`` wheel) where it loads, else workqueue; never
# the OpenMP layer first, which spin-waits and loses 2-4x in wall time when another
# process holds a core. TBB lets the force kernel's threads take chunks dynamically
# (workqueue hands them out in a fixed order). A user's own choice wins.
_os.environ.setdefault("NUMBA_THREADING_LAYER", "default")
_os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "tbb workqueue omp")

# numba's kernel cache: a user cache folder where the package cannot be written, and one
# line on stderr from the process that has to compile the kernels (surfels/_cache.py).
from . import _cache

_cache.install()

from .errors import FileFormatError, NotBuiltError, ScriptError, SurfelsError, ValidationError
from .io import load, save
from .params import Params
from .mesh import Mesh, MeshQuality, mesh_quality, save_mesh, triangulate
from .morph import Morph, MorphParams, MorphResult, Seed, correspond, eigen_align, morph, rigid_align
from .physics.neighbors import neighbor_pairs
from .physics.potentials import energy, forces
from .physics.simulation import Simulation
from .render import Camera, render_animation, render_frame
from .sampling import (Volume, heterogenize, read_mesh, read_points, read_volume, sample_file, sample_mesh, sample_points, sample_volume)  # noqa: E501
from .session import Session, run_script
from .shapes import particle, plane, rest_spacing, sphere, torus
from .system import R11, ParticleSystem, natural_spacing, radius, rotation_matrix
from .tools import (Clamp, Cut, Drag, Interpolation, Knife, PushSphere, SelectSphere, cool_selection, cut, delete_selection, drag, grow, grow_sphere, heat_selection, highlight, interpolation_of, orient_selection, push_sphere, select_all, select_none, select_sphere, stretch, sweep, unorient_selection)  # noqa: E501

__version__ = "0.1.0"

__all__ = [
    "Camera", "FileFormatError", "NotBuiltError", "ParticleSystem", "Params", "R11", "ScriptError",
    "Simulation", "SurfelsError", "ValidationError", "energy", "forces", "load",
    "natural_spacing", "neighbor_pairs", "particle", "plane", "radius", "render_animation",
    "render_frame", "rest_spacing",
    "rotation_matrix", "save", "sphere", "torus",
    "Volume", "heterogenize", "read_mesh", "read_points", "read_volume", "sample_file",
    "sample_mesh", "sample_points", "sample_volume",
    "Session", "run_script",
    "Mesh", "MeshQuality", "mesh_quality", "save_mesh", "triangulate",
    "Morph", "MorphParams", "MorphResult", "Seed", "correspond", "eigen_align", "morph", "rigid_align",
    "Clamp", "Cut", "Drag", "Interpolation", "Knife", "PushSphere", "SelectSphere", "cool_selection",
    "cut", "delete_selection", "drag", "grow", "grow_sphere", "heat_selection", "highlight",
    "interpolation_of", "orient_selection", "push_sphere", "select_all", "select_none",
    "select_sphere", "stretch", "sweep", "unorient_selection",
]
