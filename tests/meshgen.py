"""Small meshes generated in code for unit tests (no external data)."""

from __future__ import annotations

import numpy as np
import trimesh

from spfc_core import Shape


def icosphere(subdivisions: int = 3, radius: float = 1.0) -> Shape:
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Shape.from_arrays(m.vertices, m.faces, name="icosphere")


def grid(n: int = 21, size: float = 1.0) -> Shape:
    """Flat ``size x size`` square triangulated on an ``n x n`` vertex grid."""
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    verts = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.r_[np.c_[a, b, d], np.c_[a, d, c]]
    return Shape.from_arrays(verts, faces, name="grid")


def write_off(path, vertices, faces) -> None:
    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [" ".join(f"{c:.9g}" for c in v) for v in vertices]
    lines += [f"{len(f)} " + " ".join(str(int(i)) for i in f) for f in faces]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
