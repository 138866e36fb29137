"""Per-vertex colours and textures of the display modes (numpy only: no Qt, no VTK).

Every function returns new arrays; the views copy them into their meshes in the GUI thread.
Colours are ``uint8`` RGB, ``(n, 3)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from . import palette

NULL_COLOR = "#8c8c8c"
"""Grey of the null segment (what no part covers) in the η display."""

TP_FP_FN_COLORS = {"TN": "#b4b4b4", "FP": "#e8384f", "FN": "#3a6fd8"}
"""TP is drawn in the part's colour; the others in these colours."""

UNMATCHED_COLOR = "#505050"
"""Colour of part vertices without a match (point map −1)."""

ERROR_VMAX = 0.25
"""Geodesic error (in units of sqrt(area)) at the top of the heat-map colour scale."""


def rgb_u8(color: str) -> NDArray[np.uint8]:
    """``#rrggbb`` to a ``(3,)`` uint8 array."""
    return np.round(np.array(palette.hex_to_rgb(color)) * 255).astype(np.uint8)


def solid(n: int, color: str) -> NDArray[np.uint8]:
    """``(n, 3)`` uint8 array filled with ``color``."""
    return np.tile(rgb_u8(color), (n, 1))


def part_palette(m: int) -> NDArray[np.float32]:
    """``(m + 1, 3)`` float32 colours in [0, 1]: row 0 null grey, row i part i's colour."""
    rows = [palette.hex_to_rgb(NULL_COLOR)] + [
        palette.hex_to_rgb(palette.part_color(i)) for i in range(m)
    ]
    return np.asarray(rows, dtype=np.float32)


