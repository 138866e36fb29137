"""Plain-data zip archives: JSON and ``.npy`` members, read with checks before any data.

:class:`ArchiveReader` refuses members with unsafe paths (absolute, ``..``, drives), duplicate
names, declared sizes above the caps, and arrays whose header (dtype, shape, size) is not what
the caller expects; arrays are read with ``allow_pickle=False`` only after those checks, so a
hostile file can neither run code nor make the reader allocate what the file does not hold.
Every problem is an :class:`~spfc_core.errors.InputError` naming the archive. Used by
:mod:`spfc_core.session`.
"""

from __future__ import annotations

import io
import math
import tokenize
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

MAX_MEMBER_BYTES = 1 << 30
"""Largest uncompressed member accepted (1 GiB)."""
MAX_TOTAL_BYTES = 4 << 30
"""Largest uncompressed total accepted (4 GiB)."""
MAX_MANIFEST_BYTES = 64 << 20
MAX_MEMBERS = 20_000
MAX_NPY_HEADER = 10_000


def to_json(obj: Any) -> Any:
    """Plain JSON values; numpy scalars/arrays converted, non-finite floats tagged."""
    if isinstance(obj, dict):
        return {str(k): to_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json(obj.tolist())
    if isinstance(obj, np.generic):
        return to_json(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return {"$float": "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")}
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"cannot store {type(obj).__name__} in a session")


def from_json_hook(d: dict) -> Any:
    if len(d) == 1 and "$float" in d and d["$float"] in ("nan", "inf", "-inf"):
        return float(d["$float"])
    return d


