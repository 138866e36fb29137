"""Ground-truth files, benchmark layouts and the multi-part problem generator.

Index conventions
-----------------
* Every map in memory is an ``int64`` array of **0-based** full-shape vertex indices of this
  package's :class:`~spfc_core.mesh.Shape` objects, ``-1`` meaning "no correspondence".
* Files use the benchmarks' conventions: SHREC'16 ``.baryc_gt`` rows are ``tri w1 w2 w3`` with a
  **1-based** triangle index into the full shape's *file* face list; FAUST ``.vts`` files hold
  **1-based** vertex indices; ``.map`` files hold one 0-based index per line (``-1`` = none).
  Indices in files are file indices; they are converted with ``Shape.from_file_index`` so that
  vertices the loader removed (unreferenced) or faces it dropped (duplicates, zero area) are
  handled correctly.

Multi-part problems
-------------------
:func:`split_into_pieces` labels the faces of a shape with ``m`` connected, area-balanced
pieces (additively weighted geodesic Voronoi cells on the face graph, see its docstring);
:func:`make_multipart` turns the pieces into separate :class:`Shape` objects with composed
ground truth, optionally dropping one piece and punching holes.
"""

from __future__ import annotations

import gzip
import logging
import os
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components, dijkstra

from .errors import GroundTruthError, InputError, MeshError
from .fileio import atomic_write_text
from .mesh import Shape, load_mesh, mesh_format

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Tolerance on ``|w1 + w2 + w3 - 1|`` for barycentric rows.
BARY_SUM_TOL = 1e-2


# ============================================================================================
# Ground truth
# ============================================================================================


@dataclass(eq=False)
class GroundTruth:
    """Correspondence from the vertices of a part to a full shape.

    Parameters
    ----------
    vertex_map : (n_part,) int64 ndarray
        0-based full-shape vertex index of every part vertex, ``-1`` = no correspondence.
    bary_faces : (n_part,) int64 ndarray, optional
        0-based triangle of ``full.faces`` containing the exact image, ``-1`` where the file's
        triangle has no counterpart in the loaded shape (e.g. a dropped zero-area face).
    bary_weights : (n_part, 3) ndarray, optional
        Barycentric weights in the vertex order of ``full.faces[bary_faces]``.
    source : str
        File (or description) the correspondence came from; used in messages.
    """

    vertex_map: IntArray
    bary_faces: IntArray | None = None
    bary_weights: FloatArray | None = None
    source: str = "<array>"

    def __post_init__(self) -> None:
        vm = np.asarray(self.vertex_map)
        if vm.ndim != 1:
            raise GroundTruthError(self.source, f"vertex_map must be 1-D, got shape {vm.shape}")
        if vm.size and not np.issubdtype(vm.dtype, np.integer):
            raise GroundTruthError(self.source, f"vertex_map must be integer, got {vm.dtype}")
        self.vertex_map = vm.astype(np.int64)
        if (self.bary_faces is None) != (self.bary_weights is None):
            raise GroundTruthError(self.source, "bary_faces and bary_weights go together")
        if self.bary_faces is not None:
            bf = np.asarray(self.bary_faces, dtype=np.int64)
            bw = np.asarray(self.bary_weights, dtype=np.float64)
            if bf.shape != vm.shape or bw.shape != (len(vm), 3):
                raise GroundTruthError(
                    self.source,
                    f"bary_faces {bf.shape} / bary_weights {bw.shape} do not fit "
                    f"vertex_map {vm.shape}",
                )
            self.bary_faces, self.bary_weights = bf, bw

    # ---- basic properties ----------------------------------------------------------------

    @property
    def n_part(self) -> int:
        """Number of part vertices (rows)."""
        return int(self.vertex_map.shape[0])

    @property
    def mapped(self) -> BoolArray:
        """(n_part,) True where the part vertex has a correspondence."""
        return self.vertex_map >= 0

    @property
    def coverage(self) -> float:
        """Fraction of part vertices that have a correspondence."""
        return float(self.mapped.mean()) if self.n_part else 0.0

    @property
    def has_barycentric(self) -> bool:
        return self.bary_faces is not None

    # ---- checks and geometry -------------------------------------------------------------

    def check(self, full: Shape, part: Shape | None = None) -> GroundTruth:
        """Raise :class:`GroundTruthError` unless this map fits ``full`` (and ``part``).

        Returns ``self`` so calls can be chained.
        """
        if part is not None and self.n_part != part.n_vertices:
            raise GroundTruthError(
                self.source,
                f"has {self.n_part} rows but part {part.name!r} has {part.n_vertices} vertices",
            )
        vm = self.vertex_map
        if vm.size and (vm.min() < -1 or vm.max() >= full.n_vertices):
            raise GroundTruthError(
                self.source,
                f"vertex indices span [{int(vm.min())}, {int(vm.max())}], outside "
                f"[-1, {full.n_vertices - 1}] for full shape {full.name!r}",
            )
        if self.bary_faces is not None and self.bary_faces.size:
            bf = self.bary_faces
            if bf.min() < -1 or bf.max() >= full.n_faces:
                raise GroundTruthError(
                    self.source,
                    f"triangle indices span [{int(bf.min())}, {int(bf.max())}], outside "
                    f"[-1, {full.n_faces - 1}] for full shape {full.name!r}",
                )
        return self

    def points(self, full: Shape) -> FloatArray:
        """Image points on the full shape.

        Returns
        -------
        (n_part, 3) ndarray
            Barycentric points where available, else the mapped vertex position; NaN rows for
            unmapped vertices.
        """
        self.check(full)
        out = np.full((self.n_part, 3), np.nan)
        ok = self.mapped
        out[ok] = full.vertices[self.vertex_map[ok]]
        if self.bary_faces is not None:
            bok = self.bary_faces >= 0
            tri = full.faces[self.bary_faces[bok]]
            out[bok] = np.einsum("rk,rkd->rd", self.bary_weights[bok], full.vertices[tri])
        return out

    # ---- composition ---------------------------------------------------------------------

    def restrict(self, rows: NDArray) -> GroundTruth:
        """Ground truth of a new part whose vertex ``k`` is this part's vertex ``rows[k]``.

        Parameters
        ----------
        rows : (n_new,) int ndarray
            Row of this map for each new vertex; ``-1`` gives an unmapped vertex.
        """
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < -1 or rows.max() >= self.n_part):
            raise InputError(
                "rows", f"indices must lie in [-1, {self.n_part - 1}] for {self.source}"
            )
        ok = rows >= 0
        r = np.where(ok, rows, 0)
        vm = np.where(ok, self.vertex_map[r] if self.n_part else -1, -1)
        if self.bary_faces is None:
            return GroundTruth(vm, source=self.source)
        bf = np.where(ok, self.bary_faces[r], -1)
        bw = np.where(ok[:, None], self.bary_weights[r], np.nan)
        return GroundTruth(vm, bf, bw, source=self.source)

    def then(self, outer: NDArray, source: str | None = None) -> GroundTruth:
        """Compose with a map from the full shape to a third shape (vertex map only).

        Parameters
        ----------
        outer : (n_full,) int ndarray
            Image of every full-shape vertex, ``-1`` = none.
        """
        outer = np.asarray(outer, dtype=np.int64)
        vm = self.vertex_map
        if vm.size and vm.max() >= len(outer):
            raise InputError("outer", f"has {len(outer)} entries but the map reaches {vm.max()}")
        out = np.where(vm >= 0, outer[np.clip(vm, 0, None)] if len(outer) else -1, -1)
        return GroundTruth(out.astype(np.int64), source=source or self.source)

    @classmethod
    def from_map(cls, vertex_map: NDArray, source: str = "<array>") -> GroundTruth:
        """Vertex-only ground truth from an index array."""
        return cls(np.asarray(vertex_map), source=source)


