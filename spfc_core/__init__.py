"""SPFC core: non-rigid multi-part shape matching (no Qt, pyvista or vtk imports here)."""

from ._numba_cache import configure as _configure_numba_cache

_configure_numba_cache()  # before any numba import: the JIT cache never goes into the package

# ruff: noqa: E402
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
