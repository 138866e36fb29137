"""Benchmark folder layouts: SHREC'16 Partial Deformable Shapes and FAUST remeshed (FAUST_r).

Each layout class finds the meshes and ground-truth files of one benchmark's folder and loads
them as :class:`~spfc_core.mesh.Shape` and :class:`~spfc_core.datasets.GroundTruth` objects.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import GroundTruthError, InputError
from ..mesh import Shape, load_mesh
from .groundtruth import (
    GroundTruth,
    _data_lines,
    _read_text,
    file_vertex_count,
    load_ground_truth,
    load_vts_pair,
    read_mesh_file_faces,
    read_vts,
)

IntArray = NDArray[np.int64]


def default_data_root() -> Path | None:
    """``Path($SPFC_DATA)`` or ``None`` when the variable is unset or empty."""
    val = os.environ.get("SPFC_DATA", "").strip()
    return Path(val) if val else None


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
    N_SUBJECTS = 10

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

    def multipart_pairs(self, cross_subject: bool = False) -> list[tuple[int, int]]:
        """The ``(i, j)`` scan pairs of the FAUST_r multi-part protocols, scan ``i`` being cut.

        Within subject (default): scan ``10 s + 1`` → scan ``10 s`` of every subject ``s``.
        Cross-subject: scan ``10 s + 1`` → scan ``10 ((s + 1) mod 10)``, another body, as a
        user's reference model is. Pairs with a scan missing from the folder are left out.
        """
        k, n = self.N_PER_SUBJECT, self.N_SUBJECTS
        subjects = sorted({self.subject(i) for i in self.indices})
        pairs = [(k * s + 1, k * ((s + 1) % n) if cross_subject else k * s) for s in subjects]
        have = set(self.indices)
        return [(i, j) for i, j in pairs if i in have and j in have]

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


__all__ = ["FaustR", "PartialPair", "Shrec16Partial", "default_data_root"]
