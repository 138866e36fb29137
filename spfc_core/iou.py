"""Region IoU: ground-truth regions of parts on the full shape and their area-weighted IoU.

Areas are measured with the full shape's lumped mass ``s`` (one third of the incident triangle
areas): ``IoU(R, R*) = s^T 1[R ∩ R*] / s^T 1[R ∪ R*]``. The ground-truth region of a part is the
image of its vertices under the ground-truth map, closed by one ring (see :func:`gt_region`).

The index and mask checks here are shared with :mod:`spfc_core.evaluate`, which re-exports
every public name of this module.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .mesh import Shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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
