"""The app's state and logic as plain Python models with events (no Qt, no VTK).

Widgets in :mod:`spfc_gui._qt` observe these models and call them; the models never import
Qt, pyvista or vtk (a test checks it), so they can be tested without a display.

================  ==========================================================================
module            model
================  ==========================================================================
``events``        :class:`Event` (observer callbacks) and :class:`EventedList`
``problem``       :class:`ProblemModel`: full shape, parts, ground truth, result
``run``           :class:`RunModel`: phase, progress, recorded frames, timeline position
``history``       :class:`History`: the bounded frame record of a run
``picks``         :class:`PickModel`: the picked vertex and its correspondence
``display_mode``  :class:`DisplayModel`: display mode, transfer, part filter, linked cameras
``hints``         :class:`HintsModel`: region hints brushed on the full shape, undo / redo
``inspection``    rows of the inspection table (per part, pooled, mean over parts)
``app_model``     :class:`AppModel`: all of the above for one window, kept consistent
``session``       session files: :func:`save_session`, :func:`open_session`, :func:`apply_session`
================  ==========================================================================
"""

from .app_model import AppModel
from .display_mode import OVERLAYS, TRANSFERS, DisplayModel
from .events import Event, EventedList
from .hints import HintsModel
from .history import Frame, History
from .inspection import InspectionRow, inspection_rows, pooled_summary
from .picks import Pick, PickModel, nearest_match
from .problem import ProblemModel, load_shapes
from .run import RunModel, progress_fraction, snapshot_label
from .session import apply_session, open_session, save_session, session_of

__all__ = [
    "OVERLAYS",
    "TRANSFERS",
    "AppModel",
    "DisplayModel",
    "Event",
    "EventedList",
    "Frame",
    "HintsModel",
    "History",
    "InspectionRow",
    "Pick",
    "PickModel",
    "ProblemModel",
    "RunModel",
    "apply_session",
    "inspection_rows",
    "load_shapes",
    "nearest_match",
    "open_session",
    "pooled_summary",
    "progress_fraction",
    "save_session",
    "session_of",
    "snapshot_label",
]
