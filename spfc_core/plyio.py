"""PLY element reader (ASCII and binary) for files trimesh cannot read.

trimesh reads most PLY files; this reader covers what it does not, e.g. binary face lists of
mixed lengths (triangles and quads, as Blender writes them), and the segmentation PLY that
:func:`spfc_core.export.write_segmentation_ply` writes.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import MeshError

PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def read_ply_elements(data: bytes, path: str | Path) -> dict[str, dict[str, Any]]:
    """Every element of a PLY file: ``{element: {property: values}}``.

    Scalar properties are arrays (binary) or lists of floats (ASCII); list properties are
    lists of lists.

    Raises
    ------
    MeshError
        Not a PLY file, unsupported format or malformed/truncated data; names the file.
    """
    p = Path(path)
    try:
        return _read_elements(data, p)
    except MeshError:
        raise
    except (ValueError, IndexError, KeyError, struct.error, UnicodeDecodeError) as exc:
        raise MeshError(p, f"malformed PLY file ({type(exc).__name__}: {exc})") from None


def read_ply_mesh(data: bytes, path: str | Path) -> tuple[NDArray[np.float64], list[list[int]]]:
    """Vertices and polygon faces (index lists, any length) of a PLY mesh.

    Raises
    ------
    MeshError
        As :func:`read_ply_elements`, or when the vertex element lacks ``x, y, z``.
    """
    p = Path(path)
    values = read_ply_elements(data, p)
    v = values.get("vertex")
    if v is None or not all(k in v for k in "xyz"):
        raise MeshError(p, "PLY file has no vertex element with x, y, z properties")
    verts = np.c_[np.asarray(v["x"], float), np.asarray(v["y"], float), np.asarray(v["z"], float)]
    f = values.get("face", {})
    lists = f.get("vertex_indices", f.get("vertex_index", []))
    return verts, [list(map(int, poly)) for poly in lists]


def _read_elements(data: bytes, p: Path) -> dict[str, dict[str, Any]]:
    if not data.startswith(b"ply"):
        raise MeshError(p, "not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise MeshError(p, "PLY header has no 'end_header' line")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    lines = data[:end].decode("ascii").splitlines()[1:]
    fmt = None
    elements: list[tuple[str, int, list[tuple]]] = []
    for ln in lines:
        t = ln.split()
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if t[0] == "format":
            fmt = t[1]
        elif t[0] == "element":
            elements.append((t[1], int(t[2]), []))
        elif t[0] == "property":
            if not elements:
                raise MeshError(p, "PLY property before any element")
            if t[1] == "list":
                elements[-1][2].append(("list", t[4], PLY_TYPES[t[2]], PLY_TYPES[t[3]]))
            else:
                elements[-1][2].append(("scalar", t[2], PLY_TYPES[t[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshError(p, f"unsupported PLY format {fmt!r}")
    values: dict[str, dict[str, Any]] = {}
    if fmt == "ascii":
        toks = data[body_start:].split()
        pos = 0
        for name, count, props in elements:
            cols: dict[str, list] = {pr[1]: [] for pr in props}
            for _ in range(count):
                for pr in props:
                    if pr[0] == "scalar":
                        cols[pr[1]].append(float(toks[pos]))
                        pos += 1
                    else:
                        k = int(toks[pos])
                        cols[pr[1]].append([int(x) for x in toks[pos + 1 : pos + 1 + k]])
                        if len(cols[pr[1]][-1]) != k:
                            raise MeshError(p, f"truncated PLY data in element {name!r}")
                        pos += 1 + k
            values[name] = cols
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        pos = body_start
        for name, count, props in elements:
            if all(pr[0] == "scalar" for pr in props):
                dt = np.dtype([(pr[1], bo + pr[2]) for pr in props])
                if pos + dt.itemsize * count > len(data):
                    raise MeshError(p, f"truncated PLY data in element {name!r}")
                arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
                pos += dt.itemsize * count
                values[name] = {pr[1]: arr[pr[1]] for pr in props}
                continue
            cols = {pr[1]: [] for pr in props}
            for _ in range(count):
                for pr in props:
                    if pr[0] == "scalar":
                        dt = np.dtype(bo + pr[2])
                        cols[pr[1]].append(np.frombuffer(data, dt, 1, pos)[0])
                        pos += dt.itemsize
                    else:
                        ct, it = np.dtype(bo + pr[2]), np.dtype(bo + pr[3])
                        k = int(np.frombuffer(data, ct, 1, pos)[0])
                        if k < 0:
                            raise MeshError(p, f"negative list length in element {name!r}")
                        pos += ct.itemsize
                        cols[pr[1]].append(np.frombuffer(data, it, k, pos).tolist())
                        pos += it.itemsize * k
            values[name] = cols
    return values
