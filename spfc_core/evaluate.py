"""Evaluation: geodesic errors (Kim et al. protocol), cumulative curves and region IoU.

Geodesic errors
---------------
For a part vertex ``x`` with predicted image ``pred[x]`` and ground-truth image ``gt[x]`` on the
full shape ``Y``, the error is ``e(x) = d_Y(pred[x], gt[x]) / sqrt(area(Y))`` (Kim, Lipman and
Funkhouser 2011; the normalisation uses the full shape's own area, so it does not depend on the
units). Geodesic distances come from the heat method of potpourri3d
(``MeshHeatMethodDistanceSolver``, intrinsic-Delaunay "robust" operators; ``PointCloudHeatSolver``
for a point-cloud full shape), built **once** per
:class:`GeodesicEvaluator` and reused for every source vertex. Distances are read from the row
of the ground-truth vertex, so rows are shared by every prediction evaluated against the same
ground truth, and a point's error never depends on the other points or on the cache.

Accuracy (measured): on a closed 10k sphere the heat method is within 0.002·sqrt(area) of the
exact geodesic for distances below 0.075·sqrt(area), biased low (mean -0.001). It is biased low
near mesh boundaries (flat unit square, h = 0.025: -6 % at distance 0.1 in the interior, -4 %
corner to corner along the boundary) and is not exactly symmetric there. Cost: one solve pair
per distinct ground-truth vertex, about 3–4 ms at 10k vertices on this project's machines.

Conventions of the returned error vectors:

* ``nan``: the part vertex has no ground truth (``gt == -1``); it is not evaluated.
* ``+inf``: the point has a ground truth but no prediction (``pred == -1``), or the prediction
  lies on another connected component than the ground truth. Curves count it as a failure at
  every threshold; :func:`summarize_errors` counts it as :data:`UNMATCHED_ERROR` in the mean.
* ``0``: ``pred == gt`` (no distance is computed).

Region IoU
----------
Areas are measured with the full shape's lumped mass ``s`` (one third of the incident triangle
areas): ``IoU(R, R*) = s^T 1[R ∩ R*] / s^T 1[R ∪ R*]``. The ground-truth region of a part is the
image of its vertices under the ground-truth map, closed by one ring (see :func:`gt_region`).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import potpourri3d as pp3d
from numpy.typing import ArrayLike, NDArray

from .errors import Cancelled, InputError, MeshError
from .mesh import Shape

if TYPE_CHECKING:
    from .datasets import GroundTruth
    from .pipeline import MatchResult

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Thresholds of the cumulative error curve (Kim et al.: 0 to 0.25 in steps of 0.005).
THRESHOLDS: FloatArray = np.round(np.arange(0, 0.2501, 0.005), 4)

#: Error assigned to unmatched points (``+inf`` in error vectors) when averaging. A normalised
#: geodesic distance is at most the shape's normalised diameter, below 1 for the SHREC'16
#: null shapes (cat: 0.96 from one source), so leaving a point unmatched never scores better
#: than matching it anywhere on the shape (a random map averages about 0.6).
UNMATCHED_ERROR = 1.0

#: Default memory budget of the distance-row cache (float32 rows of length n_full).
DEFAULT_CACHE_BYTES = 256 * 2**20

CancelFn = Callable[[], bool]


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _as_index_array(values: ArrayLike, name: str, n: int, allow_missing: bool) -> IntArray:
    """Check a 1-D integer index array with entries in ``[0, n)`` (or ``-1`` if allowed)."""
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise InputError(name, f"must be a 1-D index array, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(name, f"must hold integer vertex indices, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    lo = -1 if allow_missing else 0
    if arr.size and (arr.min() < lo or arr.max() >= n):
        bad = np.flatnonzero((arr < lo) | (arr >= n))
        allowed = "-1 (none) or " if allow_missing else ""
        raise InputError(
            name,
            f"{len(bad)} entries are outside {allowed}[0, {n - 1}] for a full shape with {n} "
            f"vertices (first: index {int(bad[0])} = {int(arr[bad[0]])})",
        )
    return arr


def _as_mask(values: ArrayLike, name: str, n: int) -> BoolArray:
    arr = np.asarray(values)
    if arr.shape != (n,):
        raise InputError(
            name, f"must be a ({n},) vertex mask of the full shape, got shape {arr.shape}"
        )
    return arr.astype(bool, copy=False)


def _check_cancel(cancel: CancelFn | None) -> None:
    if cancel is not None and cancel():
        raise Cancelled("geodesic evaluation cancelled")


# --------------------------------------------------------------------------------------------
# Geodesic distances
# --------------------------------------------------------------------------------------------


class GeodesicEvaluator:
    """Geodesic distances and Kim-protocol errors on one full shape.

    The heat-method solver is built once, on first use, and reused for every source. Distance
    rows are cached per source vertex as float32, least recently used first out, within
    ``max_cache_bytes``. Methods are safe to call from several threads (one lock).

    Parameters
    ----------
    full : Shape
        The full shape ``Y`` (any units; errors are divided by ``sqrt(full.area)``).
    max_cache_bytes : int
        Memory budget of the row cache; each row takes ``4 * full.n_vertices`` bytes. ``0``
        disables caching.
    t_coef : float
        Heat-method time step factor (potpourri3d: ``t = t_coef * mean_edge_length**2``).

    Attributes
    ----------
    n_solver_builds : int
        How many times the solver was constructed (0 before the first distance, then 1).
    n_rows_computed : int
        How many distance rows were computed (cache misses).
    """

    def __init__(
        self, full: Shape, max_cache_bytes: int = DEFAULT_CACHE_BYTES, t_coef: float = 1.0
    ):
        if not isinstance(full, Shape):
            raise InputError("full", f"must be a Shape, got {type(full).__name__}")
        if max_cache_bytes < 0:
            raise InputError("max_cache_bytes", f"must be >= 0, got {max_cache_bytes}")
        self.full = full
        self.t_coef = float(t_coef)
        self.sqrt_area = float(np.sqrt(full.area))
        row_bytes = 4 * full.n_vertices
        self.max_rows = int(max_cache_bytes // row_bytes)
        self.n_solver_builds = 0
        self.n_rows_computed = 0
        self._solver: pp3d.MeshHeatMethodDistanceSolver | None = None
        self._cache: OrderedDict[int, NDArray[np.float32]] = OrderedDict()
        self._lock = threading.RLock()

    # ---- solver and rows -----------------------------------------------------------------

    @property
    def n_cached(self) -> int:
        """Number of distance rows currently cached."""
        return len(self._cache)

    def clear_cache(self) -> None:
        """Drop all cached distance rows (the solver is kept)."""
        with self._lock:
            self._cache.clear()

    def _get_solver(self) -> pp3d.MeshHeatMethodDistanceSolver:
        if self._solver is None:
            v = np.ascontiguousarray(self.full.vertices, dtype=np.float64)
            f = np.ascontiguousarray(self.full.faces, dtype=np.int64)
            try:
                if self.full.is_point_cloud:
                    self._solver = pp3d.PointCloudHeatSolver(v, t_coef=self.t_coef)
                else:
                    self._solver = pp3d.MeshHeatMethodDistanceSolver(v, f, t_coef=self.t_coef)
            except Exception as exc:  # geometry-central raises RuntimeError on broken meshes
                raise MeshError(
                    self.full.source,
                    f"cannot build the geodesic solver ({type(exc).__name__}: {exc})",
                ) from None
            self.n_solver_builds += 1
            log.debug(
                "built heat-method solver on %s (%d vertices)", self.full.name, self.full.n_vertices
            )
        return self._solver

    def _compute_row(self, src: int) -> NDArray[np.float32]:
        d = np.asarray(self._get_solver().compute_distance(int(src)), dtype=np.float64)
        if self.full.n_components > 1:
            lab = self.full.component_labels
            d[lab != lab[src]] = np.inf
        d = np.maximum(d, 0.0)
        d[src] = 0.0
        row = d.astype(np.float32)
        row.setflags(write=False)
        self.n_rows_computed += 1
        return row

    def _row(self, src: int) -> NDArray[np.float32]:
        """Distance row of one source (cached, read-only)."""
        hit = self._cache.get(src)
        if hit is not None:
            self._cache.move_to_end(src)
            return hit
        row = self._compute_row(src)
        if self.max_rows > 0:
            self._cache[src] = row
            while len(self._cache) > self.max_rows:
                self._cache.popitem(last=False)
        return row

    def distances_from(
        self, sources: ArrayLike, cancel: CancelFn | None = None
    ) -> NDArray[np.float32]:
        """Geodesic distances from each source to every vertex, in the shape's units.

        Parameters
        ----------
        sources : (s,) int array
            Full-shape vertex indices.
        cancel : callable, optional
            Polled between sources; returning True raises :class:`~spfc_core.errors.Cancelled`.

        Returns
        -------
        (s, n_full) float32 ndarray
            A new array (not a view of the cache); ``inf`` on other connected components.
        """
        src = _as_index_array(sources, "sources", self.full.n_vertices, allow_missing=False)
        out = np.empty((len(src), self.full.n_vertices), dtype=np.float32)
        with self._lock:
            for i, s in enumerate(src):
                _check_cancel(cancel)
                out[i] = self._row(int(s))
        return out

    def pair_distances(
        self, sources: ArrayLike, targets: ArrayLike, cancel: CancelFn | None = None
    ) -> FloatArray:
        """Geodesic distance from ``sources[i]`` to ``targets[i]``, in the shape's units.

        Pairs with ``sources == targets`` cost nothing; the others are grouped by source
        vertex, one distance row per distinct source (cached rows are reused). The heat method
        is not exactly symmetric (most visibly next to a boundary), so the distance is always
        read from the row of ``sources[i]``: results do not depend on the cache or on the other
        pairs.

        Parameters
        ----------
        sources, targets : (p,) int arrays
            Full-shape vertex indices (no ``-1``).
        cancel : callable, optional
            Polled between sources.

        Returns
        -------
        (p,) float64 ndarray
            ``inf`` for pairs on different connected components.
        """
        n = self.full.n_vertices
        src = _as_index_array(sources, "sources", n, allow_missing=False)
        tgt = _as_index_array(targets, "targets", n, allow_missing=False)
        if src.shape != tgt.shape:
            raise InputError(
                "sources, targets", f"need the same length, got shapes {src.shape} and {tgt.shape}"
            )
        out = np.zeros(len(src), dtype=np.float64)
        need = np.flatnonzero(src != tgt)
        if len(need) == 0:
            return out
        order = need[np.argsort(src[need], kind="stable")]
        uniq, starts = np.unique(src[order], return_index=True)
        ends = np.r_[starts[1:], len(order)]
        log.debug("pair distances: %d pairs, %d sources", len(need), len(uniq))
        with self._lock:
            for s, lo, hi in zip(uniq.tolist(), starts.tolist(), ends.tolist(), strict=True):
                _check_cancel(cancel)
                sel = order[lo:hi]
                out[sel] = self._row(s)[tgt[sel]]
        return out

    # ---- errors --------------------------------------------------------------------------

    def errors(self, pred: ArrayLike, gt: ArrayLike, cancel: CancelFn | None = None) -> FloatArray:
        """Kim-protocol geodesic error of every part vertex.

        Parameters
        ----------
        pred : (p,) int64 array
            Predicted full-shape vertex of each part vertex, ``-1`` = unmatched.
        gt : (p,) int64 array
            Ground-truth full-shape vertex, ``-1`` = no ground truth.
        cancel : callable, optional
            Polled between sources.

        Returns
        -------
        (p,) float64 ndarray
            ``d_Y(gt, pred) / sqrt(area(Y))``, read from the distance row of the ground-truth
            vertex (rows are then reused across predictions); ``nan`` where ``gt == -1``;
            ``+inf`` where ``pred == -1`` (and ``gt`` is valid) or where pred and gt lie on
            different components; ``0`` where ``pred == gt``.
        """
        n = self.full.n_vertices
        pred = _as_index_array(pred, "pred", n, allow_missing=True)
        gt = _as_index_array(gt, "gt", n, allow_missing=True)
        if pred.shape != gt.shape:
            raise InputError(
                "pred, gt",
                f"need one entry per part vertex each, got shapes {pred.shape} and {gt.shape}",
            )
        out = np.full(len(gt), np.nan)
        has_gt = gt >= 0
        out[has_gt & (pred < 0)] = np.inf
        both = np.flatnonzero(has_gt & (pred >= 0))
        out[both] = self.pair_distances(gt[both], pred[both], cancel=cancel) / self.sqrt_area
        return out

    def errors_barycentric(
        self,
        pred: ArrayLike,
        bary_faces: ArrayLike,
        bary_weights: ArrayLike,
        mode: str = "vertex",
        cancel: CancelFn | None = None,
    ) -> FloatArray:
        """Errors against a ground truth given as barycentric points on the full shape.

        Parameters
        ----------
        pred : (p,) int64 array
            Predicted full-shape vertex, ``-1`` = unmatched.
        bary_faces : (p,) int array
            0-based index into ``full.faces`` of the triangle holding the true image, ``-1`` =
            no ground truth.
        bary_weights : (p, 3) array
            Barycentric weights in the vertex order of ``full.faces[bary_faces]``.
        mode : {"vertex", "interpolate"}
            ``"vertex"`` (default, the standard protocol): the ground truth is the face vertex
            with the largest weight, then :meth:`errors`. ``"interpolate"``: the distance to
            the exact point is the barycentric interpolation of the distances from ``pred`` to
            the three face vertices (the heat-method distance is piecewise linear); an exact
            zero is then only reached when the weight of ``pred`` is 1.
        cancel : callable, optional

        Returns
        -------
        (p,) float64 ndarray
            Same conventions as :meth:`errors`.
        """
        faces = self.full.faces
        tri = _as_index_array(bary_faces, "bary_faces", len(faces), allow_missing=True)
        w = np.asarray(bary_weights, dtype=np.float64)
        if w.shape != (len(tri), 3):
            raise InputError(
                "bary_weights",
                f"must have shape ({len(tri)}, 3) to match bary_faces, got {w.shape}",
            )
        has = tri >= 0
        fv = np.full((len(tri), 3), -1, dtype=np.int64)
        fv[has] = faces[tri[has]]
        if mode == "vertex":
            gt = np.where(has, fv[np.arange(len(tri)), np.argmax(w, axis=1)], -1)
            return self.errors(pred, gt, cancel=cancel)
        if mode != "interpolate":
            raise InputError("mode", f"must be 'vertex' or 'interpolate', got {mode!r}")
        n = self.full.n_vertices
        pred = _as_index_array(pred, "pred", n, allow_missing=True)
        if pred.shape != tri.shape:
            raise InputError(
                "pred, bary_faces", f"need the same length, got shapes {pred.shape} and {tri.shape}"
            )
        out = np.full(len(tri), np.nan)
        out[has & (pred < 0)] = np.inf
        both = np.flatnonzero(has & (pred >= 0))
        d = self.pair_distances(np.repeat(pred[both], 3), fv[both].ravel(), cancel=cancel)
        out[both] = (d.reshape(-1, 3) * w[both]).sum(axis=1) / self.sqrt_area
        return out


# --------------------------------------------------------------------------------------------
# Symmetry
# --------------------------------------------------------------------------------------------


def symmetric_errors(
    evaluator: GeodesicEvaluator, pred: ArrayLike, gt: ArrayLike, gt_sym: ArrayLike
) -> FloatArray:
    """Per-point minimum of the errors against the direct and the symmetric ground truth.

    Returns
    -------
    (p,) float64 ndarray
        ``fmin(errors(pred, gt), errors(pred, gt_sym))``: ``nan`` only where both ground
        truths are missing.
    """
    return np.fmin(evaluator.errors(pred, gt), evaluator.errors(pred, gt_sym))


def symmetry_aware(
    evaluator: GeodesicEvaluator, pred: ArrayLike, gt: ArrayLike, gt_sym: ArrayLike
) -> tuple[FloatArray, bool]:
    """The better of the direct and the symmetric ground truth for one shape, by mean error.

    This is the per-pair convention "the better of the direct and ``_sym`` ground truth"; the
    mean is that of :func:`summarize_errors` (unmatched points count as
    :data:`UNMATCHED_ERROR`). Ties keep the direct ground truth.

    Returns
    -------
    errors : (p,) float64 ndarray
    used_sym : bool
        True when the symmetric ground truth gave the lower mean error.
    """
    direct = evaluator.errors(pred, gt)
    sym = evaluator.errors(pred, gt_sym)
    m_direct, m_sym = _mean_error(direct), _mean_error(sym)
    if np.isnan(m_direct) or not (m_sym < m_direct):
        return direct, False
    return sym, True


# --------------------------------------------------------------------------------------------
# Curves and summaries
# --------------------------------------------------------------------------------------------


def _as_errors(errors: ArrayLike) -> FloatArray:
    e = np.asarray(errors, dtype=np.float64)
    if e.ndim != 1:
        raise InputError("errors", f"must be a 1-D error vector, got shape {e.shape}")
    if (e < 0).any():
        raise InputError("errors", f"{int((e < 0).sum())} errors are negative")
    return e


def _mean_error(e: FloatArray) -> float:
    e = e[~np.isnan(e)]
    if len(e) == 0:
        return float("nan")
    return float(np.where(np.isinf(e), UNMATCHED_ERROR, e).mean())


def cumulative_curve(errors: ArrayLike, thresholds: ArrayLike = THRESHOLDS) -> FloatArray:
    """Fraction of evaluated points with error ``<=`` each threshold.

    Parameters
    ----------
    errors : (p,) array
        ``nan`` entries are not evaluated; ``inf`` entries (unmatched) count as failures.
    thresholds : (t,) array

    Returns
    -------
    (t,) float64 ndarray
        Non-decreasing in the thresholds when they are sorted; all ``nan`` when no point is
        evaluated.
    """
    e = _as_errors(errors)
    t = np.asarray(thresholds, dtype=np.float64)
    if t.ndim != 1:
        raise InputError("thresholds", f"must be 1-D, got shape {t.shape}")
    e = e[~np.isnan(e)]
    if len(e) == 0:
        return np.full(len(t), np.nan)
    e = np.sort(e)
    return np.searchsorted(e, t, side="right") / len(e)


def summarize_errors(errors: ArrayLike, thresholds: ArrayLike = THRESHOLDS) -> dict:
    """Summary statistics of an error vector.

    Parameters
    ----------
    errors : (p,) array
        From :meth:`GeodesicEvaluator.errors`: ``nan`` = not evaluated, ``inf`` = unmatched.
    thresholds : (t,) array
        Thresholds of the curve.

    Returns
    -------
    dict
        ``mean_geodesic_error``: mean over evaluated points, unmatched counted as
        :data:`UNMATCHED_ERROR`; ``frac_below_0.05`` / ``frac_below_0.075``: fraction with
        error ``<=`` the value (unmatched fail); ``n_points``: evaluated points (unmatched
        included); ``n_unmatched``; ``curve``: :func:`cumulative_curve` as a list. Values are
        ``nan`` when no point is evaluated.
    """
    e = _as_errors(errors)
    ev = e[~np.isnan(e)]
    fracs = cumulative_curve(ev, [0.05, 0.075])
    return {
        "mean_geodesic_error": _mean_error(ev),
        "frac_below_0.05": float(fracs[0]),
        "frac_below_0.075": float(fracs[1]),
        "n_points": int(len(ev)),
        "n_unmatched": int(np.isinf(ev).sum()),
        "curve": cumulative_curve(ev, thresholds).tolist(),
    }


# --------------------------------------------------------------------------------------------
# Regions and IoU
# --------------------------------------------------------------------------------------------


def gt_region(full: Shape, vertex_map: ArrayLike, rings: int = 1, mode: str = "close") -> BoolArray:
    """Ground-truth region of a part on the full shape.

    The image of the part's vertices under its ground-truth map, **closed** by ``rings``
    one-rings: dilated by ``rings`` rings, then eroded by ``rings`` rings (morphological
    closing on the vertex graph). Closing fills sampling holes (full-shape vertices that no
    part vertex maps to, e.g. FAUST_r maps cover about 70 % of the vertices, or a coarser part)
    without growing the region at its border; plain dilation (``mode="dilate"``) would add a
    ring all around and bias the IoU of a perfect localisation below 1.

    Parameters
    ----------
    full : Shape
    vertex_map : (p,) int array
        Full-shape vertex of each part vertex, ``-1`` = none (ignored).
    rings : int
        Structuring-element size in one-rings (``0``: the plain image).
    mode : {"close", "dilate"}

    Returns
    -------
    (n_full,) bool ndarray
        Contains the image of the part; for ``"close"`` also every vertex whose one-ring
        neighbourhood is covered by the dilated image.
    """
    n = full.n_vertices
    vm = _as_index_array(vertex_map, "vertex_map", n, allow_missing=True)
    if rings < 0:
        raise InputError("rings", f"must be >= 0, got {rings}")
    if mode not in ("close", "dilate"):
        raise InputError("mode", f"must be 'close' or 'dilate', got {mode!r}")
    mask = np.zeros(n, dtype=bool)
    mask[vm[vm >= 0]] = True
    if rings == 0:
        return mask
    grown = full.grow(mask, rings)
    if mode == "dilate":
        return grown
    return ~full.grow(~grown, rings)


def region_iou(full: Shape, pred_mask: ArrayLike, gt_mask: ArrayLike) -> float:
    """Area-weighted intersection over union of two vertex regions of the full shape.

    ``s^T 1[R ∩ R*] / s^T 1[R ∪ R*]`` with the lumped mass ``s = full.mass``.

    Parameters
    ----------
    full : Shape
    pred_mask, gt_mask : (n_full,) bool arrays

    Returns
    -------
    float
        In ``[0, 1]``; ``nan`` when both regions are empty (undefined).
    """
    n = full.n_vertices
    a = _as_mask(pred_mask, "pred_mask", n)
    b = _as_mask(gt_mask, "gt_mask", n)
    s = full.mass
    union = float(s[a | b].sum())
    if union <= 0:
        return float("nan")
    return float(s[a & b].sum()) / union


def indicator_iou(full: Shape, eta: ArrayLike, gt_mask: ArrayLike, level: float = 0.5) -> float:
    """IoU of the region ``{eta > level}`` of a soft indicator with a ground-truth region.

    Parameters
    ----------
    full : Shape
    eta : (n_full,) float array
        Indicator function on the full shape (e.g. values in ``[0, 1]``).
    gt_mask : (n_full,) bool array
    level : float

    Returns
    -------
    float
        See :func:`region_iou`.
    """
    e = np.asarray(eta, dtype=np.float64)
    if e.shape != (full.n_vertices,):
        raise InputError(
            "eta",
            f"must have shape ({full.n_vertices},) (one value per full-shape "
            f"vertex), got {e.shape}",
        )
    return region_iou(full, e > level, gt_mask)


def multi_part_iou(
    full: Shape, etas: Sequence[ArrayLike], gt_masks: Sequence[ArrayLike], level: float = 0.5
) -> FloatArray:
    """Per-part :func:`indicator_iou` of ``m`` indicators against ``m`` ground-truth regions.

    Parameters
    ----------
    full : Shape
    etas : list of (n_full,) arrays, or (m, n_full) array
    gt_masks : list of (n_full,) bool arrays, or (m, n_full) array
    level : float

    Returns
    -------
    (m,) float64 ndarray
        IoU of each part (take ``nanmean`` for the mean).
    """
    if len(etas) != len(gt_masks):
        raise InputError(
            "etas, gt_masks",
            f"need one ground-truth region per indicator, got "
            f"{len(etas)} indicators and {len(gt_masks)} regions",
        )
    return np.array(
        [indicator_iou(full, e, g, level) for e, g in zip(etas, gt_masks, strict=True)],
        dtype=np.float64,
    )


# --------------------------------------------------------------------------------------------
# Summaries over the parts of a problem
# --------------------------------------------------------------------------------------------

#: The statistics of :func:`summarize_errors` that the problem summaries report.
SUMMARY_KEYS = (
    "mean_geodesic_error",
    "frac_below_0.05",
    "frac_below_0.075",
    "n_points",
    "n_unmatched",
    "curve",
)


def _nanmean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=np.float64)
    return float(np.nanmean(arr)) if np.isfinite(arr).any() else float("nan")


def summarize_parts(
    errors: Sequence[ArrayLike | None],
    ious: Sequence[float | None] | None = None,
    thresholds: ArrayLike = THRESHOLDS,
) -> dict[str, Any]:
    """Accuracy of a multi-part problem under both definitions of "the mean error".

    A problem's mean error is either *pooled* (every evaluated point of every part weighs the
    same, so large parts weigh more) or the *mean over parts* (every part weighs the same).
    Both are reported, always labelled, so that the CLI, ``report.json`` and the app agree.

    Parameters
    ----------
    errors : sequence of (n_i,) arrays or None
        Per-vertex errors of every part (:meth:`GeodesicEvaluator.errors`: ``nan`` not
        evaluated, ``inf`` unmatched); ``None`` for a part without ground truth (skipped).
    ious : sequence of float or None, optional
        Region IoU of every part, same order (``None``/``nan`` entries skipped).
    thresholds : (t,) array
        Thresholds of the curves.

    Returns
    -------
    dict
        ``parts``: per input part, :func:`summarize_errors` (+ ``iou``) or ``None``.
        ``pooled``: :func:`summarize_errors` of all evaluated points together, plus
        ``label`` ("pooled over all N part points").
        ``mean_over_parts``: ``mean_geodesic_error``, ``frac_below_0.05``,
        ``frac_below_0.075``, ``iou`` and ``curve`` averaged over the evaluated parts
        (nan-mean), ``n_parts``, and ``label`` ("mean over parts").
    """
    if ious is not None and len(ious) != len(errors):
        raise InputError("ious", f"got {len(ious)} IoUs for {len(errors)} parts")
    per_part: list[dict | None] = []
    pooled_errors = []
    for i, err in enumerate(errors):
        if err is None:
            per_part.append(None)
            continue
        e = _as_errors(err)
        pooled_errors.append(e)
        row = summarize_errors(e, thresholds)
        iou = None if ious is None else ious[i]
        row["iou"] = float("nan") if iou is None else float(iou)
        per_part.append(row)
    rows = [r for r in per_part if r is not None]
    pooled = summarize_errors(
        np.concatenate(pooled_errors) if pooled_errors else np.zeros(0), thresholds
    )
    pooled["label"] = f"pooled over all {pooled['n_points']} part points"
    n_t = len(np.atleast_1d(np.asarray(thresholds)))
    mean_over_parts: dict[str, Any] = {
        key: _nanmean([r[key] for r in rows])
        for key in ("mean_geodesic_error", "frac_below_0.05", "frac_below_0.075", "iou")
    }
    curves = np.array([r["curve"] for r in rows], dtype=np.float64).reshape(len(rows), n_t)
    mean_over_parts["curve"] = (
        np.nanmean(curves, axis=0).tolist()
        if len(rows) and np.isfinite(curves).any()
        else [float("nan")] * n_t
    )
    mean_over_parts["n_parts"] = len(rows)
    mean_over_parts["label"] = "mean over parts"
    return {"parts": per_part, "pooled": pooled, "mean_over_parts": mean_over_parts}


# --------------------------------------------------------------------------------------------
# Evaluation of a match result
# --------------------------------------------------------------------------------------------


def _vertex_map(gt: Any) -> NDArray[np.int64]:
    return np.asarray(getattr(gt, "vertex_map", gt), dtype=np.int64)


def evaluate_result(
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | NDArray],
    gts_sym: Sequence[GroundTruth | NDArray | None] | None = None,
    evaluator: GeodesicEvaluator | None = None,
    rings: int = 1,
) -> dict[str, Any]:
    """Per-part accuracy of a match against ground truth (``report.json``, the GUI IoU table).

    Parameters
    ----------
    full : Shape
    parts : list of Shape
    result : MatchResult
    gts : list of GroundTruth or (n_i,) int arrays
        Ground truth of every part (``-1`` = unknown), in the loaded shapes' indices; the
        i-th goes with the i-th part.
    gts_sym : list, optional
        Symmetric ground truths (SHREC'16 ``.baryc_gt_sym``); ``None`` entries are skipped.
        When given, each part also gets ``symmetric_mean_geodesic_error``: the mean error
        against the better of the direct and symmetric ground truth
        (:func:`symmetry_aware`).
    evaluator : GeodesicEvaluator, optional
        Reused when given (its row cache carries over); must be built on ``full``.
    rings : int
        Closing rings of the ground-truth region (:func:`gt_region`).

    Returns
    -------
    dict
        ``parts``: one dict per part with ``name``, ``mean_geodesic_error``,
        ``frac_below_0.05``, ``frac_below_0.075`` (errors in units of sqrt(area(full)),
        Kim protocol, see :func:`summarize_errors`), ``n_points``,
        ``n_unmatched``, ``iou`` (area-weighted IoU of ``{η_i > 0.5}`` with the ground-truth
        region) and ``curve`` (cumulative curve over
        :data:`THRESHOLDS`). ``all``: the same statistics pooled over the points of every
        part, with ``label`` ("pooled over all N part points"), and ``mean_iou`` (nan-mean
        over parts). ``mean_over_parts``: the part means (see :func:`summarize_parts`).
        ``thresholds``.

    Raises
    ------
    InputError
        When the number of ground truths differs from the number of parts, or a ground
        truth does not fit its part.
    """
    if len(gts) != len(parts) or len(result.parts) != len(parts):
        raise InputError(
            "gt",
            f"got {len(gts)} ground truths for {len(parts)} parts "
            f"({len(result.parts)} in the result); give one per part, in order",
        )
    ev = evaluator if evaluator is not None else GeodesicEvaluator(full)
    if ev.full is not full and ev.full.n_vertices != full.n_vertices:
        raise InputError("evaluator", "was built on another full shape")
    rows, all_err, all_sym, ious = [], [], [], []
    for i, (part, pres, gt) in enumerate(zip(parts, result.parts, gts, strict=True)):
        vm = _vertex_map(gt)
        src = getattr(gt, "source", f"ground truth {i + 1}")
        if vm.shape != (part.n_vertices,):
            raise InputError(
                src, f"has {vm.size} rows but part {part.name!r} has {part.n_vertices} vertices"
            )
        if vm.size and vm.max() >= full.n_vertices:
            raise InputError(
                src, f"index {int(vm.max())} outside the full shape's {full.n_vertices} vertices"
            )
        all_err.append(ev.errors(pres.p2p, vm))
        ious.append(indicator_iou(full, pres.eta, gt_region(full, vm, rings=rings)))
        sym = None if gts_sym is None else gts_sym[i]
        if sym is not None:
            e_sym, used = symmetry_aware(ev, pres.p2p, vm, _vertex_map(sym))
            all_sym.append((e_sym, used))
        else:
            all_sym.append(None)
    summary = summarize_parts(all_err, ious)
    for part, part_summary, sym_entry in zip(parts, summary["parts"], all_sym, strict=True):
        row = {"name": part.name, **{k: part_summary[k] for k in SUMMARY_KEYS}}
        row["iou"] = part_summary["iou"]
        if sym_entry is not None:
            e_sym, used = sym_entry
            row["symmetric_mean_geodesic_error"] = summarize_errors(e_sym)["mean_geodesic_error"]
            row["symmetric_used_sym"] = bool(used)
        rows.append(row)
    pooled = summary["pooled"]
    out_all: dict[str, Any] = {k: pooled[k] for k in SUMMARY_KEYS}
    out_all["label"] = pooled["label"]
    out_all["mean_iou"] = summary["mean_over_parts"]["iou"]
    if all(s is not None for s in all_sym) and all_sym:
        out_all["symmetric_mean_geodesic_error"] = summarize_errors(
            np.concatenate([s[0] for s in all_sym])
        )["mean_geodesic_error"]
    return {
        "parts": rows,
        "all": out_all,
        "mean_over_parts": summary["mean_over_parts"],
        "thresholds": THRESHOLDS.tolist(),
    }
