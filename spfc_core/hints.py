"""Region hints: where the user says a part is, and where no part is.

A hint is brushed on the full shape: "part i is here" marks full-shape vertices inside part
``i``'s region, "no part here" marks vertices that no part covers (the null segment). Hints
are given in the full shape's file vertex order (:class:`Hint`; the CSV
``part,full_vertex,kind`` of :func:`read_hints_csv`), checked against the problem
(:func:`check_hints`) and converted to masks in the shape's own vertex indices
(:class:`HintSet`: what the solver, session files and the app use).

The solver uses them (:mod:`spfc_core.solver`):

* initial region: a hinted part's proposal is made again with its descriptor matches
  restricted to the hint's *reach* (the full vertices within the part's geodesic extent of
  every hint vertex: any part vertex is at most the part's diameter away from a hinted one);
  a geodesically consistent placement where the problem uses placements, descriptor votes
  otherwise. Its hinted vertices belong to its region, the "no part" vertices to none;
* every re-localisation keeps both (scores outside the reach dropped, the hint imposed);
* soft constraint in the z-step (:class:`HintPenalty`): a penalty pulls ``η_i`` up on part
  ``i``'s hint and every part's ``η`` down on "no part" vertices, mass-weighted and divided by
  area(full), so its weight ``SolverConfig.hint_weight`` works in any units;
* the refinement's target regions leave the "no part" vertices out.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .csvtable import as_index, read_csv_table
from .errors import InputError
from .mesh import Shape

log = logging.getLogger(__name__)

#: The CSV header of a hints file.
CSV_COLUMNS = ("part", "full_vertex", "kind")
#: Values of the ``kind`` column: "part i is here", "no part here".
KINDS = ("here", "none")
#: A part's hint may cover at most this times the part's area (a part is here only where it
#: fits; the slack absorbs the brush's ragged edge).
AREA_LIMIT = 1.1
#: Slack of the reach: a hinted part lies within (1 + slack) · its diameter of its hint.
REACH_SLACK = 0.15
#: Hint vertices (farthest-point samples) whose geodesic balls bound the reach.
REACH_SAMPLES = 8
#: A hinted part's proposal is made again when its current scores put less than this share
#: of their mass within the reach, or its current region covers less than half its hint.
REPROPOSE_INSIDE = 0.9


class HintError(InputError):
    """A hint cannot be used: an unknown part, a vertex out of range, a vertex marked for two
    parts or both "here" and "no part", an empty hint, or a malformed hints file."""


@dataclass(frozen=True)
class Hint:
    """One hinted full-shape vertex, in file vertex order (0-based).

    Attributes
    ----------
    part : int or None
        The part that is here (0-based); None = "no part here".
    full_vertex : int
        Vertex of the full shape's file.
    line : int or None
        The hints file's line (for messages); not part of the hint's value.
    """

    part: int | None
    full_vertex: int
    line: int | None = field(default=None, compare=False)

    @property
    def kind(self) -> str:
        """``"here"`` or ``"none"``."""
        return "none" if self.part is None else "here"


def _index(value: Any, what: str, source: str, where: str) -> int:
    return as_index(value, what, source, where, HintError)


def _kind(value: Any, source: str, where: str) -> str:
    kind = str(value).strip().lower()
    if kind not in KINDS:
        raise HintError(
            source,
            f"{where}: kind must be 'here' (the part is here) or 'none' (no part here), "
            f"got {str(value).strip()!r}",
        )
    return kind


def _part_by_name(name: str, part_names: Sequence[str], source: str, where: str) -> int:
    from .pins import PinError, _part_index

    try:
        return _part_index(name, part_names, source, where)
    except PinError as exc:
        raise HintError(source, exc.problem) from None


def read_hints_csv(path: str | Path, part_names: Sequence[str]) -> list[Hint]:
    """Read a hints file: a CSV with the header ``part,full_vertex,kind``.

    Every row marks one full-shape vertex (0-based, file order): ``kind = here`` says the
    part named in ``part`` (its file name without extension, or its 0-based index) covers
    it, ``kind = none`` says no part covers it (``part`` left empty). Blank lines and lines
    starting with ``#`` are skipped. Only the format is checked here; :func:`check_hints`
    checks the hints against the meshes (its messages name the file's lines).

    Raises
    ------
    HintError
        Naming the file, the line and the problem.
    """
    source = str(path)
    table = read_csv_table(path, CSV_COLUMNS, HintError, "hints")
    if not table:
        raise HintError(source, "the file has a header but no hints: add one row per vertex")
    hints = []
    for n, row in table:
        where = f"line {n}"
        kind = _kind(row[2], source, where)
        vertex = _index(row[1], "full_vertex", source, where)
        name = row[0].strip()
        if kind == "none":
            if name:
                raise HintError(
                    source,
                    f"{where}: a 'none' row (no part here) names no part; leave the part "
                    f"column empty, got {name!r}",
                )
            hints.append(Hint(None, vertex, line=n))
            continue
        if not name:
            raise HintError(source, f"{where}: a 'here' row needs the part's name or index")
        hints.append(Hint(_part_by_name(name, part_names, source, where), vertex, line=n))
    return hints


def write_hints_csv(path: str | Path, hints: Iterable[Hint], part_names: Sequence[str]) -> None:
    """Write hints as a CSV :func:`read_hints_csv` reads (atomically)."""
    from .fileio import atomic_write_text

    lines = [",".join(CSV_COLUMNS)]
    for h in hints:
        part = "" if h.part is None else part_names[h.part]
        lines.append(f"{part},{h.full_vertex},{h.kind}")
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def _coerce(raw: Any, source: str, where: str) -> Hint:
    if isinstance(raw, Hint):
        return raw
    if isinstance(raw, dict):
        try:
            values = [raw.get("part"), raw["full_vertex"], raw.get("kind", "here")]
        except KeyError:
            raise HintError(source, f"{where}: missing key 'full_vertex'") from None
    else:
        try:
            values = list(raw)
        except TypeError:
            raise HintError(
                source, f"{where}: expected a Hint or (part, full_vertex, kind)"
            ) from None
        if len(values) != 3:
            raise HintError(source, f"{where}: expected (part, full_vertex, kind)")
    part, vertex, kind = values
    kind = _kind(kind, source, where)
    vertex = _index(vertex, "full_vertex", source, where)
    if kind == "none":
        return Hint(None, vertex)
    if part is None:
        raise HintError(source, f"{where}: a 'here' hint needs a part")
    return Hint(_index(part, "part", source, where), vertex)


def check_hints(
    hints: Iterable[Any] | None,
    full: Shape,
    parts: Sequence[Shape],
    source: str = "hints",
    pins: Sequence[Any] | None = None,
) -> list[Hint]:
    """Validate hints against a problem (file vertex order).

    Parameters
    ----------
    hints : iterable of Hint, dict or (part, full_vertex, kind), or None
        ``kind`` is ``"here"`` or ``"none"`` (``part`` is then ignored).
    full : Shape
    parts : sequence of Shape
    source : str
        What the messages name (the hints file, or ``"hints"``).
    pins : sequence of Pin, optional
        Checked pins of the same match: a pinned full vertex must not be hinted for
        another part or as "no part".

    Returns
    -------
    list of Hint
        The hints, exact repeats (and welded copies of a vertex) dropped.

    Raises
    ------
    HintError
        An unknown part, a vertex out of range or removed by the mesh loader, a vertex
        "here" for two parts or both "here" and "no part", a vertex pinned by another part,
        or a part's hint larger than the part.
    """
    if hints is None:
        return []
    names = [p.name for p in parts]
    n_file = len(full.file_to_vertex)
    out: list[Hint] = []
    owner: dict[int, tuple[int | None, str]] = {}  # shape vertex -> (part or None, where)
    for n, raw in enumerate(hints, start=1):
        where = f"hint {n}"
        hint = _coerce(raw, source, where)
        if hint.line is not None:
            where = f"line {hint.line}"
        if hint.part is not None and not 0 <= hint.part < len(parts):
            raise HintError(
                source,
                f"{where}: unknown part {hint.part}; there are {len(parts)} parts "
                f"(0 to {len(parts) - 1}: {', '.join(names)})",
            )
        what = "no part here" if hint.part is None else f"part {names[hint.part]!r} is here"
        label = f"{where} (full vertex {hint.full_vertex}, {what})"
        if not 0 <= hint.full_vertex < n_file:
            raise HintError(
                source,
                f"{label}: full vertex {hint.full_vertex} is out of range; {full.name!r} has "
                f"{n_file} vertices in its file (0 to {n_file - 1})",
            )
        vertex = int(full.file_to_vertex[hint.full_vertex])
        if vertex < 0:
            raise HintError(
                source,
                f"{label}: full vertex {hint.full_vertex} of {full.name!r} was removed when "
                "the mesh was loaded (unreferenced or invalid); brush another vertex",
            )
        if vertex in owner:
            other, first = owner[vertex]
            if other == hint.part:
                continue  # the same hint again (or welded copies of one vertex)
            marks = sorted(
                ("no part here" if p is None else f"'here' for part {names[p]!r}")
                for p in (other, hint.part)
            )
            raise HintError(
                source,
                f"{label}: full vertex {hint.full_vertex} is marked {marks[0]} ({first}) and "
                f"{marks[1]}; a vertex belongs to one part at most: clear it from one of them",
            )
        owner[vertex] = (hint.part, where)
        out.append(hint)
    _check_pins_agree(out, owner, full, names, pins or [], source)
    _check_areas(out, full, parts, source)
    return out


def _check_pins_agree(
    hints: list[Hint],
    owner: dict[int, tuple[int | None, str]],
    full: Shape,
    names: list[str],
    pins: Sequence[Any],
    source: str,
) -> None:
    for pin in pins:
        vertex = int(full.file_to_vertex[pin.full_vertex])
        if vertex in owner and owner[vertex][0] != pin.part:
            other, where = owner[vertex]
            what = "no part here" if other is None else f"'here' for part {names[other]!r}"
            raise HintError(
                source,
                f"{where}: full vertex {pin.full_vertex} is marked {what} but a pin puts part "
                f"{names[pin.part]!r} there; clear the hint or move the pin",
            )


def _check_areas(hints: list[Hint], full: Shape, parts: Sequence[Shape], source: str) -> None:
    mass = np.asarray(full.mass)
    for i, part in enumerate(parts):
        files = np.array([h.full_vertex for h in hints if h.part == i], dtype=np.int64)
        if len(files) == 0:
            continue
        area = float(mass[np.unique(full.file_to_vertex[files])].sum())
        if area > AREA_LIMIT * part.area:
            raise HintError(
                source,
                f"the hint of part {part.name!r} covers {area / part.area:.2f} times the part's "
                f"area ({len(files)} vertices): a part is here only where it fits; brush a "
                "smaller region",
            )


def hints_report(hints: Sequence[Hint], parts: Sequence[Shape]) -> dict[str, Any]:
    """What ``report.json`` records under ``"hints"``: ``{"here": [{part, full_vertices}],
    "none": [full vertices]}``, parts by name, file-order vertex indices."""
    here = []
    for i, p in enumerate(parts):
        vs = sorted({h.full_vertex for h in hints if h.part == i})
        if vs:
            here.append({"part": p.name, "full_vertices": vs})
    return {"here": here, "none": sorted({h.full_vertex for h in hints if h.part is None})}


@dataclass
class HintSet:
    """Hints as masks in the full shape's own vertex indices (what the solver uses).

    Attributes
    ----------
    here : (m, n) bool ndarray
        Row ``i``: the vertices where part ``i`` is (rows disjoint).
    none : (n,) bool ndarray
        The vertices where no part is (disjoint from every row of ``here``).
    """

    here: NDArray[np.bool_]
    none: NDArray[np.bool_]
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_hints(cls, hints: Sequence[Hint], full: Shape, n_parts: int) -> HintSet:
        """Checked hints (file order) as masks."""
        here = np.zeros((n_parts, full.n_vertices), dtype=bool)
        none = np.zeros(full.n_vertices, dtype=bool)
        for h in hints:
            v = int(full.file_to_vertex[h.full_vertex])
            if h.part is None:
                none[v] = True
            else:
                here[h.part, v] = True
        return cls(here, none)

    @classmethod
    def empty(cls, n_parts: int, n_vertices: int) -> HintSet:
        return cls(np.zeros((n_parts, n_vertices), bool), np.zeros(n_vertices, bool))

    def to_hints(self, full: Shape) -> list[Hint]:
        """The masks as hints in file vertex order (one file vertex per shape vertex)."""
        out = []
        for i, row in enumerate(self.here):
            out += [Hint(i, int(f)) for f in full.to_file_index(np.flatnonzero(row))]
        out += [Hint(None, int(f)) for f in full.to_file_index(np.flatnonzero(self.none))]
        return out

    @property
    def count(self) -> int:
        return int(self.here.sum() + self.none.sum())

    def __bool__(self) -> bool:
        return self.count > 0

    def has(self, i: int) -> bool:
        """True when part ``i`` has a "here" hint."""
        return bool(self.here[i].any())

    def mapped(self, full_map: NDArray, n_vertices: int) -> HintSet:
        """The hints on another full mesh: ``full_map[v]`` is the new vertex of vertex ``v``.
        A new vertex claimed by two kinds keeps the first part's hint ("no part" last)."""
        full_map = np.asarray(full_map, dtype=np.int64)
        here = np.zeros((len(self.here), n_vertices), dtype=bool)
        taken = np.zeros(n_vertices, dtype=bool)
        for i, row in enumerate(self.here):
            new = np.unique(full_map[row])
            new = new[~taken[new]]
            here[i, new] = True
            taken[new] = True
        none = np.zeros(n_vertices, dtype=bool)
        new = np.unique(full_map[self.none])
        none[new[~taken[new]]] = True
        return HintSet(here, none)

    # ---- what the solver draws from the hints (on the solver's normalised shapes) ----------

    def reach_masks(self, full: Shape, parts: Sequence[Shape]) -> list[NDArray | None]:
        """Where every hinted part can lie: within ``(1 + REACH_SLACK)`` times the part's
        graph diameter of every hint sample (None for unhinted parts, for parts of several
        pieces, and where the hint does not fit in its own reach)."""
        key = (id(full), tuple(id(p) for p in parts))
        if self._cache.get("reach_key") == key:
            return self._cache["reach"]
        from .localization import farthest_point_sampling
        from .pins import _mean_edge
        from .placement import edge_graph, graph_geodesics

        graph = edge_graph(full)
        margin = 3.0 * _mean_edge(full)
        out: list[NDArray | None] = []
        for i, part in enumerate(parts):
            verts = np.flatnonzero(self.here[i])
            if len(verts) == 0 or part.n_components > 1:
                out.append(None)
                continue
            bound = _graph_diameter(part) * (1.0 + REACH_SLACK) + margin
            samples = verts[farthest_point_sampling(full.vertices[verts], REACH_SAMPLES)]
            dist = graph_geodesics(graph, samples, limit=bound)
            mask = np.all(dist <= bound, axis=0)
            if not mask[verts].all():
                log.warning(
                    "the hint of part %r spans more than the part's own extent; its region "
                    "is not bounded by the hint",
                    part.name,
                )
                out.append(None)
                continue
            mask &= ~self.none
            out.append(mask)
        self._cache.update(reach_key=key, reach=out)
        return out

    def restrict_scores(self, scores: NDArray, reach: Sequence[NDArray | None]) -> NDArray:
        """Region scores (m, n) with every hinted part's scores outside its reach and all
        scores on "no part" vertices set to 0, and each hint's vertices ranked first."""
        scores = np.array(scores, dtype=np.float64)
        top = float(scores.max(initial=0.0)) + 1.0
        for i, mask in enumerate(reach):
            if mask is not None:
                scores[i] = np.where(mask, scores[i], 0.0)
            scores[i, self.here[i]] = top
        scores[:, self.none] = 0.0
        return scores

    def impose(self, masks: NDArray) -> NDArray:
        """Part regions (m, n) with every hint's vertices given to its part and the "no part"
        vertices to none (a copy)."""
        masks = np.array(masks, dtype=bool)
        hinted = self.here.any(axis=0)
        masks[:, hinted | self.none] = False
        masks |= self.here
        return masks

    def target(self, i: int, mask: NDArray | None, full: Shape, parts: Sequence[Shape]) -> NDArray:
        """Part ``i``'s map target region: ``mask`` (None = everywhere) within its hint's
        reach, without the "no part" vertices, with its hint."""
        n = len(self.none)
        out = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).copy()
        reach = self.reach_masks(full, parts)[i]
        if reach is not None:
            out &= reach
        return (out & ~self.none) | self.here[i]

    def proposal_scores(
        self,
        full: Shape,
        parts: Sequence[Shape],
        scores: NDArray,
        G: NDArray,
        F: Sequence[NDArray],
        evals_full: NDArray,
        evecs_full: NDArray,
        cfg: Any,
        placements: list | None = None,
        skip: Sequence[bool] | None = None,
        check: Any = None,
    ) -> NDArray:
        """Initial region scores (m, n) with the hints: a hinted part whose current scores
        lie outside its hint's reach (or whose region misses its hint) is proposed again with
        its descriptor matches restricted to the reach, by a geodesically consistent
        placement where ``placements`` is given (the placement list is updated: the new
        placement, or None) and by descriptor votes otherwise.

        Parameters
        ----------
        scores : (m, n) ndarray
            The proposal densities without hints.
        G : (n, d) ndarray
        F : sequence of (n_i, d) ndarray
        cfg : SolverConfig
        placements : list of Placement or None, optional
            ``SolverState.proposal_placements`` (None or empty: votes).
        skip : sequence of bool, optional
            Parts to leave as they are (a part whose pins already fix its region).
        """
        from .proposals import regions_from_scores, vote_density

        scores = np.array(scores, dtype=np.float64)
        reach = self.reach_masks(full, parts)
        areas = np.array([p.area for p in parts])
        mass = np.asarray(full.mass)
        masks = regions_from_scores(scores, areas, mass, joint=cfg.joint)
        far = 1e3 * (float(np.abs(G).max(initial=0.0)) + 1.0)
        for i, part in enumerate(parts):
            if reach[i] is None or (skip is not None and skip[i]):
                continue
            total = float(mass @ np.maximum(scores[i], 0.0))
            inside = float(mass @ np.where(reach[i], np.maximum(scores[i], 0.0), 0.0))
            covered = float(mass[self.here[i] & masks[i]].sum())
            hinted = float(mass[self.here[i]].sum())
            if total > 0 and inside >= REPROPOSE_INSIDE * total and covered >= 0.5 * hinted:
                continue
            if check is not None:
                check()
            g = np.where(reach[i][:, None], G, far)  # no descriptor match outside the reach
            density = None
            if placements:
                density = self._placement_density(full, part, g, F[i], evals_full, evecs_full, cfg)
                placements[i] = density[0] if density is not None else None
                density = None if density is None else density[1]
            if density is None:
                density = vote_density(
                    full, part, g, F[i], evals_full, evecs_full, cfg.proposal_knn,
                    cfg.proposal_heat_t,
                )  # fmt: skip
            log.debug("part %d proposed again within its hint's reach", i + 1)
            scores[i] = np.where(reach[i], density, 0.0)
        return scores

    @staticmethod
    def _placement_density(full, part, g, f, evals_full, evecs_full, cfg):
        from .placement import edge_graph, place_part
        from .proposals import map_density

        hyps = place_part(
            full,
            part,
            g,
            f,
            edge_graph(full),
            n_anchors=cfg.proposal_geodesic_anchors,
            n_candidates=cfg.proposal_geodesic_candidates,
            knn=cfg.proposal_knn,
            margin=cfg.descriptors.shot_radius * float(np.sqrt(full.area)),
            rel_tol=cfg.proposal_geodesic_tolerance,
        )
        if not hyps or hyps[0].score < cfg.proposal_geodesic_min_score:
            return None
        pl = hyps[0]
        return pl, map_density(full, part, pl.p2p, evals_full, evecs_full, cfg.proposal_heat_t)


