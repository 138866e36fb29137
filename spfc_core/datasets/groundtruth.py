"""Ground-truth correspondences: the :class:`GroundTruth` map and its file readers/writers.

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
"""

from __future__ import annotations

import gzip
import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import GroundTruthError, InputError, MeshError
from ..fileio import atomic_write_text
from ..mesh import Shape, mesh_format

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
    from .. import mesh as _mesh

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


__all__ = [
    "BARY_SUM_TOL",
    "GroundTruth",
    "file_vertex_count",
    "load_ground_truth",
    "load_vts_pair",
    "read_baryc_gt",
    "read_map",
    "read_mesh_file_faces",
    "read_off_faces",
    "read_vts",
    "vts_map",
    "write_baryc_gt",
    "write_map",
    "write_vts",
]