def eta_colors(eta: NDArray, colors: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Blend indicators in their colours: ``c(v) = Σ_i η_i(v) c_i / Σ_i η_i(v)``.

    Parameters
    ----------
    eta : (m + 1, n) array
        Indicators, row 0 = null segment (any float dtype; clipped to [0, 1]).
    colors : (m + 1, 3) float32 array
        From :func:`part_palette`.

    Returns
    -------
    (n, 3) uint8 ndarray
    """
    w = np.clip(np.asarray(eta, dtype=np.float32), 0.0, 1.0)
    total = w.sum(axis=0)
    rgb = w.T @ colors
    rgb /= np.maximum(total, 1e-3)[:, None]
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def smooth_rgb_field(vertices: NDArray) -> NDArray[np.uint8]:
    """A smooth RGB field: vertex coordinates in the bounding box, mapped to [40, 240].

    Parameters
    ----------
    vertices : (n, 3) array

    Returns
    -------
    (n, 3) uint8 ndarray
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    t = (v - lo) / np.maximum(hi - lo, 1e-12)
    return (40.0 + 200.0 * t + 0.5).astype(np.uint8)


def pull_back(values: NDArray, p2p: NDArray, missing: NDArray) -> NDArray:
    """Values of the full shape carried to a part: ``values[p2p]``, ``missing`` where −1.

    Parameters
    ----------
    values : (n_full, d) array
    p2p : (n_part,) int array
        Part vertex → full vertex, −1 = no match.
    missing : (d,) array
        Row used for unmatched part vertices.

    Returns
    -------
    (n_part, d) ndarray, same dtype as ``values``
    """
    p2p = np.asarray(p2p, dtype=np.int64)
    out = values[np.maximum(p2p, 0)]
    out[p2p < 0] = missing
    return out


def checkerboard(size: int = 512, squares: int = 8) -> NDArray[np.uint8]:
    """A checkerboard texture whose light squares carry a hue gradient (orientation is visible).

    Returns
    -------
    (size, size, 3) uint8 ndarray
    """
    s = np.arange(size) / size
    u, v = np.meshgrid(s, s)
    check = ((np.floor(u * squares) + np.floor(v * squares)) % 2).astype(bool)
    img = np.empty((size, size, 3), dtype=np.float64)
    img[..., 0] = 0.35 + 0.65 * u
    img[..., 1] = 0.35 + 0.5 * (1 - np.abs(u - v))
    img[..., 2] = 0.35 + 0.65 * v
    img[check] *= 0.45
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def sample_texture(image: NDArray, uv: NDArray) -> NDArray[np.uint8]:
    """The colour of ``image`` at each ``uv`` (nearest pixel), as a texture would draw it.

    Point clouds are drawn as splats, which take no texture: their texture transfer shows
    these colours instead. Row 0 of ``image`` is its top (``v = 1``), as in ``pv.Texture``.

    Parameters
    ----------
    image : (h, w, 3) or (h, w, 4) uint8 ndarray
    uv : (n, 2) array
        Texture coordinates in [0, 1] (clipped).

    Returns
    -------
    (n, 3) uint8 ndarray
    """
    img = np.asarray(image)
    h, w = img.shape[:2]
    uv = np.clip(np.nan_to_num(np.asarray(uv, dtype=np.float64)), 0.0, 1.0)
    cols = np.minimum((uv[:, 0] * w).astype(np.int64), w - 1)
    rows = np.minimum(((1.0 - uv[:, 1]) * h).astype(np.int64), h - 1)
    return np.ascontiguousarray(img[rows, cols, :3], dtype=np.uint8)


def spherical_uv(vertices: NDArray) -> NDArray[np.float32]:
    """UVs from spherical coordinates around the centroid in the principal-axes frame.

    Parameters
    ----------
    vertices : (n, 3) array

    Returns
    -------
    (n, 2) float32 ndarray in [0, 1]: u = longitude, v = latitude.
    """
    x = np.asarray(vertices, dtype=np.float64)
    x = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    y = x @ vt.T  # principal axis first
    r = np.maximum(np.linalg.norm(y, axis=1), 1e-12)
    u = (np.arctan2(y[:, 2], y[:, 1]) + np.pi) / (2 * np.pi)
    v = np.arccos(np.clip(y[:, 0] / r, -1, 1)) / np.pi
    return np.stack([u, v], axis=1).astype(np.float32)


def confusion(pred: NDArray[np.bool_], gt: NDArray[np.bool_]) -> NDArray[np.int8]:
    """Per-vertex label: 0 TN, 1 TP, 2 FP, 3 FN."""
    pred, gt = np.asarray(pred, bool), np.asarray(gt, bool)
    lab = np.zeros(pred.shape, dtype=np.int8)
    lab[pred & gt] = 1
    lab[pred & ~gt] = 2
    lab[~pred & gt] = 3
    return lab


def confusion_colors(
    preds: Sequence[NDArray], gts: Sequence[NDArray], only: int | None = None
) -> NDArray[np.uint8]:
    """TP / FP / FN colouring of localized regions on the full shape.

    Parameters
    ----------
    preds, gts : sequences of m (n_full,) bool arrays
        Predicted regions ``{η_i > 0.5}`` and ground-truth regions.
    only : int, optional
        Show this part only; by default every part (TP wins over FP, FP over FN).

    Returns
    -------
    (n_full, 3) uint8 ndarray: TP in the part's colour, FP red, FN blue, TN light grey.
    """
    n = len(preds[0])
    out = solid(n, TP_FP_FN_COLORS["TN"])
    parts = range(len(preds)) if only is None else [only]
    labels = {i: confusion(preds[i], gts[i]) for i in parts}
    for code, name in ((3, "FN"), (2, "FP")):
        for lab in labels.values():
            out[lab == code] = rgb_u8(TP_FP_FN_COLORS[name])
    for i, lab in labels.items():
        out[lab == 1] = rgb_u8(palette.part_color(i))
    return out


def error_colors(errors: NDArray, vmax: float = ERROR_VMAX, cmap: str = "inferno") -> NDArray:
    """Heat-map colours of geodesic errors; ``nan`` (not evaluated) grey, ``inf`` at the top.

    Returns
    -------
    (n, 3) uint8 ndarray
    """
    from matplotlib import colormaps

    e = np.asarray(errors, dtype=np.float64)
    t = np.clip(np.nan_to_num(e, nan=0.0, posinf=vmax) / vmax, 0.0, 1.0)
    rgb = (colormaps[cmap](t)[:, :3] * 255 + 0.5).astype(np.uint8)
    rgb[np.isnan(e)] = rgb_u8(UNMATCHED_COLOR)
    return rgb
