"""What the views show: η frames, colour / texture transfer, TP/FP/FN and error heat maps.

:class:`Display` turns a recorded :class:`~spfc_gui.components.history.Frame` (or the final
evaluation) into per-vertex colours or texture coordinates and writes them into the views
(GUI thread). Views whose content did not change are not re-rendered, so an η frame renders
only the full shape.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pyvista as pv
from numpy.typing import NDArray

from spfc_core import Shape

from .. import coloring
from ..components.history import Frame, History
from .views import ShapeView

TRANSFERS = ("colour", "texture")
OVERLAYS = ("timeline", "tpfpfn", "error")


def load_uv(full: Shape) -> NDArray[np.float32]:
    """UVs of the full shape: ``<stem>_uv.npy`` next to its file if it fits, else spherical.

    For the demo this is ``assets/demo/full_uv.npy``.
    """
    src = Path(full.source)
    candidate = src.with_name(src.name.split(".")[0] + "_uv.npy")
    if candidate.is_file():
        try:
            uv = np.load(candidate, allow_pickle=False)
        except (OSError, ValueError):
            uv = None
        if uv is not None and uv.shape == (full.n_vertices, 2) and np.isfinite(uv).all():
            return uv.astype(np.float32)
    return coloring.spherical_uv(full.vertices)


class Display:
    """Writes display modes into a full view and part views.

    Parameters
    ----------
    full_view : ShapeView
    part_views : callable
        Returns the current list of part views.
    """

    def __init__(self, full_view: ShapeView, part_views) -> None:
        self.full_view = full_view
        self._part_views = part_views
        self.transfer = "colour"
        self.overlay = "timeline"
        self.only_part: int | None = None
        self._full: Shape | None = None
        self._rgb_full: NDArray[np.uint8] | None = None
        self._uv_full: NDArray[np.float32] | None = None
        self._colors: NDArray[np.float32] | None = None
        self.texture = pv.Texture(coloring.checkerboard())
        self._state: dict[int, object] = {}
        self._deferred: list[ShapeView] | None = None

    @property
    def part_views(self) -> list[ShapeView]:
        return list(self._part_views())

    def set_problem(self, full: Shape | None, n_parts: int) -> None:
        """Prepare the fields of a new problem (colour field, UVs, palette)."""
        self._full = full
        self._colors = coloring.part_palette(n_parts)
        self._rgb_full = None if full is None else coloring.smooth_rgb_field(full.vertices)
        self._uv_full = None
        self._state.clear()

    @property
    def uv_full(self) -> NDArray[np.float32] | None:
        """UVs of the full shape (computed on first use)."""
        if self._uv_full is None and self._full is not None:
            self._uv_full = load_uv(self._full)
        return self._uv_full

    def invalidate(self) -> None:
        """Forget what the views show (e.g. after a view was rebuilt)."""
        self._state.clear()

    # ---- low level: skip unchanged views -------------------------------------------------

    def _put(self, view: ShapeView, key: object, draw) -> None:
        if self._state.get(id(view)) == key:
            return
        draw()
        if self._deferred is None:
            view.render()
        elif view not in self._deferred:
            self._deferred.append(view)
        self._state[id(view)] = key

    @contextmanager
    def deferred_renders(self) -> Iterator[list[ShapeView]]:
        """Within the block, update the views' arrays but do not render: the views that need a
        render are collected in the yielded list (the caller renders them, e.g. one per
        event-loop turn, so that no single step blocks the GUI thread for long)."""
        outer, self._deferred = self._deferred, []
        try:
            yield self._deferred
        finally:
            if outer is not None:  # nested: the outer block renders them
                outer.extend(v for v in self._deferred if v not in outer)
            self._deferred = outer

    def _plain(self, view: ShapeView) -> None:
        self._put(view, "plain", lambda: view.show_plain(render=False))

    # ---- modes ---------------------------------------------------------------------------

    def show_plain(self) -> None:
        """Every view in its own colour."""
        for view in [self.full_view, *self.part_views]:
            self._plain(view)

    def show_eta(self, eta: NDArray, key: object, parts_plain: bool = True) -> None:
        """η blended in the part colours on the full shape; parts in their own colour."""
        if self._colors is None or len(self._colors) != eta.shape[0]:
            self._colors = coloring.part_palette(eta.shape[0] - 1)
        rgb = coloring.eta_colors(eta, self._colors)
        self._put(self.full_view, ("eta", key), lambda: self.full_view.show_colors(rgb, False))
        if parts_plain:
            for view in self.part_views:
                self._plain(view)

    def show_transfer(self, p2p: Sequence[NDArray], key: object) -> None:
        """Colour or texture of the full shape, pulled back to each part by its map."""
        if self.transfer == "texture":
            uv = self.uv_full
            self._put(
                self.full_view,
                "tex-full",
                lambda: self.full_view.show_texture(uv, self.texture, False),
            )
            for view, m in zip(self.part_views, p2p, strict=False):
                uv_part = coloring.pull_back(uv, m, np.zeros(2, np.float32))
                self._put(
                    view,
                    ("tex", key),
                    lambda v=view, t=uv_part: v.show_texture(t, self.texture, False),
                )
            return
        rgb = self._rgb_full
        grey = coloring.rgb_u8(coloring.UNMATCHED_COLOR)
        self._put(self.full_view, "rgb-full", lambda: self.full_view.show_colors(rgb, False))
        for view, m in zip(self.part_views, p2p, strict=False):
            part_rgb = coloring.pull_back(rgb, m, grey)
            self._put(view, ("rgb", key), lambda v=view, c=part_rgb: v.show_colors(c, False))

    def show_frame(self, history: History, index: int) -> Frame:
        """Show recorded frame ``index`` (η frame or map frame)."""
        frame = history[index]
        if frame.is_map:
            self.show_transfer(frame.p2p, ("frame", id(frame)))
            self.full_view.set_details(f"{self.transfer} transfer · {frame.label}")
        else:
            self.show_eta(frame.eta, id(frame))
            self.full_view.set_details(f"η · {frame.label}")
        return frame

    def show_confusion(self, evaluation: Sequence) -> None:
        """TP (part colour) / FP (red) / FN (blue) of the localized regions on the full shape."""
        idx = [i for i, e in enumerate(evaluation) if e is not None]
        if not idx:
            return
        preds = [evaluation[i].pred_mask for i in idx]
        gts = [evaluation[i].gt_mask for i in idx]
        only = idx.index(self.only_part) if self.only_part in idx else None
        rgb = _confusion_in_part_colours(preds, gts, idx, only)
        self._put(
            self.full_view,
            ("tpfpfn", only, id(evaluation)),
            lambda: self.full_view.show_colors(rgb, False),
        )
        self.full_view.set_details("TP (part colour) · FP red · FN blue")
        for view in self.part_views:
            self._plain(view)

    def show_errors(self, evaluation: Sequence, eta: NDArray | None) -> None:
        """Geodesic-error heat map on each part; the final η on the full shape."""
        if eta is not None:
            self.show_eta(eta, ("final", id(evaluation)), parts_plain=False)
            self.full_view.set_details("final η")
        for view, ev in zip(self.part_views, evaluation, strict=False):
            if ev is None:
                self._plain(view)
                continue
            rgb = coloring.error_colors(ev.errors)
            self._put(view, ("err", id(ev)), lambda v=view, c=rgb: v.show_colors(c, False))


def _confusion_in_part_colours(preds, gts, idx, only) -> NDArray[np.uint8]:
    """:func:`coloring.confusion_colors` with TP in the colour of the original part index."""
    from .. import palette

    rgb = coloring.confusion_colors(preds, gts, only)
    # confusion_colors colours TP by position; recolour by the real part index
    for pos, i in enumerate(idx):
        if only is not None and pos != only:
            continue
        tp = np.asarray(preds[pos], bool) & np.asarray(gts[pos], bool)
        rgb[tp] = coloring.rgb_u8(palette.part_color(i))
    return rgb