def hinted_proposal_Z(
    state: Any,
    G: NDArray,
    F: Sequence[NDArray],
    cfg: Any,
    check: Any = None,
) -> NDArray:
    """Initial Z with the region hints (:meth:`spfc_core.hints.HintSet.proposal_scores`):
    a hinted part is proposed again within its hint's reach where its proposal lies
    elsewhere, its hint belongs to its region and the "no part" vertices to none. A part
    with enough pins for a landmark proposal keeps it."""
    from .pins import LANDMARK_PROPOSAL_PINS
    from .relocalise import masks_to_Z, pinned_masks

    pins, m = state.pins, len(state.parts)
    skip = [pins is not None and len(pins.rows[i]) >= LANDMARK_PROPOSAL_PINS for i in range(m)]
    state.proposal_scores = state.hints.proposal_scores(
        state.full,
        state.parts,
        state.proposal_scores,
        G,
        F,
        state.evals_full,
        state.evecs_full,
        cfg,
        placements=state.proposal_placements or None,
        skip=skip,
        check=check,
    )
    reach = pins.reach_masks(state.full, state.parts) if pins else [None] * m
    areas = np.array([p.area for p in state.parts])
    masks = pinned_masks(state, state.proposal_scores, reach, areas, cfg.joint)
    return masks_to_Z(masks, cfg.init_z)


