"""Property-based fuzzing of the mesh and ground-truth readers.

On arbitrary bytes, truncated or corrupted valid files (OFF, PLY ascii/binary, OBJ, STL
ascii/binary, each also gzip-compressed) the readers either return a result or raise their
documented error (:class:`MeshError` / :class:`GroundTruthError`, both
:class:`InputError`); any other exception is a bug.

Deterministic by default (``derandomize``); set ``SPFC_FUZZ_EXAMPLES=2000`` (and
``SPFC_FUZZ_RANDOM=1`` for fresh random examples) for a longer local run.
"""

from __future__ import annotations

import gzip
import os
import warnings

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spfc_core.datasets import read_baryc_gt, read_map, read_vts
from spfc_core.errors import GroundTruthError, InputError, MeshError, MeshWarning
from spfc_core.mesh import load_mesh

from .meshgen import write_off

N_EXAMPLES = int(os.environ.get("SPFC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(
    max_examples=N_EXAMPLES,
    deadline=None,
    derandomize=not os.environ.get("SPFC_FUZZ_RANDOM"),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

MESH_SUFFIXES = [".off", ".ply", ".obj", ".stl"]


def _valid_files(folder) -> dict[str, bytes]:
    """Small valid meshes in every format: name -> bytes (suffix = name's suffix)."""
    m = trimesh.creation.icosphere(subdivisions=1)
    off = folder / "valid.off"
    write_off(off, m.vertices, m.faces)
    out = {"ascii.off": off.read_bytes()}
    out["ascii.ply"] = trimesh.exchange.ply.export_ply(m, encoding="ascii")
    out["binary.ply"] = trimesh.exchange.ply.export_ply(m, encoding="binary")
    out["mesh.obj"] = trimesh.exchange.obj.export_obj(m).encode()
    out["binary.stl"] = trimesh.exchange.stl.export_stl(m)
    out["ascii.stl"] = trimesh.exchange.stl.export_stl_ascii(m).encode()
    # triangle soups: every face with its own three vertices, as many exporters write them
    soup = _soup(m.vertices, m.faces)
    soup_off = folder / "soup.off"
    write_off(soup_off, soup.vertices, soup.faces)
    out["soup.off"] = soup_off.read_bytes()
    out["soup_ascii.ply"] = trimesh.exchange.ply.export_ply(soup, encoding="ascii")
    out["soup_binary.ply"] = trimesh.exchange.ply.export_ply(soup, encoding="binary")
    out["soup.obj"] = trimesh.exchange.obj.export_obj(soup).encode()
    for name, data in out.items():  # sanity: the unmodified files load
        p = folder / name
        p.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore" if name.startswith("soup") else "error", MeshWarning)
            assert load_mesh(p).n_vertices == len(m.vertices), name
    # binary PLY with face lists of mixed lengths (trimesh cannot read it: our reader does)
    out["mixed_binary.ply"] = _mixed_binary_ply()
    (folder / "mixed_binary.ply").write_bytes(out["mixed_binary.ply"])
    with pytest.warns(MeshWarning, match="triangulated 8 polygon faces"):
        assert load_mesh(folder / "mixed_binary.ply").n_faces == 32
    return out


def _mixed_binary_ply() -> bytes:
    """A 5 x 5 grid: quads in the even cells, two triangles in the odd ones."""
    x, y = np.meshgrid(np.arange(5.0), np.arange(5.0))
    verts = np.c_[x.ravel(), y.ravel(), np.zeros(25)].astype("<f4")
    body = [verts.tobytes()]
    n_faces = 0
    for i in range(4):
        for j in range(4):
            a, b, c, d = 5 * i + j, 5 * i + j + 1, 5 * (i + 1) + j + 1, 5 * (i + 1) + j
            polys = [[a, b, c, d]] if (i + j) % 2 == 0 else [[a, b, c], [a, c, d]]
            for poly in polys:
                body.append(bytes([len(poly)]) + np.asarray(poly, "<i4").tobytes())
                n_faces += 1
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 25\nproperty float x\n"
        "property float y\nproperty float z\n"
        f"element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return header.encode() + b"".join(body)


def _soup(vertices, faces, order=None) -> trimesh.Trimesh:
    """The triangle soup of a mesh: corner ``3 f + c`` is vertex ``faces[f, c]``."""
    corners = np.asarray(vertices)[np.asarray(faces)].reshape(-1, 3)
    tris = np.arange(len(corners)).reshape(-1, 3)
    if order is not None:  # renumber the corners: file vertex order[i] is corner i
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        corners, tris = corners[np.argsort(inv)], inv[tris]
    return trimesh.Trimesh(corners, tris, process=False)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    return folder, _valid_files(folder)


def _load_only_mesh_error(path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            shape = load_mesh(path)
        except MeshError as exc:
            assert str(path) in str(exc), f"message does not name the file: {exc}"
            return
    assert shape.n_vertices > 0 and shape.n_faces > 0


@FUZZ
@given(
    data=st.binary(max_size=600),
    suffix=st.sampled_from(MESH_SUFFIXES),
    gz=st.booleans(),
    header=st.sampled_from([b"", b"OFF\n", b"ply\n", b"solid x\n", b"v 0 0 0\n", b"OFF\n3 1 0\n"]),
)
def test_load_mesh_random_bytes(work, data, suffix, gz, header):
    folder, _ = work
    path = folder / f"random{suffix}{'.gz' if gz else ''}"
    payload = header + data
    path.write_bytes(gzip.compress(payload) if gz and data[:1] != b"\x00" else payload)
    _load_only_mesh_error(path)


@FUZZ
@given(data=st.data(), gz=st.booleans())
def test_load_mesh_truncated_or_corrupted_valid_files(work, data, gz):
    folder, valid = work
    name = data.draw(st.sampled_from(sorted(valid)), label="file")
    blob = bytearray(valid[name])
    action = data.draw(st.sampled_from(["truncate", "flip", "insert", "both"]), label="action")
    if action in ("flip", "both", "insert"):
        for _ in range(data.draw(st.integers(1, 8), label="n_edits")):
            pos = data.draw(st.integers(0, len(blob) - 1), label="pos")
            byte = data.draw(st.sampled_from(list(b"0123456789 -.e\n\x00\xffnax#")), label="b")
            if action == "insert":
                blob.insert(pos, byte)
            else:
                blob[pos] = byte
    if action in ("truncate", "both"):
        blob = blob[: data.draw(st.integers(0, len(blob)), label="cut")]
    payload = bytes(blob)
    if gz:
        payload = gzip.compress(payload)
        if data.draw(st.booleans(), label="truncate_gz"):
            payload = payload[: data.draw(st.integers(0, len(payload)), label="gzcut")]
    path = folder / ("fuzzed_" + name + (".gz" if gz else ""))
    path.write_bytes(payload)
    _load_only_mesh_error(path)


@FUZZ
@given(
    subdivisions=st.integers(0, 2),
    seed=st.integers(0, 2**16),
    jitter=st.sampled_from([0.0, 1e-9, 1e-7]),
    keep=st.floats(0.3, 1.0),
    fmt=st.sampled_from(["off", "obj", "ascii.ply", "binary.ply"]),
)
def test_triangle_soups_merge_back_to_the_mesh(work, subdivisions, seed, jitter, keep, fmt):
    """A soup (any corner order, coordinates jittered below the tolerance, any subset of
    faces) loads as the mesh it came from, and every file vertex maps to its corner's vertex."""
    folder, _ = work
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    faces = m.faces[rng.random(len(m.faces)) < keep]
    if len(faces) == 0:
        faces = m.faces[:1]
    order = rng.permutation(3 * len(faces))
    soup = _soup(m.vertices, faces, order)
    corners = np.asarray(soup.vertices) + jitter * rng.standard_normal(soup.vertices.shape)
    soup = trimesh.Trimesh(corners, soup.faces, process=False)
    path = folder / f"fuzz_soup.{fmt}"
    if fmt == "off":
        write_off(path, soup.vertices, soup.faces)
    elif fmt == "obj":
        path.write_text(trimesh.exchange.obj.export_obj(soup, digits=12))
    else:
        path.write_bytes(trimesh.exchange.ply.export_ply(soup, encoding=fmt.split(".")[0]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MeshWarning)
        shape = load_mesh(path)
    used = np.unique(faces)
    assert shape.n_vertices == len(used) and shape.n_faces == len(faces)
    merged = [str(w.message) for w in caught if "coincident vertices" in str(w.message)]
    n_merged = len(corners) - len(used)
    if n_merged:
        assert len(merged) == 1 and merged[0].startswith(f"{path}: merged {n_merged} coincident")
    else:
        assert merged == []
    assert shape.n_source_vertices == len(corners) == len(shape.file_to_vertex)
    np.testing.assert_allclose(shape.vertices[shape.file_to_vertex], corners, atol=1e-6)
    # the representative of a merged vertex is its lowest file index
    lowest = np.full(shape.n_vertices, len(corners))
    np.minimum.at(lowest, shape.file_to_vertex, np.arange(len(corners)))
    np.testing.assert_array_equal(shape.vertex_ids, lowest)
    np.testing.assert_array_equal(shape.from_file_index(shape.vertex_ids), np.arange(len(used)))


_TOKENS = list("0123456789 -+.eE\n\t#xnaif") + [
    "nan",
    "inf",
    "1e999",
    "99999999999999999999",
    "\r\n",
    "\x00",
    "-1",
    "\n3 ",
    "1e-400",
]
_TEXT = st.lists(st.sampled_from(_TOKENS), max_size=120).map("".join)


def _only_gt_error(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except GroundTruthError as exc:
        assert isinstance(exc, InputError)
        return None


def _write(path, text: str, gz: bool, raw: bytes | None = None) -> None:
    data = raw if raw is not None else text.encode("utf-8", "surrogatepass")
    path.write_bytes(gzip.compress(data) if gz else data)


@FUZZ
@given(
    text=_TEXT,
    raw=st.one_of(st.none(), st.binary(max_size=200)),
    gz=st.booleans(),
    n_part=st.one_of(st.none(), st.integers(0, 20)),
    n_full=st.one_of(st.none(), st.integers(0, 50)),
)
def test_read_map_and_vts(work, text, raw, gz, n_part, n_full):
    folder, _ = work
    p = folder / ("fz.map" + (".gz" if gz else ""))
    _write(p, text, gz, raw)
    m = _only_gt_error(read_map, p, n_part=n_part, n_full=n_full)
    if m is not None:
        assert m.dtype == np.int64 and m.ndim == 1 and (m >= -1).all()
    q = folder / ("fz.vts" + (".gz" if gz else ""))
    _write(q, text, gz, raw)
    v = _only_gt_error(read_vts, q, n_vertices=n_full)
    if v is not None:
        assert v.dtype == np.int64 and (v >= 0).all()


@pytest.fixture(scope="module")
def full_shape(work):
    folder, valid = work
    return load_mesh(folder / "ascii.off")


_ROW = st.tuples(
    st.one_of(st.integers(-3, 100), st.sampled_from(["x", "1.5", "nan", "1e30"])),
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(["a", "0.5"])),
    st.floats(-2, 2),
    st.floats(-2, 2),
).map(lambda r: " ".join(str(x) for x in r))


@settings(
    FUZZ,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(
    rows=st.lists(_ROW, max_size=12),
    junk=_TEXT,
    mode=st.sampled_from(["rows", "junk", "both"]),
    gz=st.booleans(),
    n_part=st.one_of(st.none(), st.integers(0, 12)),
)
def test_read_baryc_gt(work, full_shape, rows, junk, mode, gz, n_part):
    folder, _ = work
    text = {"rows": "\n".join(rows), "junk": junk, "both": "\n".join(rows) + junk}[mode]
    p = folder / ("fz.baryc_gt" + (".gz" if gz else ""))
    _write(p, text, gz)
    gt = _only_gt_error(read_baryc_gt, p, full_shape, n_part=n_part)
    if gt is not None:
        assert gt.vertex_map.max(initial=-1) < full_shape.n_vertices
