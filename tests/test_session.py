"""Session files (spfc_core.session): round trips, referenced meshes, and hostile input."""

from __future__ import annotations

import io
import json
import pickle
import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spfc_core import InputError, Shape
from spfc_core import session as session_module
from spfc_core.datasets import GroundTruth
from spfc_core.hints import Hint
from spfc_core.pins import Pin
from spfc_core.pipeline import MatchResult, PartResult, fast_test_config
from spfc_core.session import (
    MANIFEST,
    Session,
    TimelineFrame,
    read_session,
    shape_digest,
    write_session,
)

from .meshgen import icosphere, write_off

# ---- a small session -----------------------------------------------------------------------


def _problem() -> tuple[Shape, list[Shape], list[np.ndarray]]:
    full = icosphere(2)
    z = full.vertices[:, 2]
    cap0, kept0 = full.submesh(z > 0.3, name="cap0")
    cap1, kept1 = full.submesh(z < -0.3, name="cap1")
    return full, [cap0, cap1], [kept0, kept1]


def _result(full: Shape, parts: list[Shape], kept: list[np.ndarray]) -> MatchResult:
    n = full.n_vertices
    rng = np.random.default_rng(0)
    out = []
    for i, (part, k) in enumerate(zip(parts, kept, strict=True)):
        eta = np.zeros(n, np.float32)
        eta[k] = 0.9
        p2p = k.astype(np.int64).copy()
        p2p[0] = -1
        out.append(
            PartResult(
                name=part.name,
                p2p=p2p,
                p2p_solver=np.roll(p2p, 1),
                eta=eta,
                C=rng.normal(size=(6, 6)),
                Q=rng.normal(size=(6, 3 + i)),
                r=3 + i,
                confidence=0.25 + i / 2,
                confidence_signals={"descriptor": 0.5, "orientation": float("nan")},
            )
        )
    etas = np.vstack([np.full(n, 0.1, np.float32)] + [p.eta for p in out])
    return MatchResult(
        parts=out,
        eta_null=etas[0],
        labels=np.argmax(etas, axis=0).astype(np.int64),
        energies=[{"total": 1.5, "data": float("nan")}, {"total": 1.2, "data": 0.3}],
        timings={"total": 3.0, "solver": 2.0},
        config=fast_test_config(),
        scale=0.25,
        working_resolution={"full": [n, n]},
        pins=[Pin(0, 1, int(kept[0][1])), Pin(1, 0, int(kept[1][0]))],
        hints=[Hint(0, int(kept[0][2])), Hint(None, int(np.flatnonzero(eta == 0)[0]))],
    )


def _session(with_timeline: bool = True) -> Session:
    full, parts, kept = _problem()
    result = _result(full, parts, kept)
    n = full.n_vertices
    gt1 = GroundTruth(
        kept[1],
        bary_faces=np.zeros(parts[1].n_vertices, np.int64),
        bary_weights=np.tile([1.0, 0.0, 0.0], (parts[1].n_vertices, 1)),
        source="cap1.baryc_gt",
    )
    report = {
        "parts": [
            {"name": "cap0", "iou": 0.9, "curve": [0.1, 0.5, 1.0], "mean_geodesic_error": 0.01},
            {"name": "cap1", "iou": float("nan"), "curve": [0.0, 0.2, 1.0]},
        ],
        "all": {"mean_geodesic_error": 0.02},
    }
    timeline = None
    if with_timeline:
        timeline = [
            TimelineFrame("z-step", "solver z-step", eta=result.etas.astype(np.float16)),
            TimelineFrame(
                "zoomout", "ZoomOut", p2p=[p.astype(np.int32) for p in result.p2p], eta_ref=0
            ),
            TimelineFrame(
                "done", "final result", p2p=[p.astype(np.int32) for p in result.p2p], eta_ref=0
            ),
        ]
    return Session(
        full=full,
        parts=parts,
        gts=[GroundTruth(kept[0], source="cap0.map"), gt1],
        config=fast_test_config(),
        result=result,
        report=report,
        errors=[np.linspace(0, 1, parts[0].n_vertices), None],
        thresholds=np.array([0.0, 0.1, 0.2]),
        timeline=timeline,
        pins=np.array([[0, 1, int(kept[0][1])], [1, 0, int(kept[1][0])]]),
        hints=np.zeros((2, n), bool),
        hints_null=np.ones(n, bool),
        app={"display": {"overlay": "tpfpfn"}, "timeline_position": 2},
    )


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    path = tmp_path / "s.spfc"
    write_session(path, _session())
    return path


