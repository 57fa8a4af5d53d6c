"""Triangle meshes from particle systems (thesis §8.1): triangulation, closing, export,
quality report."""

from .quality import MeshQuality, mesh_quality
from .triangulate import triangulate
from .types import MESH_FORMATS, Mesh, load_mesh, mesh_format, save_mesh

__all__ = ["MESH_FORMATS", "Mesh", "MeshQuality", "load_mesh", "mesh_format", "mesh_quality",
           "save_mesh", "triangulate"]
