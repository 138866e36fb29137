"""SPFC core: non-rigid multi-part shape matching (no Qt, pyvista or vtk imports here)."""

from .errors import Cancelled, GroundTruthError, InputError, MeshError, MeshWarning, SPFCError
from .mesh import Shape, load_mesh, normalize_together

__version__ = "0.1.0"

__all__ = [
    "Cancelled",
    "GroundTruthError",
    "InputError",
    "MeshError",
    "MeshWarning",
    "SPFCError",
    "Shape",
    "load_mesh",
    "normalize_together",
    "__version__",
]
