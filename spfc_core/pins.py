"""Pins: corresponding point pairs (part vertex ↔ full vertex) given by the user.

A pin says "this vertex of part ``i`` lies at that vertex of the full shape". Pins are given
in the files' vertex order (0-based), read from a CSV with the header
``part,part_vertex,full_vertex`` (:func:`read_pins_csv`), checked against the problem
(:func:`check_pins`) and converted to the shapes' own vertex indices (:class:`PinSet`; a
welded triangle soup has fewer vertices than its file).

The solver and the refinement use them (:mod:`spfc_core.solver`, :mod:`spfc_core.refine`):

* landmark descriptors: ``exp(−d(x, pin) / h)`` of the geodesic distance from every pin of a
  part, extra columns of its ``F_i`` and, from the pin's full vertex, of its ``G_i``;
* localisation: a pinned part's initial region comes from the image of its landmark map
  (nearest neighbour in the pins' geodesic coordinates, as
  :func:`spfc_core.placement.landmark_map`; with fewer than ``LANDMARK_PROPOSAL_PINS`` pins
  from its descriptor-vote proposal), and its region never leaves the pins' reach:
  a part vertex at geodesic distance ``d`` from a pin on the part is at most ``d`` away from
  the pin's full vertex on the full shape (the part is a piece of it);
* fixed points: every map (relocalisation, ZoomOut steps, the final maps) sends a pinned
  vertex to its pin, and ZoomOut's functional-map fit weighs the pins.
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

#: The CSV header of a pins file.
CSV_COLUMNS = ("part", "part_vertex", "full_vertex")

#: Bandwidth ``h`` of the landmark map's coordinates ``exp(−d / h)``, relative to
#: sqrt(area(full)).
LANDMARK_BANDWIDTH = 0.15
#: Bandwidths of the landmark descriptors (one column per pin and bandwidth).
LANDMARK_BANDWIDTHS = (0.05, 0.15, 0.4)
#: Energy of the landmark descriptor block relative to that of the other descriptors.
LANDMARK_WEIGHT = 1.0
#: Slack of the reach constraint: a pinned part's region stays within (1 + slack) · d_part.
REACH_SLACK = 0.15
#: Weight of a pinned vertex in ZoomOut's least-squares fit of C, in mean vertex masses.
FIT_WEIGHT = 50.0
#: From this many pins on a part the refinement skips the orientation step (the pins fix
#: the orientation); below, the step's choice is kept only if it keeps the pins.
ORIENTATION_SKIP_PINS = 2
#: From this many pins on a part its initial region comes from its landmark map; with fewer,
#: from its descriptor-vote proposal within the pins' reach.
LANDMARK_PROPOSAL_PINS = 3


class PinError(InputError):
    """A pin cannot be used: out of range, an unknown part, a part vertex pinned twice, a
    full vertex pinned by two parts, or a malformed pins file."""


@dataclass(frozen=True)
class Pin:
    """One pin, in file vertex order (0-based).

    Attributes
    ----------
    part : int
        Index of the part (0-based, in the order the parts are given).
    part_vertex : int
        Vertex of the part's file.
    full_vertex : int
        Vertex of the full shape's file.
    """

    part: int
    part_vertex: int
    full_vertex: int

    def __iter__(self):
        """``part, part_vertex, full_vertex = pin``."""
        return iter((self.part, self.part_vertex, self.full_vertex))

    def as_dict(self, part_names: Sequence[str] | None = None) -> dict[str, Any]:
        """``{"part", "part_vertex", "full_vertex"}``; ``part`` is the name when given."""
        part: Any = part_names[self.part] if part_names is not None else self.part
        return {"part": part, "part_vertex": self.part_vertex, "full_vertex": self.full_vertex}


def _as_index(value: Any, what: str, source: str, where: str) -> int:
    return as_index(value, what, source, where, PinError)


def _part_index(name: str, part_names: Sequence[str], source: str, where: str) -> int:
    hits = [i for i, p in enumerate(part_names) if p == name]
    if len(hits) == 1:
        return hits[0]
    shown = ", ".join(repr(p) for p in part_names)
    if len(hits) > 1:
        raise PinError(
            source,
            f"{where}: part {name!r} is ambiguous ({len(hits)} parts have that name); give the "
            f"0-based part index instead (parts: {shown})",
        )
    try:
        index = int(name)
    except ValueError:
        index = -1
    if 0 <= index < len(part_names) and name not in part_names:
        return index
    raise PinError(source, f"{where}: unknown part {name!r}; the parts are {shown}")


def read_pins_csv(path: str | Path, part_names: Sequence[str]) -> list[Pin]:
    """Read a pins file: a CSV with the header ``part,part_vertex,full_vertex``.

    ``part`` is the part's name as the CLI shows it (its file name without extension) or its
    0-based index; the vertices are 0-based indices in file order. Blank lines and lines
    starting with ``#`` are skipped. Only the format is checked here; :func:`check_pins`
    checks the pins against the meshes.

    Parameters
    ----------
    path : str or Path
    part_names : sequence of str
        The parts' names, in order.

    Returns
    -------
    list of Pin

    Raises
    ------
    PinError
        Naming the file, the row and the problem.
    """
    source = str(path)
    pins = []
    for n, row in read_csv_table(path, CSV_COLUMNS, PinError, "pins"):
        where = f"line {n}"
        part = _part_index(row[0].strip(), part_names, source, where)
        pins.append(
            Pin(
                part,
                _as_index(row[1], "part_vertex", source, where),
                _as_index(row[2], "full_vertex", source, where),
            )
        )
    return pins


def write_pins_csv(path: str | Path, pins: Iterable[Pin], part_names: Sequence[str]) -> None:
    """Write pins as a CSV :func:`read_pins_csv` reads (atomically)."""
    from .fileio import atomic_write_text

    lines = [",".join(CSV_COLUMNS)]
    for p in pins:
        lines.append(f"{part_names[p.part]},{p.part_vertex},{p.full_vertex}")
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def _coerce(pin: Any, source: str, where: str) -> Pin:
    if isinstance(pin, Pin):
        return pin
    if isinstance(pin, dict):
        try:
            values = [pin[c] for c in CSV_COLUMNS]
        except KeyError as exc:
            raise PinError(source, f"{where}: missing key {exc.args[0]!r}") from None
    else:
        try:
            values = list(pin)
        except TypeError:
            raise PinError(
                source, f"{where}: expected a Pin or (part, part_vertex, full_vertex)"
            ) from None
        if len(values) != 3:
            raise PinError(source, f"{where}: expected (part, part_vertex, full_vertex)")
    return Pin(*(_as_index(v, c, source, where) for v, c in zip(values, CSV_COLUMNS, strict=True)))


def check_pins(
    pins: Iterable[Any] | None, full: Shape, parts: Sequence[Shape], source: str = "pins"
) -> list[Pin]:
    """Validate pins against a problem (file vertex order).

    Parameters
    ----------
    pins : iterable of Pin, dict or (part, part_vertex, full_vertex), or None
    full : Shape
    parts : sequence of Shape
    source : str
        What the messages name (the pins file, or ``"pins"``).

    Returns
    -------
    list of Pin
        The pins (exact repeats dropped).

    Raises
    ------
    PinError
        Out of range, an unknown part, the same part vertex pinned twice (to different full
        vertices), a full vertex pinned by two parts, or a vertex the mesh loader removed.
    """
    if pins is None:
        return []
    out: list[Pin] = []
    seen_part: dict[tuple[int, int], tuple[int, int]] = {}
    seen_full: dict[int, tuple[int, int]] = {}
    names = [p.name for p in parts]
    for n, raw in enumerate(pins, start=1):
        where = f"pin {n}"
        pin = _coerce(raw, source, where)
        if not 0 <= pin.part < len(parts):
            raise PinError(
                source,
                f"{where}: unknown part {pin.part}; there are {len(parts)} parts "
                f"(0 to {len(parts) - 1}: {', '.join(names)})",
            )
        part = parts[pin.part]
        label = (
            f"{where} (part {part.name!r}, part vertex {pin.part_vertex}, "
            f"full vertex {pin.full_vertex})"
        )
        checks = ((part, pin.part_vertex, "part"), (full, pin.full_vertex, "full"))
        for shape, vertex, what in checks:
            n_file = len(shape.file_to_vertex)
            if not 0 <= vertex < n_file:
                raise PinError(
                    source,
                    f"{label}: {what} vertex {vertex} is out of range; {shape.name!r} has "
                    f"{n_file} vertices in its file (0 to {n_file - 1})",
                )
            if shape.file_to_vertex[vertex] < 0:
                raise PinError(
                    source,
                    f"{label}: {what} vertex {vertex} of {shape.name!r} was removed when the "
                    "mesh was loaded (unreferenced or invalid); pin another vertex",
                )
        key = (pin.part, int(parts[pin.part].file_to_vertex[pin.part_vertex]))
        target = int(full.file_to_vertex[pin.full_vertex])
        if key in seen_part:
            first, first_target = seen_part[key]
            if first_target == target:
                continue  # the same pin again (or welded copies of it)
            raise PinError(
                source,
                f"{label}: part vertex {pin.part_vertex} of {part.name!r} is already pinned by "
                f"pin {first}; a vertex can have only one pin: remove one of them",
            )
        if target in seen_full and seen_full[target][1] != pin.part:
            first, other = seen_full[target]
            raise PinError(
                source,
                f"{label}: full vertex {pin.full_vertex} is already pinned by pin {first} of "
                f"part {names[other]!r}; parts do not overlap, so one full vertex cannot "
                "belong to two parts",
            )
        seen_part[key] = (n, target)
        seen_full.setdefault(target, (n, pin.part))
        out.append(pin)
    return out


@dataclass
class PinSet:
    """Pins per part in the shapes' own vertex indices (what the solver uses).

    Attributes
    ----------
    rows : list of (s_i,) int64 ndarray
        Pinned vertices of every part.
    targets : list of (s_i,) int64 ndarray
        Their full-shape vertices.
    """

    rows: list[NDArray[np.int64]]
    targets: list[NDArray[np.int64]]
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_pins(cls, pins: Sequence[Pin], full: Shape, parts: Sequence[Shape]) -> PinSet:
        """Convert checked pins (file order) to shape indices."""
        rows: list[list[int]] = [[] for _ in parts]
        targets: list[list[int]] = [[] for _ in parts]
        for p in pins:
            rows[p.part].append(int(parts[p.part].file_to_vertex[p.part_vertex]))
            targets[p.part].append(int(full.file_to_vertex[p.full_vertex]))
        return cls(
            [np.array(r, dtype=np.int64) for r in rows],
            [np.array(t, dtype=np.int64) for t in targets],
        )

    @property
    def count(self) -> int:
        return int(sum(len(r) for r in self.rows))

    def __bool__(self) -> bool:
        return self.count > 0

    def of(self, i: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(rows, targets)`` of part ``i``."""
        return self.rows[i], self.targets[i]

    def mapped(self, part_maps: Sequence[NDArray], full_map: NDArray) -> PinSet:
        """The pins on other meshes: ``part_maps[i][v]`` is the new vertex of part ``i``'s
        vertex ``v``, ``full_map[w]`` that of full vertex ``w``. Pins that collapse onto a
        vertex already pinned are dropped (the first one is kept)."""
        rows, targets = [], []
        used: set[int] = set()
        for r, t, pm in zip(self.rows, self.targets, part_maps, strict=True):
            nr = np.asarray(pm, dtype=np.int64)[r]
            nt = np.asarray(full_map, dtype=np.int64)[t]
            keep = []
            seen: set[int] = set()
            for j, (a, b) in enumerate(zip(nr.tolist(), nt.tolist(), strict=True)):
                if a in seen or b in used:
                    continue
                seen.add(a)
                keep.append(j)
            used.update(nt[keep].tolist())
            rows.append(nr[keep])
            targets.append(nt[keep])
        return PinSet(rows, targets)

    def impose(self, maps: Sequence[NDArray]) -> list[NDArray[np.int64]]:
        """Copies of the maps with every pinned vertex sent to its pin."""
        out = []
        for m, r, t in zip(maps, self.rows, self.targets, strict=True):
            m = np.asarray(m, dtype=np.int64).copy()
            m[r] = t
            out.append(m)
        return out

    # ---- what the solver draws from the pins (on the solver's normalised shapes) -------------

    def geodesics(self, full: Shape, parts: Sequence[Shape]) -> tuple[list, list]:
        """Graph geodesics from every pin: ``(part_dist, full_dist)``, lists of (s_i, n_i) and
        (s_i, n) arrays (cached: the shapes are the solver's)."""
        key = (id(full), tuple(id(p) for p in parts))
        if self._cache.get("key") != key:
            from .placement import edge_graph, graph_geodesics

            graph_full = edge_graph(full)
            part_dist = [
                graph_geodesics(edge_graph(p), r) if len(r) else np.zeros((0, p.n_vertices))
                for p, r in zip(parts, self.rows, strict=True)
            ]
            full_dist = [graph_geodesics(graph_full, t) for t in self.targets]
            self._cache.update(key=key, value=(part_dist, full_dist))
        return self._cache["value"]

    def landmark_descriptors(
        self,
        full: Shape,
        parts: Sequence[Shape],
        G: NDArray,
        F: Sequence[NDArray],
        weight: float | None = None,
        bandwidths: Sequence[float] | None = None,
    ) -> tuple[list[NDArray], list[NDArray]]:
        """Per-part descriptors with the pins' landmark columns appended.

        Every pin gives one column ``exp(−d / h)`` per bandwidth ``h`` (relative to
        sqrt(area(full))), from the geodesic distance ``d`` to the pinned vertex on the part
        and to its pin on the full shape. The landmark block is scaled so that its energy
        (squared mass-weighted column norms on the full shape) is ``weight`` times that of the
        other descriptors: a few pins count as much as hundreds of SHOT bins.

        Returns
        -------
        G_parts : list of (n, d + s_i · len(bandwidths)) ndarray
        F_parts : list of (n_i, d + s_i · len(bandwidths)) ndarray
            Unpinned parts get ``G`` and ``F_i`` themselves.
        """
        weight = LANDMARK_WEIGHT if weight is None else weight
        bandwidths = LANDMARK_BANDWIDTHS if bandwidths is None else bandwidths
        part_dist, full_dist = self.geodesics(full, parts)
        root = float(np.sqrt(full.area))
        mass = np.asarray(full.mass)
        energy = float(np.sum(mass @ (np.asarray(G) ** 2)))
        g_parts, f_parts = [], []
        for i in range(len(parts)):
            if len(self.rows[i]) == 0:
                g_parts.append(G)
                f_parts.append(F[i])
                continue
            ly = np.hstack([np.exp(-full_dist[i] / (h * root)).T for h in bandwidths])
            lx = np.hstack([np.exp(-part_dist[i] / (h * root)).T for h in bandwidths])
            own = float(np.sum(mass @ ly**2))
            scale = np.sqrt(weight * energy / max(own, 1e-300))
            g_parts.append(np.hstack([G, scale * ly]))
            f_parts.append(np.hstack([F[i], scale * lx]))
        return g_parts, f_parts

    def reach_masks(self, full: Shape, parts: Sequence[Shape]) -> list[NDArray | None]:
        """Where every pinned part can lie on the full shape: within ``(1 + REACH_SLACK)``
        times the part's geodesic extent from each of its pins (None for unpinned parts, and
        for parts with a connected component without a pin: that piece could be anywhere)."""
        part_dist, full_dist = self.geodesics(full, parts)
        margin_edges = 3.0 * _mean_edge(full)
        out: list[NDArray | None] = []
        for i, part in enumerate(parts):
            if len(self.rows[i]) == 0:
                out.append(None)
                continue
            labels = np.asarray(part.component_labels)
            pinned_components = labels[self.rows[i]]
            if len(np.unique(labels)) > len(np.unique(pinned_components)):
                out.append(None)
                continue
            dp = part_dist[i]
            extent = np.where(np.isfinite(dp), dp, 0.0).max(axis=1)  # (s,)
            within = full_dist[i] <= (extent * (1.0 + REACH_SLACK) + margin_edges)[:, None]
            mask = np.zeros(full.n_vertices, dtype=bool)
            for c in np.unique(pinned_components):  # a piece lies near its own pins
                mask |= np.all(within[pinned_components == c], axis=0)
            out.append(mask)
        return out

    def landmark_maps(self, full: Shape, parts: Sequence[Shape]) -> list[NDArray | None]:
        """Every pinned part's map by nearest neighbour in its pins' geodesic coordinates
        (None for unpinned parts; −1 on a connected component without a pin); the pinned
        vertices map to their pins."""
        from .placement import landmark_map

        part_dist, full_dist = self.geodesics(full, parts)
        reach = self.reach_masks(full, parts)
        h = LANDMARK_BANDWIDTH * float(np.sqrt(full.area))
        out: list[NDArray | None] = []
        for i in range(len(parts)):
            if len(self.rows[i]) == 0:
                out.append(None)
                continue
            fd = full_dist[i] if reach[i] is None else np.where(reach[i], full_dist[i], np.inf)
            m = landmark_map(part_dist[i], fd, h)
            m[~np.isfinite(part_dist[i]).any(axis=0)] = -1  # pieces without a pin: unknown
            m[self.rows[i]] = self.targets[i]
            out.append(m)
        return out