def _assert_same_shape(a: Shape, b: Shape) -> None:
    assert a.name == b.name and a.source == b.source
    for attr in ("vertices", "faces", "vertex_ids", "file_to_vertex"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    assert a.n_source_vertices == b.n_source_vertices


def _assert_same_result(a: MatchResult, b: MatchResult) -> None:
    assert len(a.parts) == len(b.parts)
    for pa, pb in zip(a.parts, b.parts, strict=True):
        for f in ("p2p", "p2p_solver", "eta", "C", "Q"):
            np.testing.assert_array_equal(getattr(pa, f), getattr(pb, f))
            assert getattr(pa, f).dtype == getattr(pb, f).dtype
        assert (pa.name, pa.r, pa.confidence) == (pb.name, pb.r, pb.confidence)
        assert pa.confidence_signals.keys() == pb.confidence_signals.keys()
        np.testing.assert_array_equal(
            list(pa.confidence_signals.values()), list(pb.confidence_signals.values())
        )
    np.testing.assert_array_equal(a.eta_null, b.eta_null)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert json.dumps(a.energies) == json.dumps(b.energies)  # nan kept
    assert a.timings == b.timings and a.scale == b.scale
    assert a.working_resolution == b.working_resolution
    assert a.config == b.config
    assert a.pins == b.pins and a.hints == b.hints  # what the result was computed with


# ---- round trips ---------------------------------------------------------------------------


def test_round_trip_keeps_everything(saved: Path) -> None:
    original = _session()
    back = read_session(saved)
    _assert_same_shape(original.full, back.full)
    for a, b in zip(original.parts, back.parts, strict=True):
        _assert_same_shape(a, b)
    _assert_same_result(original.result, back.result)
    for ga, gb in zip(original.gts, back.gts, strict=True):
        np.testing.assert_array_equal(ga.vertex_map, gb.vertex_map)
        assert ga.source == gb.source
        assert (ga.bary_faces is None) == (gb.bary_faces is None)
    np.testing.assert_array_equal(original.gts[1].bary_weights, back.gts[1].bary_weights)
    assert back.config == original.config
    assert json.dumps(back.report) == json.dumps(original.report)
    np.testing.assert_array_equal(back.errors[0], original.errors[0])
    assert back.errors[1] is None
    np.testing.assert_array_equal(back.thresholds, original.thresholds)
    assert [(f.stage, f.label, f.eta_ref) for f in back.timeline] == [
        (f.stage, f.label, f.eta_ref) for f in original.timeline
    ]
    np.testing.assert_array_equal(back.timeline[0].eta, original.timeline[0].eta)
    np.testing.assert_array_equal(back.timeline[2].p2p[1], original.timeline[2].p2p[1])
    np.testing.assert_array_equal(back.pins, original.pins)
    np.testing.assert_array_equal(back.hints, original.hints)
    np.testing.assert_array_equal(back.hints_null, original.hints_null)
    assert back.app == original.app and back.notes == []
    with zipfile.ZipFile(saved) as zf:  # plain data only: JSON and .npy members
        assert all(n == MANIFEST or n.endswith(".npy") for n in zf.namelist())
        json.loads(zf.read(MANIFEST), parse_constant=pytest.fail)  # strict JSON (no NaN)


def test_a_point_cloud_keeps_its_normals(tmp_path: Path) -> None:
    s = _session(with_timeline=False)
    cloud = Shape(
        s.parts[0].vertices,
        np.zeros((0, 3), np.int64),
        name="cloud",
        point_normals=np.tile([0.0, 0.0, 1.0], (s.parts[0].n_vertices, 1)),
    )
    s.parts[0] = cloud
    write_session(tmp_path / "c.spfc", s)
    back = read_session(tmp_path / "c.spfc").parts[0]
    assert back.is_point_cloud
    np.testing.assert_array_equal(back.point_normals, cloud.point_normals)


def test_a_large_timeline_is_left_out_with_a_note(tmp_path: Path) -> None:
    notes = write_session(tmp_path / "t.spfc", _session(), timeline_limit=100)
    assert notes and "timeline left out" in notes[0]
    back = read_session(tmp_path / "t.spfc")
    assert back.timeline is None and back.notes == notes
    assert back.result is not None


def test_saving_over_a_file_is_atomic(saved: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    before = saved.read_bytes()

    def broken(arr):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(session_module, "npy_bytes", broken)
    with pytest.raises(InputError, match="No space left"):
        write_session(saved, _session())
    assert saved.read_bytes() == before
    assert sorted(p.name for p in saved.parent.iterdir()) == ["s.spfc"]  # no temp file left
    with pytest.raises(InputError, match="does not exist"):
        write_session(saved.parent / "missing" / "x.spfc", _session())


# ---- referenced meshes ---------------------------------------------------------------------


def _referenced(tmp_path: Path) -> tuple[Path, Path, Session]:
    """A session whose shapes come from OFF files in ``tmp_path/meshes``."""
    from spfc_core import load_mesh

    s = _session(with_timeline=False)
    folder = tmp_path / "meshes"
    folder.mkdir()
    for name, shape in [("full", s.full), ("cap0", s.parts[0]), ("cap1", s.parts[1])]:
        write_off(folder / f"{name}.off", shape.vertices, shape.faces)
    s.full = load_mesh(folder / "full.off")
    s.parts = [load_mesh(folder / "cap0.off"), load_mesh(folder / "cap1.off")]
    path = folder / "ref.spfc"
    write_session(path, s, mesh_mode="reference")
    return path, folder, s


def test_referenced_meshes_round_trip_and_move_with_the_session(tmp_path: Path) -> None:
    path, folder, s = _referenced(tmp_path)
    with zipfile.ZipFile(path) as zf:
        assert not any(n.startswith("meshes/") for n in zf.namelist())
    back = read_session(path)
    assert shape_digest(back.full) == shape_digest(s.full)
    moved = shutil.move(folder, tmp_path / "elsewhere")  # found relative to the session
    back = read_session(Path(moved) / "ref.spfc")
    assert Path(back.full.source).parent == Path(moved).resolve()
    _assert_same_result(s.result, back.result)


def test_a_changed_referenced_mesh_is_refused_naming_it(tmp_path: Path) -> None:
    path, folder, s = _referenced(tmp_path)
    cap = folder / "cap1.off"
    write_off(cap, s.parts[1].vertices * 1.01, s.parts[1].faces)
    with pytest.raises(InputError, match="changed since the session was saved") as info:
        read_session(path)
    assert str(cap) in str(info.value) and str(path) in str(info.value)


def test_a_missing_referenced_mesh_is_refused_naming_it(tmp_path: Path) -> None:
    path, folder, _ = _referenced(tmp_path)
    (folder / "full.off").unlink()
    with pytest.raises(InputError, match="is missing") as info:
        read_session(path)
    assert "full.off" in str(info.value)


def test_a_shape_without_a_file_cannot_be_referenced(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no file to refer to"):
        write_session(tmp_path / "x.spfc", _session(), mesh_mode="reference")
    assert not (tmp_path / "x.spfc").exists()


# ---- hostile and damaged files -------------------------------------------------------------


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _rewrite(path: Path, members: dict[str, bytes] | list[tuple[str, bytes]]) -> Path:
    items = members.items() if isinstance(members, dict) else members
    out = path.with_name("bad.spfc")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in items:
            zf.writestr(name, data)
    return out


def _npy(arr: np.ndarray, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def _manifest(path: Path) -> dict:
    return json.loads(_members(path)[MANIFEST])


def _with_manifest(path: Path, change) -> Path:
    members = _members(path)
    manifest = json.loads(members[MANIFEST])
    change(manifest)
    members[MANIFEST] = json.dumps(manifest).encode()
    return _rewrite(path, members)


def _refused(path: Path, *words: str) -> str:
    with pytest.raises(InputError) as info:
        read_session(path)
    text = str(info.value)
    assert str(path) in text, text
    assert session_module._UNEXPECTED not in text, text  # a planned message, not the fallback
    for w in words:
        assert w in text, text
    return text


def test_not_a_zip(tmp_path: Path) -> None:
    bad = tmp_path / "x.spfc"
    bad.write_text("OFF\n3 1 0\n")
    _refused(bad, "not a readable zip")


def test_missing_file(tmp_path: Path) -> None:
    _refused(tmp_path / "nothing.spfc", "no such session file")


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9, 0.999])
def test_truncated_zip(saved: Path, keep: float) -> None:
    data = saved.read_bytes()
    saved.write_bytes(data[: int(len(data) * keep)])
    _refused(saved)


def test_missing_member(saved: Path) -> None:
    members = _members(saved)
    del members["result/part_1/p2p.npy"]
    _refused(_rewrite(saved, members), "result/part_1/p2p.npy", "missing")


def test_missing_manifest(saved: Path) -> None:
    members = _members(saved)
    del members[MANIFEST]
    _refused(_rewrite(saved, members), "manifest.json", "missing")


def test_not_a_session_manifest(saved: Path) -> None:
    _refused(_with_manifest(saved, lambda m: m.update(format="other")), "not an spfc session")


def test_a_newer_format_is_refused(saved: Path) -> None:
    _refused(_with_manifest(saved, lambda m: m.update(version=99)), "newer spfc")


def test_manifest_that_is_not_json(saved: Path) -> None:
    members = _members(saved)
    members[MANIFEST] = b"{" * 100_000
    _refused(_rewrite(saved, members), "not valid JSON")


def test_wrong_dtype(saved: Path) -> None:
    members = _members(saved)
    members["meshes/full/vertices.npy"] = _npy(np.zeros((162, 3), np.int64))
    _refused(_rewrite(saved, members), "vertices", "dtype int64")


def test_an_npy_header_that_is_not_a_literal(saved: Path) -> None:
    """numpy parses such a header with tokenize, whose TokenError must become the message."""
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (162,"
    header += b" " * (63 - len(header) % 64) + b"\n"
    members = _members(saved)
    members["meshes/full/vertices.npy"] = (
        b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header
    )
    _refused(_rewrite(saved, members), "vertices", "not a valid .npy array")


def test_wrong_shape(saved: Path) -> None:
    members = _members(saved)
    members["meshes/part_0/faces.npy"] = _npy(np.zeros((5, 4), np.int64))
    _refused(_rewrite(saved, members), "faces", "shape (5, 4)")


def test_result_arrays_that_do_not_fit_the_meshes(saved: Path) -> None:
    members = _members(saved)
    n = len(np.load(io.BytesIO(members["result/eta_null.npy"])))
    members["result/eta_null.npy"] = _npy(np.zeros(n + 1, np.float32))
    _refused(_rewrite(saved, members), "eta_null", f"expected ({n},)")


def test_map_values_outside_the_full_shape(saved: Path) -> None:
    members = _members(saved)
    p2p = np.load(io.BytesIO(members["result/part_0/p2p.npy"]))
    p2p[3] = 10**6
    members["result/part_0/p2p.npy"] = _npy(p2p)
    _refused(_rewrite(saved, members), "p2p", "values must lie in")


def test_faces_outside_the_vertices(saved: Path) -> None:
    members = _members(saved)
    faces = np.load(io.BytesIO(members["meshes/full/faces.npy"]))
    faces[0, 0] = -5
    members["meshes/full/faces.npy"] = _npy(faces)
    _refused(_rewrite(saved, members), "faces", "values must lie in")


def test_nan_vertices(saved: Path) -> None:
    members = _members(saved)
    verts = np.load(io.BytesIO(members["meshes/full/vertices.npy"]))
    verts[2, 1] = np.nan
    members["meshes/full/vertices.npy"] = _npy(verts)
    _refused(_rewrite(saved, members), "NaN")


def test_part_counts_that_disagree(saved: Path) -> None:
    def drop_result_part(m):
        m["result"]["parts"] = m["result"]["parts"][:1]

    _refused(_with_manifest(saved, drop_result_part), "has 1 parts")


def test_pickled_npy_is_never_unpickled(saved: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(pickle, "load", lambda *a, **k: calls.append(a))
    members = _members(saved)
    members["meshes/full/file_to_vertex.npy"] = _npy(np.array([object()] * 3), allow_pickle=True)
    _refused(_rewrite(saved, members), "Python objects")
    assert calls == []


def test_an_npy_header_declaring_a_huge_array(saved: Path) -> None:
    members = _members(saved)
    real = _npy(np.zeros(4, np.int64))
    header = real.replace(b"(4,)", b"(10000000000,)".ljust(4))
    header_len = struct.unpack("<H", real[8:10])[0]
    new_len = header_len + len(b"(10000000000,)") - len(b"(4,)")
    body = header[10 : 10 + new_len].ljust(((10 + new_len + 63) // 64) * 64 - 10)
    body = body[:-1] + b"\n"
    members["meshes/full/file_to_vertex.npy"] = (
        real[:8] + struct.pack("<H", len(body)) + body + real[10 + header_len :]
    )
    _refused(_rewrite(saved, members), "file_to_vertex", "declares 80,000,000,000 bytes")


def test_a_member_declaring_a_huge_size(saved: Path) -> None:
    data = bytearray(saved.read_bytes())
    name = b"meshes/full/vertices.npy"
    at = data.rfind(b"PK\x01\x02", 0, data.rfind(name))  # its central directory entry
    data[at + 24 : at + 28] = struct.pack("<I", 0xFFFFFFF0)  # uncompressed size ~ 4 GiB
    saved.write_bytes(bytes(data))
    _refused(saved, "meshes/full/vertices.npy", "declares")


@pytest.mark.parametrize(
    "name", ["../evil.npy", "/etc/passwd", "meshes/../../x.npy", "C:/x.npy", "a\\..\\b.npy"]
)
def test_unsafe_member_paths(saved: Path, name: str) -> None:
    members = _members(saved)
    members[name] = b"x"
    _refused(_rewrite(saved, members), "unsafe path")


def test_a_member_name_that_is_not_utf8(saved: Path) -> None:
    """A damaged name of a member flagged UTF-8 (zipfile decodes it on opening; found by the
    fuzz test below)."""
    data = bytearray(saved.read_bytes())
    at = data.rfind(b"PK\x01\x02")  # the last member's central directory entry
    data[at + 9] |= 0x08  # general-purpose flag bit 11: the name is UTF-8
    data[at + 46] = 0xCD  # its first name byte: a lead byte without continuation
    saved.write_bytes(bytes(data))
    _refused(saved, "is damaged", "not valid UTF-8")


def test_a_duplicate_member(saved: Path) -> None:
    members = list(_members(saved).items())
    members.append(("result/labels.npy", _npy(np.zeros(3, np.int64))))
    with pytest.warns(UserWarning, match="Duplicate name"):
        bad = _rewrite(saved, members)
    _refused(bad, "appears twice")


def test_wrong_manifest_types(saved: Path) -> None:
    _refused(_with_manifest(saved, lambda m: m.update(n_parts="2")), "n_parts", "wrong type")
    _refused(_with_manifest(saved, lambda m: m["meshes"].pop("part_1")), "part_1", "missing")
    _refused(_with_manifest(saved, lambda m: m["config"].update(bogus=1)), "unknown config key")


def test_bad_pins_are_refused(saved: Path) -> None:
    members = _members(saved)
    members["pins.npy"] = _npy(np.array([[5, 0, 0]]))
    _refused(_rewrite(saved, members), "pins (part)")


def test_bad_result_pins_and_hints_are_refused(saved: Path) -> None:
    members = _members(saved)
    members["result/pins.npy"] = _npy(np.array([[0, 1, 10**6]]))
    _refused(_rewrite(saved, members), "result pins", "out of range")
    members = _members(saved)
    members["result/hints.npy"] = _npy(np.array([[7, 0]]))
    _refused(_rewrite(saved, members), "result hints", "unknown part 7")
    members = _members(saved)
    members["result/hints.npy"] = _npy(np.zeros((2, 3), np.int64))
    _refused(_rewrite(saved, members), "result hints")


# ---- fuzzing -------------------------------------------------------------------------------

_VALID: dict[str, bytes] = {}


def _valid_bytes(tmp_path_factory) -> bytes:
    if "data" not in _VALID:
        path = tmp_path_factory.mktemp("fuzz") / "v.spfc"
        write_session(path, _session())
        _VALID["data"] = path.read_bytes()
    return _VALID["data"]


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzz_damaged_bytes(tmp_path_factory, data) -> None:
    """Flipped bytes and cuts anywhere: a session or a planned InputError, never a crash."""
    raw = bytearray(_valid_bytes(tmp_path_factory))
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    path = tmp_path_factory.mktemp("f") / "x.spfc"
    path.write_bytes(bytes(raw))
    try:
        read_session(path)
    except InputError as exc:
        assert session_module._UNEXPECTED not in str(exc), str(exc)


_json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 10**12) | st.floats() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzz_manifest_values(tmp_path_factory, data) -> None:
    """Any manifest entry replaced by any JSON value: a session or a planned InputError."""
    raw = _valid_bytes(tmp_path_factory)
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    manifest = json.loads(members[MANIFEST])
    paths = [p for p in _paths(manifest) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(paths))
        node = manifest
        try:
            for key in where[:-1]:
                node = node[key]
            node[where[-1]] = data.draw(_json_values)
        except (KeyError, IndexError, TypeError):
            continue
    members[MANIFEST] = json.dumps(manifest).encode()
    path = tmp_path_factory.mktemp("m") / "x.spfc"
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    try:
        read_session(path)
    except InputError as exc:
        assert session_module._UNEXPECTED not in str(exc), str(exc)


_dtypes = st.sampled_from(
    ["<f8", ">f8", "<f4", "<f2", "<i8", ">i4", "<i2", "|u1", "|b1", "<c8", "<U3", "|S2", "<M8[s]"]
)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzz_array_members(tmp_path_factory, data) -> None:
    """Any array member replaced by an array of any dtype and shape, or by junk bytes."""
    raw = _valid_bytes(tmp_path_factory)
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    name = data.draw(st.sampled_from(sorted(n for n in members if n.endswith(".npy"))))
    if data.draw(st.booleans()):
        shape = tuple(data.draw(st.lists(st.integers(0, 200), max_size=3)))
        arr = np.zeros(shape, dtype=data.draw(_dtypes))
        members[name] = _npy(arr)
    else:
        members[name] = data.draw(st.binary(max_size=200))
    path = tmp_path_factory.mktemp("a") / "x.spfc"
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    try:
        read_session(path)
    except InputError as exc:
        assert session_module._UNEXPECTED not in str(exc), str(exc)
