"""Offscreen software rendering: particles as oriented octagonal discs, meshes as
triangles, a numba z-buffer, one camera for a whole animation (thesis §8.0, §10)."""

from .animate import render_animation, visualize
from .camera import Camera
from .colors import normal_deviation, particle_colors
from .frame import MeshArrays, RenderResult, render_buffers, render_frame

__all__ = ["Camera", "MeshArrays", "RenderResult", "normal_deviation", "particle_colors",
           "render_animation", "render_buffers", "render_frame", "visualize"]


def __getattr__(name: str):
    """``surfels.render.render_command``, deprecated: the RENDER script command's handler
    lives in the application layer, ``surfels.script.handlers.render``."""
    if name == "render_command":
        import warnings

        from ..script.handlers.render import render_command  # the one allowed upward import

        warnings.warn("surfels.render.render_command moved to "
                      "surfels.script.handlers.render.render_command", DeprecationWarning,
                      stacklevel=2)
        return render_command
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