def simulate_hints(
    full: Shape,
    parts: Sequence[Shape],
    gt_maps: Sequence[NDArray],
    strokes: int,
    radius: float = 0.05,
) -> list[Hint]:
    """Simulated "part i is here" hints from the ground truth, brushed as a user would:
    ``strokes`` dabs per part at far-apart places of the part (farthest-point samples of its
    vertices with a ground truth, the first nearest their centroid), each marking the
    ground-truth region's full vertices within ``radius · sqrt(area(full))`` (Euclidean) of
    the dab.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
    gt_maps : sequence of (n_i,) int64 ndarray
        Ground-truth full vertex of every part vertex (shape indices, −1 = none).
    strokes : int
        Dabs per part.
    radius : float
        Brush radius relative to sqrt(area(full)).

    Returns
    -------
    list of Hint
        In file vertex order; a vertex another part already marked is skipped.
    """
    from .localization import farthest_point_sampling

    hints: list[Hint] = []
    taken = np.zeros(full.n_vertices, dtype=bool)
    r = float(radius) * float(np.sqrt(full.area))
    for i, (part, gt) in enumerate(zip(parts, gt_maps, strict=True)):
        gt = np.asarray(gt, dtype=np.int64)
        pool = np.flatnonzero(gt >= 0)
        if strokes <= 0 or len(pool) == 0:
            continue
        region = np.zeros(full.n_vertices, dtype=bool)
        region[gt[pool]] = True
        pts = part.vertices[pool]
        start = int(np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))
        centres = gt[pool[farthest_point_sampling(pts, min(strokes, len(pool)), seed=start)]]
        brushed = np.zeros(full.n_vertices, dtype=bool)
        for c in centres:
            brushed |= np.linalg.norm(full.vertices - full.vertices[c], axis=1) <= r
            brushed[c] = True
        brushed &= region & ~taken
        taken |= brushed
        hints += [Hint(i, int(f)) for f in full.to_file_index(np.flatnonzero(brushed))]
    return hints