def npy_bytes(arr: NDArray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


class ArchiveReader:
    """Checked access to the members of an open zip archive of JSON and ``.npy`` members."""

    def __init__(self, path: Path, zf: zipfile.ZipFile) -> None:
        self.path = path
        self.zf = zf
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            self.fail(f"has {len(infos)} members, more than a session holds ({MAX_MEMBERS})")
        self.members: dict[str, zipfile.ZipInfo] = {}
        total = 0
        for info in infos:
            name = info.filename
            check_member_name(self, name)
            if name in self.members:
                self.fail(f"member {name!r} appears twice")
            if info.file_size > MAX_MEMBER_BYTES:
                self.fail(
                    f"member {name!r} declares {info.file_size:,} bytes, more than the "
                    f"{MAX_MEMBER_BYTES:,} a session member may have"
                )
            total += info.file_size
            self.members[name] = info
        if total > MAX_TOTAL_BYTES:
            self.fail(f"declares {total:,} bytes in all, more than {MAX_TOTAL_BYTES:,}")

    def fail(self, problem: str) -> None:
        raise InputError(self.path, problem)

    def _info(self, name: str) -> zipfile.ZipInfo:
        info = self.members.get(name)
        if info is None:
            self.fail(f"member {name!r} is missing (the file is incomplete or damaged)")
        return info

    def has(self, name: str) -> bool:
        return name in self.members

    def read_bytes(self, name: str, limit: int) -> bytes:
        info = self._info(name)
        if info.file_size > limit:
            self.fail(f"member {name!r} has {info.file_size:,} bytes, more than {limit:,}")
        with self.zf.open(info) as fh:
            data = fh.read(limit + 1)
        if len(data) != info.file_size:
            self.fail(f"member {name!r} is damaged (its size differs from the declared one)")
        return data

    def array(
        self, name: str, kinds: str, shape: Sequence[int | None] | None, what: str = ""
    ) -> NDArray:
        """Array ``name`` with a dtype kind in ``kinds`` and shape ``shape`` (an entry
        ``None`` = any length; ``shape=None``: any shape), checked from its header before
        its data is read."""
        what = what or name
        info = self._info(name)
        with self.zf.open(info) as fh:
            try:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    header = np.lib.format.read_array_header_1_0(fh, MAX_NPY_HEADER)
                elif version in ((2, 0), (3, 0)):
                    header = np.lib.format.read_array_header_2_0(fh, MAX_NPY_HEADER)
                else:
                    raise ValueError(f"unknown .npy version {version}")
            # numpy falls back to tokenize on a header that is not a literal: TokenError
            except (ValueError, EOFError, SyntaxError, TypeError, tokenize.TokenError) as exc:
                self.fail(f"{what}: not a valid .npy array ({exc})")
            header_len = fh.tell()
        arr_shape, fortran, dtype = header
        if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
            self.fail(f"{what}: holds Python objects or records ({dtype}); only numbers are read")
        if dtype.kind not in kinds:
            self.fail(f"{what}: has dtype {dtype}, expected {_kind_text(kinds)}")
        if shape is not None and (
            len(arr_shape) != len(shape)
            or any(
                want is not None and got != want
                for got, want in zip(arr_shape, shape, strict=False)
            )
        ):
            dims = ["*" if s is None else str(s) for s in shape]
            want_text = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
            self.fail(f"{what}: has shape {tuple(arr_shape)}, expected {want_text}")
        nbytes = math.prod(arr_shape) * dtype.itemsize
        if header_len + nbytes != info.file_size:
            self.fail(
                f"{what}: its header declares {nbytes:,} bytes of data but the member holds "
                f"{info.file_size - header_len:,}"
            )
        data = self.read_bytes(name, MAX_MEMBER_BYTES)
        arr = np.load(io.BytesIO(data), allow_pickle=False)
        return np.ascontiguousarray(arr, dtype=dtype.newbyteorder("="))


def _kind_text(kinds: str) -> str:
    names = {"i": "integers", "u": "integers", "f": "floats", "b": "booleans"}
    return " or ".join(dict.fromkeys(names[k] for k in kinds))


def check_member_name(r: ArchiveReader, name: str) -> None:
    parts = name.split("/")
    if (
        not name
        or name.startswith(("/", "\\"))
        or "\\" in name
        or "\x00" in name
        or (len(name) > 1 and name[1] == ":")
        or any(p in ("..", ".") for p in parts)
    ):
        r.fail(f"member {name!r} has an unsafe path (absolute, '..' or a drive); refused")


def get_field(
    r: ArchiveReader, table: Any, key: str, types: type | tuple, where: str, optional=False
):
    """``table[key]`` checked to be of ``types`` (bool is not an int here)."""
    if not isinstance(table, dict):
        r.fail(f"manifest: {where} must be a table")
    if key not in table or table[key] is None:
        if optional:
            return None
        r.fail(f"manifest: '{where}.{key}' is missing")
    value = table[key]
    ok = isinstance(value, types) and not (
        isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,))
    )
    if not ok:
        r.fail(f"manifest: '{where}.{key}' has the wrong type ({type(value).__name__})")
    return value


def check_range(r: ArchiveReader, arr: NDArray, lo: int, hi: int, what: str) -> NDArray:
    if arr.size and (int(arr.min()) < lo or int(arr.max()) >= hi):
        r.fail(f"{what}: values must lie in [{lo}, {hi}), got [{int(arr.min())}, {int(arr.max())}]")
    return arr


def check_finite(r: ArchiveReader, arr: NDArray, what: str) -> NDArray:
    if not np.isfinite(arr).all():
        r.fail(f"{what}: holds NaN or inf")
    return arr


INT_KINDS, FLOAT_KINDS, BOOL_KINDS = "iu", "f", "b"
"""numpy dtype kinds accepted for integer, float and boolean members."""


class ArrayWriter:
    """Collects the ``.npy`` members of an archive being written: ``add`` returns the name."""

    def __init__(self) -> None:
        self.arrays: dict[str, NDArray] = {}

    def add(self, name: str, arr: NDArray, dtype: Any) -> str:
        self.arrays[name] = np.asarray(arr, dtype=dtype)
        return name
