"""Offscreen software rendering: particles as oriented octagonal discs, meshes as
triangles, a numba z-buffer, one camera for a whole animation (thesis §8.0, §10)."""

from .animate import render_animation, visualize
from .camera import Camera
from .colors import normal_deviation, particle_colors
from .frame import MeshArrays, RenderResult, render_buffers, render_frame
from .script import render_command

__all__ = ["Camera", "MeshArrays", "RenderResult", "normal_deviation", "particle_colors",
           "render_animation", "render_buffers", "render_command", "render_frame",
           "visualize"]