def _mean_edge(shape: Shape) -> float:
    e = shape.edges
    if len(e) == 0:
        return 0.0
    return float(np.mean(np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1)))


def simulate_pins(
    full: Shape, parts: Sequence[Shape], gt_maps: Sequence[NDArray], n: int
) -> list[Pin]:
    """``n`` pins per part from the ground truth, placed as a user would: far apart.

    Euclidean farthest-point sampling among the part's vertices that have a ground truth,
    from the one nearest their centroid (one pin sits in the middle of the part); a vertex
    whose ground-truth vertex another part already pinned is skipped.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
    gt_maps : sequence of (n_i,) int64 ndarray
        Ground-truth full vertex of every part vertex (shape indices, −1 = none).
    n : int
        Pins per part (fewer where a part has fewer vertices with a ground truth).

    Returns
    -------
    list of Pin
        In file vertex order, part by part.
    """
    from .localization import farthest_point_sampling

    pins: list[Pin] = []
    used: set[int] = set()
    for i, (part, gt) in enumerate(zip(parts, gt_maps, strict=True)):
        gt = np.asarray(gt, dtype=np.int64)
        pool = np.flatnonzero(gt >= 0)
        if n <= 0 or len(pool) == 0:
            continue
        pts = part.vertices[pool]
        start = int(np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))
        order = farthest_point_sampling(pts, min(len(pool), 2 * n + 8), seed=start)
        taken = 0
        for j in pool[order]:
            target = int(gt[j])
            if target in used:
                continue
            used.add(target)
            part_file = int(part.to_file_index(np.array([j]))[0])
            full_file = int(full.to_file_index(np.array([target]))[0])
            pins.append(Pin(i, part_file, full_file))
            taken += 1
            if taken == n:
                break
    return pins


def pins_report(pins: Sequence[Pin], parts: Sequence[Shape]) -> list[dict[str, Any]]:
    """What ``report.json`` records under ``"pins"``: ``{part, part_vertex, full_vertex}``
    per pin, ``part`` by name (file order vertex indices)."""
    names = [p.name for p in parts]
    return [p.as_dict(names) for p in pins]


__all__ = [
    "CSV_COLUMNS",
    "Pin",
    "PinError",
    "PinSet",
    "check_pins",
    "pins_report",
    "read_pins_csv",
    "simulate_pins",
    "write_pins_csv",
]