# ============================================================================================
# Low-level file helpers
# ============================================================================================


def _read_text(path: str | Path) -> str:
    """Read a text file (``.gz`` transparent), raising :class:`GroundTruthError`."""
    p = Path(path)
    if not p.exists():
        raise GroundTruthError(p, "file does not exist")
    if p.is_dir():
        raise GroundTruthError(p, "is a directory, not a file")
    try:
        data = p.read_bytes()
        if p.suffix.lower() == ".gz":
            data = gzip.decompress(data)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise GroundTruthError(p, f"cannot read file ({exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise GroundTruthError(p, "not a text file") from None


def _data_lines(text: str) -> list[tuple[int, str]]:
    out = []
    for i, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            out.append((i, line))
    return out


def _parse_table(path: str | Path, text: str, ncols: int) -> FloatArray:
    """Parse whitespace-separated numbers, exactly ``ncols`` per non-empty line (``#`` comments).

    Returns
    -------
    (r, ncols) float64 ndarray
    """
    if text.strip():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                arr = np.loadtxt(text.splitlines(), dtype=np.float64, ndmin=2, comments="#")
            if arr.size and arr.shape[1] == ncols:
                return arr
        except ValueError:
            pass
    # Slow path: find the offending line for the message.
    lines = _data_lines(text)
    if not lines:
        raise GroundTruthError(path, "file is empty")
    for lineno, ln in lines:
        toks = ln.split()
        if len(toks) != ncols:
            raise GroundTruthError(
                path,
                f"line {lineno} has {len(toks)} values, expected {ncols} "
                f"(truncated or malformed file): {ln[:60]!r}",
            )
        try:
            [float(t) for t in toks]
        except ValueError:
            raise GroundTruthError(path, f"line {lineno} is not numeric: {ln[:60]!r}") from None
    raise GroundTruthError(path, "cannot parse the file as a numeric table")


def _as_int(path: str | Path, values: FloatArray, what: str) -> IntArray:
    bad = ~np.isfinite(values) | (values != np.round(values))
    if bad.any():
        r = int(np.flatnonzero(bad.ravel())[0])
        raise GroundTruthError(path, f"{what} must be integers; row {r + 1} has {values.flat[r]!r}")
    huge = np.abs(values) > 2.0**62
    if huge.any():
        r = int(np.flatnonzero(huge.ravel())[0])
        raise GroundTruthError(path, f"{what} out of range; row {r + 1} has {values.flat[r]:.6g}")
    return values.astype(np.int64)


def file_vertex_count(shape: Shape) -> int:
    """Number of vertices in ``shape``'s source file (OFF header when readable)."""
    if shape.n_source_vertices is not None:
        return int(shape.n_source_vertices)
    fallback = int(shape.vertex_ids.max()) + 1 if shape.n_vertices else 0
    p = Path(shape.source)
    ext, gz = mesh_format(p)
    if ext != ".off" or not p.is_file():
        return fallback
    try:
        opener = gzip.open if gz else open
        with opener(p, "rt", encoding="utf-8", errors="replace") as fh:
            toks: list[str] = []
            for raw in fh:
                toks += raw.split("#", 1)[0].split()
                if len(toks) >= 3:
                    break
        if toks and toks[0].upper().endswith("OFF"):
            toks = toks[1:]
        nv = int(toks[0])
    except (OSError, EOFError, ValueError, IndexError):
        return fallback
    return max(nv, fallback)


def read_mesh_file_faces(path: str | Path) -> IntArray:
    """The triangle list of a mesh file exactly as stored (file vertex indices).

    Polygons are fan-triangulated like the loader does; nothing is dropped or merged, so row
    ``t`` is the file's ``t``-th triangle (what SHREC'16 ``.baryc_gt`` rows index).

    Returns
    -------
    (f, 3) int64 ndarray
    """
    from . import mesh as _mesh

    p = Path(path)
    ext, _ = mesh_format(p)
    data = _mesh.read_bytes(p)
    if not data.strip():
        raise MeshError(p, "file is empty")
    if ext == ".off":
        _, faces = _mesh._parse_off(data, p)
    elif ext in _mesh.SUPPORTED_SUFFIXES and ext != ".stl":
        _, faces = _mesh._parse_with_trimesh(data, ext, p)
    else:
        raise MeshError(p, f"cannot read the raw face list of a {ext or '(none)'!r} file")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _mesh._triangulate(faces, str(p))


def read_off_faces(path: str | Path) -> IntArray:
    """Raw triangle list of an OFF file (see :func:`read_mesh_file_faces`)."""
    ext, _ = mesh_format(path)
    if ext != ".off":
        raise MeshError(path, f"not an OFF file (suffix {ext or '(none)'!r})")
    return read_mesh_file_faces(path)


def _file_faces_of(full: Shape, full_faces: NDArray | None) -> IntArray:
    if full_faces is not None:
        ff = np.asarray(full_faces, dtype=np.int64)
        if ff.ndim != 2 or ff.shape[1] != 3:
            raise InputError("full_faces", f"must be an (f, 3) array, got shape {ff.shape}")
        return ff
    p = Path(full.source)
    if p.is_file() and mesh_format(p)[0] in (".off", ".ply", ".obj"):
        return read_mesh_file_faces(p)
    log.debug("%s: no source file; assuming its faces are the file's faces", full.name)
    return full.vertex_ids[full.faces]


def _match_faces(full: Shape, tris: IntArray) -> IntArray:
    """Index in ``full.faces`` of each triangle of ``tris`` (same vertex set), ``-1`` if none.

    Parameters
    ----------
    tris : (q, 3) int64 ndarray
        Vertex indices of ``full`` (``-1`` allowed: never matched).
    """
    n = max(full.n_vertices, 1)
    if n >= 2_000_000:  # keys would overflow int64
        raise MeshError(full.source, f"too many vertices ({n}) for triangle matching")
    fs = np.sort(full.faces, axis=1)
    fkey = (fs[:, 0] * n + fs[:, 1]) * n + fs[:, 2]
    order = np.argsort(fkey, kind="stable")
    fkey = fkey[order]
    qs = np.sort(tris, axis=1)
    valid = (qs >= 0).all(axis=1)
    qkey = (qs[:, 0] * n + qs[:, 1]) * n + qs[:, 2]
    pos = np.clip(np.searchsorted(fkey, qkey), 0, len(fkey) - 1)
    hit = valid & (fkey[pos] == qkey)
    return np.where(hit, order[pos], -1).astype(np.int64)


# ============================================================================================
# Readers and writers
# ============================================================================================


def read_baryc_gt(
    path: str | Path, full: Shape, n_part: int | None = None, full_faces: NDArray | None = None
) -> GroundTruth:
    """Read a SHREC'16 ``.baryc_gt`` / ``.baryc_gt_sym`` file (optionally ``.gz``).

    Parameters
    ----------
    path : str or Path
        One row ``tri w1 w2 w3`` per part vertex (part file order); ``tri`` is a 1-based index
        into the full shape's **file** face list, the weights follow that face's vertex order.
    full : Shape
        The full (null) shape.
    n_part : int, optional
        Expected number of rows (the part file's vertex count).
    full_faces : (f, 3) int ndarray, optional
        The full shape's file face list in file vertex indices. By default it is re-read from
        ``full.source`` (see :func:`read_mesh_file_faces`) so that faces the loader dropped
        (duplicates, zero area) do not shift the triangle numbering.

    Returns
    -------
    GroundTruth
        ``n_rows`` rows; ``vertex_map`` is the face vertex with the largest weight.

    Raises
    ------
    GroundTruthError
        Empty, garbled or truncated file, wrong row count, triangle index out of range,
        non-finite weights or weights that do not sum to 1.
    """
    p = Path(path)
    table = _parse_table(p, _read_text(p), 4)
    if n_part is not None and len(table) != n_part:
        raise GroundTruthError(p, f"has {len(table)} rows but the part shape has {n_part} vertices")
    tri = _as_int(p, table[:, 0], "triangle indices") - 1
    w = table[:, 1:4]
    if not np.isfinite(w).all():
        r = int(np.flatnonzero(~np.isfinite(w).all(axis=1))[0])
        raise GroundTruthError(p, f"row {r + 1} has non-finite weights {w[r].tolist()}")
    dev = np.abs(w.sum(axis=1) - 1.0)
    if (dev > BARY_SUM_TOL).any():
        r = int(np.argmax(dev))
        raise GroundTruthError(
            p, f"row {r + 1}: barycentric weights {w[r].tolist()} do not sum to 1"
        )
    ffaces = _file_faces_of(full, full_faces)
    nf = len(ffaces)
    if tri.min() < 0 or tri.max() >= nf:
        r = int(np.flatnonzero((tri < 0) | (tri >= nf))[0])
        raise GroundTruthError(
            p,
            f"row {r + 1}: triangle {int(tri[r]) + 1} is outside [1, {nf}] "
            f"(full shape {full.name!r} has {nf} faces in its file)",
        )
    tv = full.from_file_index(ffaces[tri].ravel()).reshape(-1, 3)
    best = np.argmax(w, axis=1)
    vmap = tv[np.arange(len(tv)), best]
    if np.array_equal(full.vertex_ids[full.faces], ffaces):
        return GroundTruth(vmap, tri, w.copy(), source=str(p)).check(full)
    # The loader changed the face list: find each file triangle among full.faces and
    # permute the weights into that face's vertex order.
    uniq, inv = np.unique(tri, return_inverse=True)
    tv_u = full.from_file_index(ffaces[uniq].ravel()).reshape(-1, 3)
    bf = _match_faces(full, tv_u)[inv.ravel()]
    ok = bf >= 0
    fv = full.faces[np.where(ok, bf, 0)]
    eq = fv[:, :, None] == tv[:, None, :]
    w2 = np.einsum("rkj,rj->rk", eq.astype(np.float64), w)
    w2[~ok] = np.nan
    if (~ok).any():
        log.info(
            "%s: %d rows refer to triangles missing from the loaded %s; "
            "their points fall back to vertices",
            p,
            int((~ok).sum()),
            full.name,
        )
    return GroundTruth(vmap, bf, w2, source=str(p)).check(full)


def write_baryc_gt(path: str | Path, tri: NDArray, weights: NDArray) -> None:
    """Write a ``.baryc_gt`` file (atomic; ``.gz`` by suffix).

    Parameters
    ----------
    tri : (r,) int ndarray
        **0-based** file triangle indices (written 1-based).
    weights : (r, 3) ndarray
    """
    tri = np.asarray(tri, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    if tri.ndim != 1 or w.shape != (len(tri), 3):
        raise InputError(
            path, f"need (r,) triangles and (r, 3) weights, got {tri.shape}, {w.shape}"
        )
    lines = [f"{t + 1:d} {a:.9e} {b:.9e} {c:.9e}" for t, (a, b, c) in zip(tri, w, strict=True)]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_vts(path: str | Path, n_vertices: int | None = None) -> IntArray:
    """Read a ``.vts`` file of 1-based vertex indices.

    Parameters
    ----------
    n_vertices : int, optional
        Vertex count of the shape the indices refer to (range check).

    Returns
    -------
    (r,) int64 ndarray
        0-based indices.
    """
    p = Path(path)
    vals = _as_int(p, _parse_table(p, _read_text(p), 1)[:, 0], "vertex indices")
    if vals.min() < 1:
        r = int(np.argmin(vals))
        raise GroundTruthError(p, f"row {r + 1}: index {vals[r]} < 1 in a 1-based .vts file")
    if n_vertices is not None and vals.max() > n_vertices:
        r = int(np.argmax(vals))
        raise GroundTruthError(
            p, f"row {r + 1}: index {vals[r]} exceeds the shape's {n_vertices} vertices"
        )
    return vals - 1


def write_vts(path: str | Path, vts: NDArray) -> None:
    """Write 0-based indices ``vts`` as a 1-based ``.vts`` file (atomic)."""
    v = np.asarray(vts, dtype=np.int64)
    if v.ndim != 1 or (v.size and v.min() < 0):
        raise InputError(path, "vts must be a 1-D array of non-negative 0-based indices")
    atomic_write_text(path, "\n".join(str(int(x) + 1) for x in v) + "\n")


def vts_map(vts_src: NDArray, vts_dst: NDArray, n_src: int) -> IntArray:
    """Sparse vertex map from two ``.vts`` index lists over the same template.

    ``T[vts_src[r]] = vts_dst[r]`` for every row ``r`` (later rows win where a source vertex
    appears several times).

    Returns
    -------
    (n_src,) int64 ndarray
        ``-1`` where no row covers the source vertex.
    """
    a = np.asarray(vts_src, dtype=np.int64)
    b = np.asarray(vts_dst, dtype=np.int64)
    if a.shape != b.shape or a.ndim != 1:
        raise GroundTruthError("vts_map", f"vts lists differ in shape: {a.shape} vs {b.shape}")
    if a.size and (a.min() < 0 or a.max() >= n_src):
        raise GroundTruthError("vts_map", f"source indices outside [0, {n_src - 1}]")
    t = -np.ones(n_src, dtype=np.int64)
    t[a] = b
    return t


def read_map(path: str | Path, n_part: int | None = None, n_full: int | None = None) -> IntArray:
    """Read a ``.map`` file: one 0-based full-shape index per line, ``-1`` = none.

    Returns
    -------
    (n,) int64 ndarray
    """
    p = Path(path)
    m = _as_int(p, _parse_table(p, _read_text(p), 1)[:, 0], "map entries")
    if n_part is not None and len(m) != n_part:
        raise GroundTruthError(p, f"has {len(m)} rows but the part shape has {n_part} vertices")
    if m.min() < -1:
        r = int(np.argmin(m))
        raise GroundTruthError(p, f"row {r + 1}: index {m[r]} < -1")
    if n_full is not None and m.max() >= n_full:
        r = int(np.argmax(m))
        raise GroundTruthError(
            p, f"row {r + 1}: index {m[r]} outside [-1, {n_full - 1}] for the full shape"
        )
    return m


def write_map(path: str | Path, vertex_map: NDArray) -> None:
    """Write a map atomically, one integer per line (``.gz`` by suffix)."""
    m = np.asarray(vertex_map)
    if m.ndim != 1 or (m.size and not np.issubdtype(m.dtype, np.integer)):
        raise InputError(path, f"map must be a 1-D integer array, got {m.dtype} {m.shape}")
    if m.size and m.min() < -1:
        raise InputError(path, f"map entries must be >= -1, got {int(m.min())}")
    atomic_write_text(path, "\n".join(str(int(x)) for x in m) + "\n")


# ---- shape-aware loading -------------------------------------------------------------------


def _rows_for_part(path: Path, n_rows: int, part: Shape) -> IntArray:
    """File rows that belong to ``part``'s (kept) vertices; checks the row count."""
    expected = file_vertex_count(part)
    if n_rows != expected:
        raise GroundTruthError(
            path, f"has {n_rows} rows but part {part.name!r} has {expected} vertices in its file"
        )
    return part.vertex_ids


def _ext_of_gt(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    for ext in (".baryc_gt_sym", ".baryc_gt", ".sym.vts", ".vts", ".map"):
        if name.endswith(ext):
            return ext
    return Path(name).suffix


def load_ground_truth(
    path: str | Path, full: Shape, part: Shape, full_faces: NDArray | None = None
) -> GroundTruth:
    """Load a part → full ground truth, dispatching on the suffix.

    Supported: ``.baryc_gt``, ``.baryc_gt_sym`` (SHREC'16) and ``.map`` (0-based, ``-1`` =
    none), each optionally ``.gz``. A ``.vts`` file only makes sense with its partner: use
    :func:`load_vts_pair` for FAUST-style ``(vts_part, vts_full)`` pairs.

    Indices in the file are file indices; they are converted with ``part.vertex_ids`` /
    ``full.from_file_index``.

    Returns
    -------
    GroundTruth
        ``part.n_vertices`` rows, indices into ``full``.
    """
    p = Path(path)
    ext = _ext_of_gt(p)
    if ext in (".baryc_gt", ".baryc_gt_sym"):
        gt = read_baryc_gt(p, full, full_faces=full_faces)
        rows = _rows_for_part(p, gt.n_part, part)
        return gt.restrict(rows).check(full, part)
    if ext == ".map":
        raw = read_map(p, n_full=file_vertex_count(full))
        rows = _rows_for_part(p, len(raw), part)
        vm = full.from_file_index(raw[rows])
        return GroundTruth(vm, source=str(p)).check(full, part)
    if ext in (".vts", ".sym.vts"):
        raise GroundTruthError(
            p,
            "a single .vts file is not a map; pass both the part's and the full shape's "
            ".vts files to load_vts_pair(vts_part, vts_full, part, full)",
        )
    raise GroundTruthError(
        p,
        f"unsupported ground-truth format {ext or '(none)'!r}; expected .baryc_gt, "
        ".baryc_gt_sym, .map (optionally .gz) or a .vts pair",
    )


def load_vts_pair(
    vts_part: str | Path | NDArray, vts_full: str | Path | NDArray, part: Shape, full: Shape
) -> GroundTruth:
    """Sparse ground truth ``part → full`` from two ``.vts`` files over one template.

    Parameters
    ----------
    vts_part, vts_full : path or (r,) int ndarray
        Files (1-based) or already-read 0-based file indices.

    Returns
    -------
    GroundTruth
        ``part.n_vertices`` rows, ``-1`` where no template point covers the vertex.
    """
    src = str(vts_part) if not isinstance(vts_part, np.ndarray) else "<vts array>"
    n_part_file = file_vertex_count(part)
    n_full_file = file_vertex_count(full)
    a = read_vts(vts_part, n_part_file) if not isinstance(vts_part, np.ndarray) else vts_part
    b = read_vts(vts_full, n_full_file) if not isinstance(vts_full, np.ndarray) else vts_full
    if len(a) != len(b):
        raise GroundTruthError(src, f"has {len(a)} rows but its partner {vts_full} has {len(b)}")
    a = part.from_file_index(a)
    b = full.from_file_index(b)
    keep = a >= 0
    vm = vts_map(a[keep], b[keep], part.n_vertices)
    return GroundTruth(vm, source=src).check(full, part)


def default_data_root() -> Path | None:
    """``Path($SPFC_DATA)`` or ``None`` when the variable is unset or empty."""
    val = os.environ.get("SPFC_DATA", "").strip()
    return Path(val) if val else None


# ============================================================================================
# Dataset layouts
# ============================================================================================


def _find_mesh(folder: Path, stem: str) -> Path | None:
    for suf in (".off", ".off.gz", ".ply", ".ply.gz", ".obj", ".obj.gz"):
        p = folder / (stem + suf)
        if p.is_file():
            return p
    return None


def _find_file(folder: Path, name: str) -> Path | None:
    for cand in (folder / name, folder / (name + ".gz")):
        if cand.is_file():
            return cand
    return None


def _stem(p: Path) -> str:
    name = p.name
    for suf in (".gz", ".off", ".ply", ".obj"):
        if name.lower().endswith(suf):
            name = name[: -len(suf)]
    return name


class PartialPair(NamedTuple):
    """A SHREC'16 partial shape with its null shape and ground truths."""

    part: Shape
    full: Shape
    gt: GroundTruth
    gt_sym: GroundTruth | None


_SHREC_NAME = re.compile(r"^(cuts|holes)_([A-Za-z]+)_shape_(\d+)$")


class Shrec16Partial:
    """SHREC'16 Partial Deformable Shapes layout: ``null/``, ``cuts/``, ``holes/``.

    Parameters
    ----------
    root : str or Path
        Folder holding ``null/<class>.off[.gz]`` and ``{cuts,holes}/<subset>_<class>_shape_<k>``
        meshes with ``.baryc_gt[.gz]`` and ``.baryc_gt_sym[.gz]`` files.
    """

    SUBSETS = ("cuts", "holes")

    def __init__(self, root: str | Path):
        self.root = Path(root)
        for sub in ("null", *self.SUBSETS):
            if not (self.root / sub).is_dir():
                raise InputError(self.root, f"not a SHREC'16 partial folder: {sub}/ is missing")
        self._null: dict[str, tuple[Shape, IntArray]] = {}
        self.classes: list[str] = sorted(
            {_stem(p) for p in (self.root / "null").iterdir() if _stem(p) != p.name}
        )
        if not self.classes:
            raise InputError(self.root / "null", "contains no meshes")

    def __repr__(self) -> str:
        return f"Shrec16Partial({str(self.root)!r})"

    def null(self, cls: str) -> Shape:
        """The full shape of class ``cls`` (cached)."""
        return self._null_with_faces(cls)[0]

    def _null_with_faces(self, cls: str) -> tuple[Shape, IntArray]:
        if cls not in self._null:
            if cls not in self.classes:
                raise InputError(cls, f"unknown class; known: {', '.join(self.classes)}")
            path = _find_mesh(self.root / "null", cls)
            if path is None:
                raise InputError(self.root / "null", f"no mesh for class {cls!r}")
            self._null[cls] = (load_mesh(path), read_mesh_file_faces(path))
        return self._null[cls]

    @staticmethod
    def parse_name(name: str) -> tuple[str, str, int]:
        """``'cuts_cat_shape_3'`` → ``('cuts', 'cat', 3)``."""
        m = _SHREC_NAME.match(name)
        if not m:
            raise InputError(name, "not a SHREC'16 partial name like 'cuts_cat_shape_3'")
        return m.group(1), m.group(2), int(m.group(3))

    def class_of(self, name: str) -> str:
        return self.parse_name(name)[1]

    def partials(
        self, subset: str | Sequence[str] | None = "cuts", classes: Iterable[str] | None = None
    ) -> list[str]:
        """Names of the partial shapes, sorted by subset, class and number.

        Parameters
        ----------
        subset : {'cuts', 'holes'}, sequence of them, or None (= both)
        classes : iterable of str, optional
            Restrict to these classes.
        """
        subsets = (
            self.SUBSETS
            if subset is None
            else (subset,)
            if isinstance(subset, str)
            else tuple(subset)
        )
        for s in subsets:
            if s not in self.SUBSETS:
                raise InputError("subset", f"must be 'cuts' or 'holes', got {s!r}")
        want = None if classes is None else set(classes)
        if want is not None and want - set(self.classes):
            raise InputError("classes", f"unknown: {sorted(want - set(self.classes))}")
        names = []
        for s in subsets:
            for p in (self.root / s).iterdir():
                st = _stem(p)
                m = _SHREC_NAME.match(st)
                if st == p.name or not m:
                    continue
                if want is None or m.group(2) in want:
                    names.append((s, m.group(2), int(m.group(3)), st))
        return [n for *_, n in sorted(set(names))]

    def path(self, name: str) -> Path:
        """Mesh file of a partial shape."""
        subset, _, _ = self.parse_name(name)
        p = _find_mesh(self.root / subset, name)
        if p is None:
            raise InputError(self.root / subset, f"no mesh named {name!r}")
        return p

    def load(self, name: str) -> PartialPair:
        """Load a partial shape, its null shape and the direct and symmetric ground truths.

        Returns
        -------
        PartialPair
            ``(part, full, gt, gt_sym)``; ``gt_sym`` is ``None`` when the file is absent.
        """
        mesh_path = self.path(name)
        cls = self.class_of(name)
        full, ffaces = self._null_with_faces(cls)
        part = load_mesh(mesh_path)
        folder = mesh_path.parent
        gt_path = _find_file(folder, name + ".baryc_gt")
        if gt_path is None:
            raise GroundTruthError(folder / (name + ".baryc_gt"), "file does not exist")
        gt = load_ground_truth(gt_path, full, part, full_faces=ffaces)
        sym_path = _find_file(folder, name + ".baryc_gt_sym")
        gt_sym = None
        if sym_path is not None:
            gt_sym = load_ground_truth(sym_path, full, part, full_faces=ffaces)
        return PartialPair(part, full, gt, gt_sym)


class FaustR:
    """FAUST remeshed (``faust_r_5k_ren2018``) layout.

    Parameters
    ----------
    root : str or Path
        Folder holding ``vtx_5k/tr_reg_XXX.off[.gz]``, ``vtx_5k/corres/tr_reg_XXX.vts``
        (+ ``.sym.vts``) and optionally ``test_pairs.txt``.
    """

    N_PER_SUBJECT = 10

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.mesh_dir = self.root / "vtx_5k"
        self.corres_dir = self.mesh_dir / "corres"
        if not self.mesh_dir.is_dir():
            raise InputError(self.root, "not a FAUST_r folder: vtx_5k/ is missing")
        ids = []
        for p in self.mesh_dir.iterdir():
            m = re.match(r"^tr_reg_(\d+)$", _stem(p))
            if m and _stem(p) != p.name:
                ids.append(int(m.group(1)))
        self.indices: list[int] = sorted(set(ids))
        if not self.indices:
            raise InputError(self.mesh_dir, "contains no tr_reg_XXX meshes")
        self._shapes: dict[int, Shape] = {}
        self._vts: dict[tuple[int, bool], IntArray] = {}

    def __repr__(self) -> str:
        return f"FaustR({str(self.root)!r})"

    def __len__(self) -> int:
        return len(self.indices)

    @staticmethod
    def name(i: int) -> str:
        return f"tr_reg_{int(i):03d}"

    @classmethod
    def subject(cls, i: int) -> int:
        """Subject of scan ``i`` (scans ``10 s … 10 s + 9`` belong to subject ``s``)."""
        return int(i) // cls.N_PER_SUBJECT

    def _check(self, i: int) -> int:
        if int(i) not in self.indices:
            raise InputError(str(i), f"no FAUST_r scan with index {i} in {self.mesh_dir}")
        return int(i)

    def shape(self, i: int) -> Shape:
        """Scan ``i`` (cached)."""
        i = self._check(i)
        if i not in self._shapes:
            path = _find_mesh(self.mesh_dir, self.name(i))
            self._shapes[i] = load_mesh(path)
        return self._shapes[i]

    def vts(self, i: int, sym: bool = False) -> IntArray:
        """0-based file indices of the template points on scan ``i`` (cached)."""
        i = self._check(i)
        key = (i, bool(sym))
        if key not in self._vts:
            fname = self.name(i) + (".sym.vts" if sym else ".vts")
            path = _find_file(self.corres_dir, fname)
            if path is None:
                raise GroundTruthError(self.corres_dir / fname, "file does not exist")
            self._vts[key] = read_vts(path, file_vertex_count(self.shape(i)))
        return self._vts[key]

    def pair_gt(self, i: int, j: int, sym: bool = False) -> GroundTruth:
        """Sparse ground truth from scan ``i`` to scan ``j`` (``sym`` flips left/right on j)."""
        gt = load_vts_pair(self.vts(i), self.vts(j, sym), self.shape(i), self.shape(j))
        gt.source = f"{self.corres_dir}/{self.name(i)}.vts -> {self.name(j)}" + (
            ".sym.vts" if sym else ".vts"
        )
        return gt

    def test_pairs(self) -> list[tuple[int, int]]:
        """Pairs listed in ``test_pairs.txt`` as ``(i, j)`` scan indices."""
        path = self.root / "test_pairs.txt"
        lines = _data_lines(_read_text(path))
        out = []
        for lineno, ln in lines:
            toks = ln.split()
            ms = [re.match(r"^tr_reg_(\d+)", t) for t in toks]
            if len(toks) != 2 or not all(ms):
                raise GroundTruthError(path, f"line {lineno} is not a pair of names: {ln[:60]!r}")
            out.append((int(ms[0].group(1)), int(ms[1].group(1))))
        return out


# ============================================================================================
# Splitting into pieces
# ============================================================================================


def face_adjacency_graph(shape: Shape) -> sp.csr_matrix:
    """(f, f) symmetric graph of faces sharing an edge, weighted by centroid distance.

    Faces around a non-manifold edge are chained. If the edge graph is disconnected although
    the mesh is vertex-connected (pinched vertices), faces sharing a vertex are linked too.
    """
    f = shape.faces
    nf = len(f)
    cent = shape.vertices[f].mean(axis=1)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    fid = np.tile(np.arange(nf), 3)
    _, eid = np.unique(e, axis=0, return_inverse=True)
    eid = eid.ravel()
    order = np.lexsort((fid, eid))
    eid, fid = eid[order], fid[order]
    same = eid[1:] == eid[:-1]
    a, b = fid[:-1][same], fid[1:][same]
    g = _weighted_graph(a, b, cent, nf)
    ncomp, _ = connected_components(g, directed=False)
    if ncomp > 1 and shape.n_components == 1:
        inc = sp.csr_matrix(
            (np.ones(3 * nf), (np.repeat(np.arange(nf), 3), f.ravel())),
            shape=(nf, shape.n_vertices),
        )
        share = sp.triu(inc @ inc.T, k=1).tocoo()
        g = _weighted_graph(share.row, share.col, cent, nf)
    return g


def _weighted_graph(a: NDArray, b: NDArray, cent: FloatArray, n: int) -> sp.csr_matrix:
    w = np.linalg.norm(cent[a] - cent[b], axis=1)
    w = np.maximum(w, 1e-12 * max(float(w.max(initial=0.0)), 1e-300))
    g = sp.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    g.sum_duplicates()
    return g


def _label_components(graph: sp.csr_matrix, labels: IntArray) -> IntArray:
    """Connected components of the subgraph of edges joining faces of the same label."""
    coo = graph.tocoo()
    keep = labels[coo.row] == labels[coo.col]
    sub = sp.coo_matrix(
        (np.ones(int(keep.sum())), (coo.row[keep], coo.col[keep])), shape=graph.shape
    )
    _, comp = connected_components(sub, directed=False)
    return comp


def _make_connected(graph: sp.csr_matrix, labels: IntArray, areas: FloatArray) -> IntArray:
    """Reassign every label's stray islands (all but its largest-area one) to a neighbour."""
    labels = labels.copy()
    coo = graph.tocoo()
    for _ in range(len(labels)):
        comp = _label_components(graph, labels)
        ncomp = int(comp.max()) + 1
        comp_label = np.zeros(ncomp, dtype=np.int64)
        comp_label[comp] = labels
        comp_area = np.bincount(comp, weights=areas, minlength=ncomp)
        main = np.full(int(labels.max()) + 1, -1)
        for c in np.argsort(comp_area):  # ascending: the largest ends up stored
            main[comp_label[c]] = c
        stray = np.ones(ncomp, dtype=bool)
        stray[main[main >= 0]] = False
        if not stray.any():
            return labels
        # Neighbour label with the most shared edges for each stray component.
        cr = comp[coo.row]
        cross = stray[cr] & (labels[coo.row] != labels[coo.col])
        votes = sp.coo_matrix(
            (np.ones(int(cross.sum())), (cr[cross], labels[coo.col][cross])),
            shape=(ncomp, int(labels.max()) + 1),
        ).tocsr()
        new_label = np.asarray(votes.argmax(axis=1)).ravel()
        has_nb = np.asarray(votes.sum(axis=1)).ravel() > 0
        move = stray & has_nb
        if not move.any():
            raise MeshError("split", "cannot make pieces connected (isolated face islands)")
        # Move one island per label at a time would be slower; moving all is safe because each
        # move merges an island into a neighbour it touches (the island count strictly drops).
        face_move = move[comp]
        labels[face_move] = new_label[comp[face_move]]
    return labels


def split_into_pieces(
    shape: Shape, m: int = 3, seed: int = 0, tol: float = 0.02, max_iter: int = 300
) -> IntArray:
    """Label the faces of ``shape`` with ``m`` connected pieces of roughly equal area.

    Method: ``m`` seed faces by farthest-point sampling on the face graph (geodesic
    approximation: Dijkstra over centroid distances), the first one farthest from a face drawn
    with ``seed``; then an additively weighted geodesic Voronoi partition,
    ``label(f) = argmin_i d_i(f) + b_i``, whose offsets ``b_i`` are adjusted until every cell
    holds ``area / m`` within ``tol`` (or the best partition after ``max_iter`` steps). Such
    cells are connected along shortest paths to their seed; remaining stray islands (ties)
    are merged into a neighbouring piece.

    Parameters
    ----------
    shape : Shape
        A connected mesh.
    m : int
        Number of pieces.
    seed : int
        Random seed; the result is deterministic given it.
    tol : float
        Target relative deviation of each piece's area from ``area / m``.

    Returns
    -------
    (f,) int64 ndarray
        Piece label in ``[0, m)`` of every face.
    """
    m = int(m)
    if m < 1:
        raise InputError("m", f"number of pieces must be >= 1, got {m}")
    if shape.n_faces < m:
        raise MeshError(shape.source, f"{shape.n_faces} faces cannot be split into {m} pieces")
    if shape.n_components != 1:
        raise MeshError(
            shape.source,
            f"has {shape.n_components} connected components; splitting needs a connected shape",
        )
    if m == 1:
        return np.zeros(shape.n_faces, dtype=np.int64)
    graph = face_adjacency_graph(shape)
    areas = shape.face_areas
    rng = np.random.default_rng(seed)
    start = int(rng.integers(shape.n_faces))
    d0 = dijkstra(graph, directed=False, indices=start)
    seeds = [int(np.argmax(np.where(np.isfinite(d0), d0, -1)))]
    dist = [dijkstra(graph, directed=False, indices=seeds[0])]
    while len(seeds) < m:
        dmin = np.min(dist, axis=0)
        seeds.append(int(np.argmax(np.where(np.isfinite(dmin), dmin, -1))))
        dist.append(dijkstra(graph, directed=False, indices=seeds[-1]))
    d = np.stack(dist, axis=1)  # (f, m)
    if not np.isfinite(d).all():
        raise MeshError(shape.source, "face graph is disconnected; cannot split")
    labels = _balanced_voronoi(d, areas, tol, max_iter)
    labels = _make_connected(graph, labels, areas)
    if len(np.unique(labels)) != m:
        raise MeshError(shape.source, f"splitting into {m} pieces left an empty piece")
    return labels


def _balanced_voronoi(d: FloatArray, areas: FloatArray, tol: float, max_iter: int) -> IntArray:
    """Offsets ``b`` with ``argmin_i d[:, i] + b_i`` cells of equal area (sign-adaptive steps).

    Increasing ``b_i`` shrinks cell ``i`` monotonically; each offset moves against its cell's
    area excess with its own step, which grows while the sign persists and halves on a flip.
    """
    m = d.shape[1]
    target = areas.sum() / m
    step = np.full(m, 0.05 * float(d.max()))
    b = np.zeros(m)
    best, best_dev = None, np.inf
    prev = np.zeros(m)
    for _ in range(max_iter):
        lab = np.argmin(d + b, axis=1)
        err = np.bincount(lab, weights=areas, minlength=m) / target - 1.0
        dev = float(np.abs(err).max())
        if dev < best_dev:
            best, best_dev = lab, dev
        if dev <= tol:
            break
        sign = np.sign(err)
        flip = sign * prev < 0
        step = np.where(flip, 0.5 * step, np.where(sign * prev > 0, 1.2 * step, step))
        prev = sign
        b += step * sign * np.minimum(np.abs(err), 1.0)
    log.debug("balanced Voronoi: max relative area deviation %.3f", best_dev)
    return best.astype(np.int64)


def piece_faces_submesh(shape: Shape, face_mask: NDArray, name: str) -> tuple[Shape, IntArray]:
    """Sub-mesh made of the selected faces.

    Returns
    -------
    shape : Shape
        Vertices in ``shape``'s relative order.
    kept : (n_sub,) int64 ndarray
        Index in ``shape`` of every sub-mesh vertex.
    """
    faces = shape.faces[np.asarray(face_mask, dtype=bool)]
    kept = np.unique(faces.ravel())
    remap = -np.ones(shape.n_vertices, dtype=np.int64)
    remap[kept] = np.arange(len(kept))
    return Shape(shape.vertices[kept], remap[faces], name, shape.source), kept


def _vertex_graph(shape: Shape) -> sp.csr_matrix:
    e = shape.edges
    w = np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1)
    n = shape.n_vertices
    return sp.coo_matrix(
        (np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)
    ).tocsr()


def punch_holes(
    piece: Shape,
    n_holes: int,
    radius: float,
    rng: np.random.Generator,
    min_vertices: int = 30,
    max_tries: int = 20,
) -> tuple[Shape, IntArray]:
    """Remove the faces inside ``n_holes`` small geodesic balls, keeping the piece connected.

    Centres are drawn at least ``2 * radius`` (graph distance) from the current boundary, so
    holes are interior and do not merge with each other or the boundary.

    Returns
    -------
    shape : Shape
        The holed piece.
    kept : (n_new,) int64 ndarray
        Index in ``piece`` of every remaining vertex.
    """
    kept = np.arange(piece.n_vertices, dtype=np.int64)
    cur = piece
    for h in range(int(n_holes)):
        g = _vertex_graph(cur)
        bnd = cur.boundary_vertices
        if len(bnd):
            dist_b = dijkstra(g, directed=False, indices=bnd, min_only=True)
        else:
            dist_b = np.full(cur.n_vertices, np.inf)
        cand = np.flatnonzero(dist_b > 2 * radius)
        done = False
        for _ in range(max_tries if len(cand) else 0):
            c = int(cand[rng.integers(len(cand))])
            ball = dijkstra(g, directed=False, indices=c, limit=radius) <= radius
            fmask = ~ball[cur.faces].any(axis=1)
            new, sub_kept = piece_faces_submesh(cur, fmask, cur.name)
            if new.n_vertices >= min_vertices and new.n_components == 1:
                cur, kept, done = new, kept[sub_kept], True
                break
        if not done:
            log.warning(
                "%s: no room for hole %d of %d (radius %.3g); skipped",
                piece.name,
                h + 1,
                n_holes,
                radius,
            )
            break
    return cur, kept


# ============================================================================================
# Multi-part problems
# ============================================================================================


@dataclass(eq=False)
class MultiPartProblem:
    """A full shape and several parts with ground truth.

    Attributes
    ----------
    full : Shape
    parts : list of Shape
    gts : list of GroundTruth
        ``gts[i]`` maps ``parts[i]``'s vertices to ``full``'s (``-1`` = unknown).
    name : str
    null_region : (n_full,) bool ndarray
        Full vertices covered by no part (the region X'_0 of the paper): the complement of
        the union of the parts' closed ground-truth images (see :func:`gt_image_region`).
    piece_of_source : list of (n_i,) int64 ndarray
        Index of each part vertex in the source shape the parts were cut from.
    metadata : dict
        Generation parameters (``m``, ``seed``, ``drop_piece``, ``holes``, ...).
    """

    full: Shape
    parts: list[Shape]
    gts: list[GroundTruth]
    name: str
    null_region: BoolArray
    piece_of_source: list[IntArray]
    metadata: dict = field(default_factory=dict)

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    def part_regions(self, rings: int | None = None) -> list[BoolArray]:
        """(n_full,) bool image region of every part (closing by ``rings`` one-rings).

        ``rings`` defaults to the value used for :attr:`null_region`.
        """
        if rings is None:
            rings = int(self.metadata.get("close_rings", 1))
        return [gt_image_region(self.full, gt.vertex_map, rings) for gt in self.gts]


def gt_image_region(full: Shape, vertex_map: NDArray, rings: int = 1) -> BoolArray:
    """Region of ``full`` covered by a vertex map: morphological closing of its image.

    Closing (dilate then erode by ``rings`` one-rings) fills sampling gaps of a sparse map
    without pushing the region past its true boundary.

    Returns
    -------
    (n_full,) bool ndarray
    """
    from .evaluate import gt_region

    return gt_region(full, vertex_map, rings=max(int(rings), 0), mode="close")


def make_multipart(
    source: Shape,
    full: Shape,
    gt: GroundTruth,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
    name: str | None = None,
    hole_radius: float = 0.05,
    min_vertices: int = 30,
    close_rings: int | None = None,
) -> MultiPartProblem:
    """Cut ``source`` into ``m`` pieces and build a multi-part problem against ``full``.

    Parameters
    ----------
    source : Shape
        Deformed shape to cut (e.g. a SHREC'16 partial or a FAUST pose).
    full : Shape
        Target full shape.
    gt : GroundTruth
        ``source → full`` ground truth (``source.n_vertices`` rows).
    m : int
        Number of pieces (see :func:`split_into_pieces`).
    seed : int
        Seed of the split and the holes; the problem is deterministic given it.
    drop_piece : int, optional
        Index of a piece to leave out (a missing part).
    holes : int
        Number of holes punched in *each* part.
    hole_radius : float
        Hole radius as a fraction of ``sqrt(area(source))`` (graph-geodesic ball).
    min_vertices : int
        Every part must keep at least this many vertices.
    close_rings : int, optional
        Rings of the closing that turns the parts' ground-truth images into covered regions
        (see :func:`gt_image_region`). Default: 1 for dense ground truth, 2 when it covers less
        than 95 % of the source (FAUST_r .vts maps cover about 70 %; one ring leaves about 1 %
        of the full shape's area as spurious null region there, two rings about 0.1 %).

    Returns
    -------
    MultiPartProblem
        Parts keep the source's vertex order restricted to the piece.
    """
    if not isinstance(source, Shape) or not isinstance(full, Shape):
        raise InputError("make_multipart", "source and full must be Shape objects")
    if gt.n_part != source.n_vertices:
        raise GroundTruthError(
            gt.source,
            f"has {gt.n_part} rows but source {source.name!r} has {source.n_vertices} vertices",
        )
    gt.check(full)
    if drop_piece is not None and not 0 <= int(drop_piece) < int(m):
        raise InputError("drop_piece", f"must be in [0, {int(m) - 1}], got {drop_piece}")
    if int(holes) < 0:
        raise InputError("holes", f"must be >= 0, got {holes}")
    if int(seed) < 0:
        raise InputError("seed", f"must be >= 0, got {seed}")
    name = name or f"{source.name}_m{m}_s{seed}"
    labels = split_into_pieces(source, m, seed)
    radius = float(hole_radius) * float(np.sqrt(source.area))
    parts, gts, pos = [], [], []
    piece_area = np.bincount(labels, weights=source.face_areas, minlength=m)
    for i in range(m):
        if drop_piece is not None and i == int(drop_piece):
            continue
        piece, kept = piece_faces_submesh(source, labels == i, f"{name}_part{len(parts)}")
        if holes:
            rng = np.random.default_rng([int(seed), i, 7919])
            piece, sub = punch_holes(piece, holes, radius, rng, min_vertices)
            kept = kept[sub]
        if piece.n_vertices < min_vertices or piece.n_components != 1:
            raise MeshError(
                source.source,
                f"piece {i} of {name} has {piece.n_vertices} vertices and "
                f"{piece.n_components} components; need >= {min_vertices} vertices, connected",
            )
        parts.append(piece)
        gts.append(gt.restrict(kept))
        pos.append(kept)
    if close_rings is None:
        close_rings = 1 if gt.coverage >= 0.95 else 2
    covered = np.zeros(full.n_vertices, dtype=bool)
    for g in gts:
        covered |= gt_image_region(full, g.vertex_map, close_rings)
    meta = {
        "m": int(m),
        "seed": int(seed),
        "drop_piece": None if drop_piece is None else int(drop_piece),
        "holes": int(holes),
        "hole_radius": float(hole_radius),
        "close_rings": int(close_rings),
        "source_name": source.name,
        "full_name": full.name,
        "source_n_vertices": source.n_vertices,
        "piece_area_fraction": (piece_area / piece_area.sum()).tolist(),
        "gt_source": gt.source,
    }
    return MultiPartProblem(full, parts, gts, name, ~covered, pos, meta)


def shrec16_multipart(
    root: str | Path | Shrec16Partial,
    subset: str = "cuts",
    classes: Iterable[str] | None = None,
    per_class: int | None = None,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
) -> Iterator[MultiPartProblem]:
    """Multi-part problems from SHREC'16: every partial cut into ``m`` pieces, matched to its
    null shape.

    The null region is every null-shape vertex not in the (closed) image of a piece, so it
    includes what the benchmark's cut removed.

    Parameters
    ----------
    per_class : int, optional
        At most this many partials per class (first ones in numeric order).
    """
    ds = root if isinstance(root, Shrec16Partial) else Shrec16Partial(root)
    counts: dict[str, int] = {}
    for name in ds.partials(subset, classes):
        cls = ds.class_of(name)
        if per_class is not None and counts.get(cls, 0) >= per_class:
            continue
        counts[cls] = counts.get(cls, 0) + 1
        part, full, gt, _ = ds.load(name)
        prob = make_multipart(
            part,
            full,
            gt,
            m=m,
            seed=seed,
            drop_piece=drop_piece,
            holes=holes,
            name=f"{name}_m{m}_s{seed}",
        )
        prob.metadata.update(dataset="shrec16_partial", partial=name, cls=cls)
        yield prob


def faust_multipart(
    root: str | Path | FaustR,
    pairs: Iterable[tuple[int, int]] | None = None,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
) -> Iterator[MultiPartProblem]:
    """Multi-part problems from FAUST_r: pieces of scan ``i`` matched to scan ``j``.

    Parameters
    ----------
    pairs : iterable of (i, j), optional
        Default: for each subject ``s``, scan ``10 s + 1`` cut and matched to scan ``10 s``.

    Notes
    -----
    The ground truth is sparse (about 70 % of the vertices): unmapped vertices keep ``-1``.
    """
    ds = root if isinstance(root, FaustR) else FaustR(root)
    if pairs is None:
        subjects = sorted({ds.subject(i) for i in ds.indices})
        pairs = [(10 * s + 1, 10 * s) for s in subjects]
    for i, j in pairs:
        src, full = ds.shape(i), ds.shape(j)
        gt = ds.pair_gt(i, j)
        prob = make_multipart(
            src,
            full,
            gt,
            m=m,
            seed=seed,
            drop_piece=drop_piece,
            holes=holes,
            name=f"{ds.name(i)}_to_{ds.name(j)}_m{m}_s{seed}",
        )
        prob.metadata.update(
            dataset="faust_r", source_index=int(i), full_index=int(j), subject=ds.subject(i)
        )
        yield prob


__all__ = [
    "BARY_SUM_TOL",
    "FaustR",
    "GroundTruth",
    "MultiPartProblem",
    "PartialPair",
    "Shrec16Partial",
    "default_data_root",
    "face_adjacency_graph",
    "faust_multipart",
    "gt_image_region",
    "load_ground_truth",
    "load_vts_pair",
    "make_multipart",
    "piece_faces_submesh",
    "punch_holes",
    "read_baryc_gt",
    "read_map",
    "read_mesh_file_faces",
    "read_off_faces",
    "read_vts",
    "shrec16_multipart",
    "split_into_pieces",
    "vts_map",
    "write_baryc_gt",
    "write_map",
    "write_vts",
]
