"""Bounded, compact record of a run's frames for the timeline (no Qt, no VTK).

A frame is either an **η frame** (solver: indicators on the full shape, stored as float16) or
a **map frame** (ZoomOut step or final result: one point map per part, stored as int32). Map
frames refer to the latest η frame instead of copying it. When ``max_frames`` is reached, every
other frame is dropped (the first and the latest are kept), so a long run still spans its
whole length at half the temporal resolution, and memory stays bounded.

Memory: an η frame takes ``2 (m + 1) n_full`` bytes: 3 parts × 10k vertices × 300 frames is
``2 · 4 · 10 000 · 300`` = 24 MB.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

DEFAULT_MAX_FRAMES = 400


@dataclass(frozen=True)
class Frame:
    """One recorded step.

    Attributes
    ----------
    stage : str
        Snapshot stage (``"z-step"``, ``"zoomout"``, ``"done"``...).
    label : str
        Text shown next to the timeline.
    eta : (m + 1, n_full) float16 ndarray or None
        Indicators (η frames), row 0 = null segment.
    p2p : tuple of (n_i,) int32 ndarray or None
        Point maps part → full (map frames).
    eta_ref : int
        For map frames, index (in :attr:`History.frames`) of the latest η frame, else −1.
    run : int
        Which run of the history recorded it (0 = the match, 1, 2... = later re-matches of
        one part, appended by :meth:`History.begin_run`).
    """

    stage: str
    label: str
    eta: NDArray[np.float16] | None = None
    p2p: tuple[NDArray[np.int32], ...] | None = None
    eta_ref: int = -1
    run: int = 0

    @property
    def is_map(self) -> bool:
        """True for ZoomOut / final frames that carry point maps."""
        return self.p2p is not None

    @property
    def nbytes(self) -> int:
        """Bytes of the stored arrays."""
        n = 0 if self.eta is None else self.eta.nbytes
        return n + (sum(p.nbytes for p in self.p2p) if self.p2p is not None else 0)


class History:
    """Frames of one run, bounded by ``max_frames``.

    Parameters
    ----------
    max_frames : int
        At most this many frames are kept (>= 4).
    """

    def __init__(self, max_frames: int = DEFAULT_MAX_FRAMES) -> None:
        if max_frames < 4:
            raise ValueError(f"max_frames must be >= 4, got {max_frames}")
        self.max_frames = int(max_frames)
        self.frames: list[Frame] = []
        self.n_dropped = 0
        self.run = 0

    def begin_run(self) -> int:
        """Frames added from now on belong to a new run (a re-match appended to the earlier
        runs, which stay to scrub back to); returns its number."""
        self.run += 1
        return self.run

    def drop_run(self, run: int) -> None:
        """Forget the frames of ``run`` (a cancelled or failed re-match); they are the last
        ones, so the earlier frames and their η references are unchanged."""
        while self.frames and self.frames[-1].run == run:
            self.frames.pop()

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, i: int) -> Frame:
        return self.frames[i]

    @property
    def nbytes(self) -> int:
        """Bytes held by the frames' arrays (map frames share their η)."""
        return sum(f.nbytes for f in self.frames)

    def last_eta_index(self) -> int:
        """Index of the latest η frame, or −1."""
        for i in range(len(self.frames) - 1, -1, -1):
            if self.frames[i].eta is not None:
                return i
        return -1

    def add_eta(self, stage: str, label: str, eta: NDArray) -> Frame:
        """Record indicators ``(m + 1, n_full)`` (copied to float16)."""
        self._make_room()
        frame = Frame(stage, label, eta=np.asarray(eta, dtype=np.float16).copy(), run=self.run)
        self.frames.append(frame)
        return frame

    def add_map(self, stage: str, label: str, p2p: list[NDArray]) -> Frame:
        """Record point maps (copied to int32); refers to the latest η frame."""
        self._make_room()  # first: it renumbers the frames
        maps = tuple(np.asarray(p, dtype=np.int32).copy() for p in p2p)
        frame = Frame(stage, label, p2p=maps, eta_ref=self.last_eta_index(), run=self.run)
        self.frames.append(frame)
        return frame

    def eta_of(self, i: int) -> NDArray[np.float16] | None:
        """The indicators shown with frame ``i`` (its own or its referenced η frame)."""
        f = self.frames[i]
        if f.eta is not None:
            return f.eta
        return self.frames[f.eta_ref].eta if f.eta_ref >= 0 else None

    def _make_room(self) -> None:
        if len(self.frames) >= self.max_frames:
            self._decimate()

    def _decimate(self) -> None:
        """Drop every other frame except the first and the last; fix η references."""
        n = len(self.frames)
        keep = sorted(set(range(0, n, 2)) | {n - 1})
        keep = self._keep_referenced(keep)
        new_index = {old: new for new, old in enumerate(keep)}
        frames = []
        for old in keep:
            f = self.frames[old]
            if f.eta_ref >= 0:
                f = replace(f, eta_ref=new_index[f.eta_ref])
            frames.append(f)
        self.n_dropped += n - len(frames)
        self.frames = frames

    def _keep_referenced(self, keep: list[int]) -> list[int]:
        refs = {self.frames[i].eta_ref for i in keep if self.frames[i].eta_ref >= 0}
        return sorted(set(keep) | refs)