def _graph_diameter(shape: Shape) -> float:
    """Graph-geodesic diameter of a connected shape (double sweep: a lower bound, within a
    few per cent on surfaces)."""
    from .placement import edge_graph, graph_geodesics

    graph = edge_graph(shape)
    d0 = graph_geodesics(graph, np.array([0]))[0]
    far = int(np.argmax(np.where(np.isfinite(d0), d0, -1.0)))
    d1 = graph_geodesics(graph, np.array([far]))[0]
    return float(np.max(d1[np.isfinite(d1)]))


class HintPenalty:
    """The hints' soft constraint of the z-step, added to the segmentation terms.

    ``H(Z) = Σ_i Σ_{v ∈ here_i} (s_v / A) (1 − η_i(v))² + Σ_{v ∈ none} (s_v / A) ((1 − η_0(v))²
    + Σ_{i ≥ 1} η_i(v)²)`` with the full shape's vertex areas ``s`` and area ``A``: a
    dimensionless share of the area, the same in any units. It wraps a
    :class:`~spfc_core.segmentation.SegmentationTerms` (same ``energy_and_grad``), adding
    ``weight · H`` and the term ``"hints"``.

    Parameters
    ----------
    hints : HintSet
    full : Shape
        The solver's full shape.
    weight : float
    inner : SegmentationTerms
    """

    def __init__(self, hints: HintSet, full: Shape, weight: float, inner: Any) -> None:
        w = np.asarray(full.mass, dtype=np.float64) / float(full.area)
        self.w_here = hints.here * w[None, :]
        self.w_none = hints.none * w
        self.weight = float(weight)
        self.inner = inner

    def energy_and_grad(self, Z: NDArray) -> tuple[float, NDArray, dict[str, float]]:
        """Energy, gradient (m + 1, n) and terms of the wrapped terms plus the hints'."""
        energy, grad, terms = self.inner.energy_and_grad(Z)
        th = np.tanh(np.asarray(Z, dtype=np.float64))
        eta = 0.5 * (th + 1.0)
        deta = 0.5 * (1.0 - th * th)
        miss = 1.0 - eta[1:]
        e_here = float(np.sum(self.w_here * miss * miss))
        e_none = float(np.dot(self.w_none, (1.0 - eta[0]) ** 2 + np.sum(eta[1:] ** 2, axis=0)))
        g = np.zeros_like(eta)
        g[1:] = 2.0 * (self.w_none[None, :] * eta[1:] - self.w_here * miss) * deta[1:]
        g[0] = -2.0 * self.w_none * (1.0 - eta[0]) * deta[0]
        grad = np.asarray(grad, dtype=np.float64) + self.weight * g
        terms = dict(terms)
        terms["hints"] = e_here + e_none
        return energy + self.weight * terms["hints"], grad, terms


__all__ = [
    "AREA_LIMIT",
    "CSV_COLUMNS",
    "Hint",
    "HintError",
    "HintPenalty",
    "HintSet",
    "KINDS",
    "check_hints",
    "hinted_proposal_Z",
    "hints_report",
    "read_hints_csv",
    "simulate_hints",
    "write_hints_csv",
]
