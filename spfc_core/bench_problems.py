"""What a benchmark run is: protocols, methods, the run's spec and the list of its problems.

:func:`method_config` turns a method name into its :class:`~spfc_core.config.MatchConfig`,
:func:`list_problems` a :class:`BenchSpec` into picklable :class:`Problem` descriptions (loaded
later inside a worker, :mod:`spfc_core.bench`). The protocols, methods and the ``pairs`` CSV
columns are described in :mod:`spfc_core.bench`, which re-exports every name here.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import MatchConfig
from .errors import InputError

PROTOCOLS = ("shrec16", "shrec16-multipart", "faust-multipart", "pairs")
METHODS = ("spfc", "rpart", "no-rpart", "fspm-independent", "wks")
REFINE_METHODS = ("regzoomout", "zoomout", "icp", "none")
GT_FORMATS = ("auto", "map", "baryc_gt", "vts")


# --------------------------------------------------------------------------------------------
# Configuration of a run
# --------------------------------------------------------------------------------------------


def method_config(
    method: str, base: MatchConfig | None = None, refine: str | None = None, seed: int | None = None
) -> MatchConfig:
    """The :class:`MatchConfig` of a benchmark method.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    base : MatchConfig, optional
        Starting point (e.g. from ``--config``); not modified.
    refine : str, optional
        Overrides ``refine.method``.
    seed : int, optional
        Overrides ``solver.seed``.
    """
    if method not in METHODS:
        raise InputError(
            "--method", f"unknown method {method!r}; expected one of " + ", ".join(METHODS)
        )
    cfg = MatchConfig.from_dict((base or MatchConfig()).to_dict())
    if method == "rpart":
        cfg.solver.gamma1 = 1.0
    elif method == "no-rpart":
        cfg.solver.gamma1 = 0.0
    elif method == "fspm-independent":
        cfg.solver.joint = False
        cfg.solver.gamma1 = 0.0
    elif method == "wks":
        cfg.solver.descriptors.kind = "wks"
    if refine is not None:
        if refine not in REFINE_METHODS:
            raise InputError(
                "--refine",
                f"unknown refinement {refine!r}; expected one of " + ", ".join(REFINE_METHODS),
            )
        cfg.refine.method = refine
    if seed is not None:
        cfg.solver.seed = int(seed)
    return cfg


@dataclass
class BenchSpec:
    """What to run: a protocol on a data root, with selection and generator parameters.

    Attributes
    ----------
    protocol : str
        One of :data:`PROTOCOLS`.
    root : Path
        Dataset folder (or the CSV file for ``pairs``).
    subset : str
        SHREC'16 subset, ``"cuts"`` or ``"holes"``.
    classes : list of str or None
        SHREC'16 classes to keep.
    limit : int or None
        At most this many problems (the first ones in order).
    per_class : int or None
        At most this many SHREC'16 partials per class.
    parts : int
        Pieces per problem (multi-part protocols).
    split_seed : int
        Seed of the multi-part generator.
    holes : int
        Holes punched in every piece (multi-part protocols).
    split : str
        ``"dev"``, ``"test"`` or ``"all"`` (see :func:`spfc_core.datasets.split_of`).
    cross_subject : bool
        ``faust-multipart``: match to another subject's scan.
    """

    protocol: str
    root: Path
    subset: str = "cuts"
    classes: list[str] | None = None
    limit: int | None = None
    per_class: int | None = None
    parts: int = 3
    split_seed: int = 0
    holes: int = 0
    split: str = "all"
    cross_subject: bool = False

    def key(self) -> dict[str, Any]:
        """The parameters that change a problem's content (stored with every result).

        The split is not one of them: it only selects problems, so runs of the dev and the
        test split can share an output folder with a run of all.
        """
        out: dict[str, Any] = {"protocol": self.protocol}
        if self.protocol in ("shrec16-multipart", "faust-multipart"):
            out.update(parts=self.parts, split_seed=self.split_seed, holes=self.holes)
        if self.cross_subject:
            out["cross_subject"] = True
        return out


@dataclass
class Problem:
    """A picklable description of one benchmark problem (loaded inside the worker)."""

    name: str
    protocol: str
    root: str
    args: dict[str, Any] = field(default_factory=dict)
    split: str | None = None


# --------------------------------------------------------------------------------------------
# Listing problems
# --------------------------------------------------------------------------------------------


def resolve_root(protocol: str, root: str | Path | None, flag: str = "--root") -> Path:
    """The dataset folder of a protocol: ``root``, its known sub-folder, or ``$SPFC_DATA``'s.

    ``flag`` is the command-line option the caller reads ``root`` from, named in the errors.
    """
    from .datasets import default_data_root

    sub = {
        "shrec16": "shrec16_partial_train",
        "shrec16-multipart": "shrec16_partial_train",
        "faust-multipart": "faust_r_5k_ren2018",
    }.get(protocol)
    if root is None:
        if protocol == "pairs":
            raise InputError(flag, f"the pairs protocol needs {flag} FILE.csv")
        env = default_data_root()
        if env is None:
            raise InputError(flag, "not given and SPFC_DATA is unset")
        root = env
    p = Path(root)
    if not p.exists():
        raise InputError(p, "does not exist")
    if sub is not None and (p / sub).is_dir():
        p = p / sub
    return p


def _name_ok(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._") or "problem"


def list_problems(spec: BenchSpec) -> list[Problem]:
    """All problems of a spec, in a fixed order, with ``limit``/``per_class`` applied.

    Raises
    ------
    InputError
        Unknown protocol, missing or malformed dataset folder or CSV file.
    """
    from .datasets import (
        FaustR,
        Shrec16Partial,
        check_split,
        faust_cut,
        faust_problem_name,
        select_split,
        split_of,
    )

    root = spec.root
    split = check_split(spec.split)
    if spec.cross_subject and spec.protocol != "faust-multipart":
        raise InputError("--cross-subject", "applies to the faust-multipart protocol only")
    if split != "all" and spec.protocol == "pairs":
        raise InputError("--split", "applies to the SHREC'16 and FAUST_r protocols, not pairs")
    if split == "dev" and spec.protocol == "faust-multipart":
        raise InputError("--split", "every FAUST_r problem is in the test split; dev has none")
    probs: list[Problem] = []
    if spec.protocol in ("shrec16", "shrec16-multipart"):
        ds = Shrec16Partial(root)
        counts: dict[str, int] = {}
        for name in select_split(ds.partials(spec.subset, spec.classes), split):
            cls = ds.class_of(name)
            if spec.per_class is not None and counts.get(cls, 0) >= spec.per_class:
                continue
            counts[cls] = counts.get(cls, 0) + 1
            if spec.protocol == "shrec16":
                probs.append(
                    Problem(name, spec.protocol, str(root), {"partial": name}, split_of(name))
                )
            else:
                pname = f"{name}_m{spec.parts}_s{spec.split_seed}"
                if spec.holes:
                    pname += f"_h{spec.holes}"
                probs.append(
                    Problem(
                        pname,
                        spec.protocol,
                        str(root),
                        {
                            "partial": name,
                            "m": spec.parts,
                            "seed": spec.split_seed,
                            "holes": spec.holes,
                        },
                        split_of(name),
                    )
                )
    elif spec.protocol == "faust-multipart":
        ds_f = FaustR(root)
        pieces, drop = faust_cut(spec.parts)
        for i, j in ds_f.multipart_pairs(spec.cross_subject):
            pname = faust_problem_name(i, j, spec.parts, spec.split_seed, spec.holes)
            args = {"i": i, "j": j, "m": pieces, "seed": spec.split_seed, "holes": spec.holes}
            if drop is not None:
                args["drop_piece"] = drop
            probs.append(Problem(pname, spec.protocol, str(root), args, split_of(pname)))
    elif spec.protocol == "pairs":
        probs = read_pairs_csv(root)
    else:
        raise InputError(
            "PROTOCOL",
            f"unknown protocol {spec.protocol!r}; expected one of " + ", ".join(PROTOCOLS),
        )
    if spec.limit is not None:
        probs = probs[: max(int(spec.limit), 0)]
    return probs


def _split(cell: str | None) -> list[str]:
    return [c.strip() for c in (cell or "").split(";") if c.strip()]


def read_pairs_csv(path: str | Path) -> list[Problem]:
    """Problems of a ``pairs`` CSV file (see :mod:`spfc_core.bench` for the columns).

    Raises
    ------
    InputError
        Unreadable file, missing columns, a row whose number of ground truths differs from
        its number of parts, an unknown format, or duplicate problem names; the message names
        the file and the line.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(p, "the pairs protocol needs --root FILE.csv, got a folder")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read CSV file ({exc})") from None
    reader = csv.DictReader(text.splitlines())
    if reader.fieldnames is None:
        raise InputError(p, "CSV file is empty")
    fields = {f.strip().lower(): f for f in reader.fieldnames if f}
    alias = {"parts": ("parts", "part"), "gts": ("gts", "gt"), "full": ("full",)}
    col: dict[str, str | None] = {}
    for key, names in alias.items():
        col[key] = next((fields[n] for n in names if n in fields), None)
        if col[key] is None:
            raise InputError(
                p, f"CSV header has no {key!r} column (found: {', '.join(reader.fieldnames)})"
            )
    for opt in ("format", "name", "gts_sym", "full_gt"):
        col[opt] = fields.get(opt)
    base = p.parent
    probs, seen = [], set()
    for lineno, row in enumerate(reader, start=2):

        def get(key: str, row: dict = row) -> str:
            c = col.get(key)
            return (row.get(c) or "").strip() if c else ""

        full = get("full")
        if not full and not any((v or "").strip() for v in row.values() if isinstance(v, str)):
            continue
        parts, gts, syms = _split(get("parts")), _split(get("gts")), _split(get("gts_sym"))
        fmt = get("format").lower() or "auto"
        where = f"{p}, line {lineno}"
        if not full or not parts:
            raise InputError(where, "needs a full shape and at least one part")
        if fmt not in GT_FORMATS:
            raise InputError(
                where, f"unknown format {fmt!r}; expected one of " + ", ".join(GT_FORMATS)
            )
        if len(gts) != len(parts):
            raise InputError(
                where,
                f"{len(parts)} parts but {len(gts)} ground-truth files; "
                "give one per part, ';'-separated",
            )
        if syms and len(syms) != len(parts):
            raise InputError(where, f"{len(parts)} parts but {len(syms)} gts_sym files")
        if fmt == "vts" and not get("full_gt"):
            raise InputError(
                where, "format vts needs a full_gt column with the full shape's .vts file"
            )

        def absp(s: str) -> str:
            q = Path(s).expanduser()
            return str(q if q.is_absolute() else base / q)

        name = get("name") or (_stem(full) + "__" + "+".join(_stem(x) for x in parts))
        name = _name_ok(name)
        if len(name) > 120:
            name = f"{name[:100]}_{lineno}"
        if name in seen:
            name = f"{name}_{lineno}"
        if name in seen:
            raise InputError(where, f"duplicate problem name {name!r}")
        seen.add(name)
        probs.append(
            Problem(
                name,
                "pairs",
                str(p),
                {
                    "full": absp(full),
                    "parts": [absp(x) for x in parts],
                    "gts": [absp(x) for x in gts],
                    "gts_sym": [absp(x) for x in syms],
                    "format": fmt,
                    "full_gt": absp(get("full_gt")) if get("full_gt") else None,
                },
            )
        )
    if not probs:
        raise InputError(p, "CSV file has no problem rows")
    return probs


def _stem(path: str) -> str:
    name = Path(path).name
    for suf in (".gz", ".off", ".ply", ".obj", ".stl"):
        if name.lower().endswith(suf):
            name = name[: -len(suf)]
    return name
