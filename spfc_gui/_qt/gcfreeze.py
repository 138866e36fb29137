"""One garbage collection at start-up, then the long-lived objects leave the collector's view."""

from __future__ import annotations

import gc
import logging
import time

log = logging.getLogger(__name__)

_state = {"frozen": False}


def is_frozen() -> bool:
    """True once :func:`freeze_long_lived_objects` ran in this process."""
    return _state["frozen"]


def freeze_long_lived_objects() -> None:
    """Collect garbage once, then exempt every object alive now from later collections.

    After start-up the GUI process holds about 230,000 long-lived, GC-tracked Python objects
    (Qt, VTK, pyvista, matplotlib, scipy wrappers and modules): a full collection of them
    blocked the GUI thread for 75–145 ms at the start of a Match, in whichever thread
    happened to allocate (see BENCHMARKS.md, GUI). ``gc.freeze()`` moves them to the
    permanent generation, so later collections only look at what was created since (under
    1 ms). Done once per process, when the first window is shown.
    """
    if _state["frozen"]:
        return
    _state["frozen"] = True
    t0 = time.perf_counter()
    gc.collect()
    gc.freeze()
    log.debug(
        "gc.freeze: %d objects frozen in %.0f ms",
        gc.get_freeze_count(),
        1e3 * (time.perf_counter() - t0),
    )
