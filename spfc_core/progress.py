"""Progress snapshots and cooperative cancellation shared by all long-running stages.

Stages call ``reporter.emit(...)`` after each inner/outer iteration and ``reporter.check()``
inside loops. ``check()`` raises :class:`~spfc_core.errors.Cancelled` as soon as the cancel
flag is set; loops must call it at least every 0.2 s of compute.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import Cancelled

CancelLike = threading.Event | Callable[[], bool] | None


@dataclass(frozen=True)
class Snapshot:
    """One progress report.

    Attributes
    ----------
    stage : str
        ``"setup"``, ``"q-step"``, ``"z-step"``, ``"solver"``, ``"zoomout"`` or ``"done"``.
    outer, inner : int
        Outer (Algorithm 1 / ZoomOut step) and inner iteration numbers.
    energies : dict of str to float
        Named energy terms at this iteration.
    eta : (m + 1, n_full) float32 ndarray or None
        Indicators η(z_i) on the full shape, row 0 = null segment. A copy.
    p2p : list of (n_i,) int64 ndarray or None
        Current point maps part → full (ZoomOut stage). Copies.
    k_part, k_full : int or None
        Current spectral sizes (ZoomOut stage).
    elapsed : float
        Seconds since the stage started.
    message : str
        Human-readable status line.
    """

    stage: str
    outer: int = 0
    inner: int = 0
    energies: dict[str, float] = field(default_factory=dict)
    eta: np.ndarray | None = None
    p2p: list[np.ndarray] | None = None
    k_part: int | None = None
    k_full: int | None = None
    elapsed: float = 0.0
    message: str = ""


def as_cancel_fn(cancel: CancelLike) -> Callable[[], bool]:
    """Normalise ``None``, a :class:`threading.Event` or a callable to a callable."""
    if cancel is None:
        return lambda: False
    if isinstance(cancel, threading.Event):
        return cancel.is_set
    if callable(cancel):
        return cancel
    raise TypeError(f"cancel must be None, a threading.Event or a callable, got {type(cancel)}")


class Reporter:
    """Wraps a user callback and a cancel flag for one run.

    Parameters
    ----------
    callback : callable or None
        Receives :class:`Snapshot` objects. Exceptions from it propagate.
    cancel : threading.Event, callable or None
        Checked by :meth:`check`.
    """

    def __init__(
        self, callback: Callable[[Snapshot], Any] | None = None, cancel: CancelLike = None
    ):
        self._callback = callback
        self._cancel = as_cancel_fn(cancel)
        self._t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._t0

    def cancelled(self) -> bool:
        """True once the cancel flag is set (for code that polls instead of raising)."""
        return bool(self._cancel())

    def check(self) -> None:
        """Raise :class:`Cancelled` if the cancel flag is set."""
        if self._cancel():
            raise Cancelled("cancelled by the user")

    def emit(self, stage: str, **fields: Any) -> None:
        """Check the cancel flag, then send a snapshot to the callback (if any)."""
        self.check()
        if self._callback is not None:
            fields.setdefault("elapsed", self.elapsed)
            self._callback(Snapshot(stage=stage, **fields))
        self.check()
