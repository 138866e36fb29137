"""Session files for the app: an :class:`AppModel` to and from a session file (no Qt).

:func:`session_of` gathers what the app holds (shapes, ground truth, the panel's config, the
result and its evaluation, the timeline, pins and hints, display settings) into a
:class:`spfc_core.session.Session`; :func:`apply_session` puts a read session back, all or
nothing: everything is checked and built first, then the models change. Reopening runs
nothing: the evaluation (per-vertex errors, IoU, curves) and the timeline come from the file,
and only the region masks of the TP / FP / FN view are recomputed (cheap, from the ground
truth and η).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from spfc_core import InputError
from spfc_core.config import MatchConfig
from spfc_core.pins import Pin, check_pins
from spfc_core.session import Session, TimelineFrame, read_session, write_session

from .app_model import AppModel
from .display_mode import DisplayModel
from .history import DEFAULT_MAX_FRAMES, Frame, History


def session_of(app: AppModel, config: MatchConfig | None = None) -> Session:
    """The app's state as a :class:`~spfc_core.session.Session`.

    Raises
    ------
    ValueError
        When no full shape and part are loaded, or a run is on (its result is not there yet).
    """
    problem, run = app.problem, app.run
    if not problem.is_complete:
        raise ValueError("load a full shape and at least one part first")
    if run.is_running:
        raise ValueError("a match is running: wait for its end or cancel it first")
    result = problem.result
    evaluation = problem.evaluation if result is not None else []
    has_eval = result is not None and problem.report is not None
    session = Session(
        full=problem.full,
        parts=list(problem.parts),
        gts=list(problem.gts),
        config=config,
        result=result,
        report=problem.report if has_eval else None,
        errors=[None if e is None else e.errors for e in evaluation] if has_eval else None,
        thresholds=problem.thresholds if has_eval else None,
        pins=app.pins.as_array(),
        hints=app.hints,
        hints_null=app.hints_null,
    )
    if result is not None and len(run.history):
        session.timeline = [
            TimelineFrame(
                f.stage,
                f.label,
                eta=f.eta,
                p2p=None if f.p2p is None else list(f.p2p),
                eta_ref=f.eta_ref,
            )
            for f in run.history.frames
        ]
    session.app = {
        "display": app.display.to_dict(),
        "timeline_position": run.position,
        "gt_paths": list(problem.gt_paths),
    }
    return session


def save_session(
    app: AppModel, path: str | Path, config: MatchConfig | None = None, mesh_mode: str = "embed"
) -> list[str]:
    """Write the app's state to ``path`` (atomically); returns the file's notes.

    Raises
    ------
    ValueError
        Nothing to save yet, or a run is on.
    spfc_core.InputError
        Writing failed (an earlier file at ``path`` is untouched).
    """
    notes = write_session(path, session_of(app, config), mesh_mode=mesh_mode)
    app.saved()
    return notes


def open_session(path: str | Path) -> Session:
    """Read a session file (:func:`spfc_core.session.read_session`)."""
    return read_session(path)


def apply_session(app: AppModel, session: Session, source: str | Path = "session") -> list[str]:
    """Show ``session`` in ``app``: problem, ground truth, result, evaluation, timeline.

    Returns
    -------
    list of str
        Messages for the user (what the file left out).

    Raises
    ------
    spfc_core.InputError
        When the session does not fit together (nothing has changed then).
    RuntimeError
        While a run is on.
    """
    if not app.can_change_problem():
        raise RuntimeError("a match is running: cancel it first")
    state = session.app if isinstance(session.app, dict) else {}
    evaluation = _evaluation(session, source)
    history = _history(session)
    display = _checked_display(state.get("display"), len(session.parts), source)
    if session.pins is not None:  # checked before anything changes (PinError is an InputError)
        check_pins(
            [Pin(int(a), int(b), int(c)) for a, b, c in session.pins],
            session.full,
            session.parts,
            source=str(source),
        )
    gt_paths = state.get("gt_paths")
    if not (isinstance(gt_paths, list) and len(gt_paths) == len(session.parts)):
        gt_paths = [None] * len(session.parts)
    problem = app.problem
    problem.set_problem(session.full, session.parts)  # also resets the run and the picks
    for i, gt in enumerate(session.gts):
        if gt is not None:
            path = gt_paths[i] if isinstance(gt_paths[i], str) else gt.source
            problem.set_ground_truth(i, gt, path)
    app.pins.restore(session.pins, source=str(source))
    app.hints, app.hints_null = session.hints, session.hints_null
    if session.result is not None:
        thresholds = session.thresholds if session.report is not None else None
        problem.set_result(session.result, evaluation, thresholds, session.report)
        app.run.config = session.result.config
    app.display.update_from(display)
    if not app.display.available(app.display.overlay):
        app.display.set_overlay("timeline")
    app.run.set_history(history)  # last: observers of the display see no stale frames
    position = state.get("timeline_position")
    last = len(history) - 1
    ok = isinstance(position, int) and not isinstance(position, bool) and 0 <= position <= last
    app.run.set_position(position if ok else max(last, 0))
    app.saved()
    messages = list(session.notes)
    if session.result is not None and session.timeline is None:
        messages.append("the timeline was not saved: the timeline shows the final result only")
    return messages


def _evaluation(session: Session, source: str | Path) -> list:
    """The app's per-part evaluation, rebuilt from the stored report and errors."""
    from spfc_core.evaluate import gt_region

    from ..solver_process import PartEvaluation

    m = len(session.parts)
    if session.result is None or session.report is None:
        return [None] * m
    errors = session.errors or [None] * m
    rows = session.report.get("parts", [])
    out = []
    for i, (gt, err, pr) in enumerate(zip(session.gts, errors, session.result.parts, strict=True)):
        if gt is None or err is None:
            out.append(None)
            continue
        row = rows[i]
        try:
            iou = float(row["iou"])
        except (KeyError, TypeError, ValueError):
            raise InputError(source, f"the evaluation of part {i + 1} has no IoU") from None
        out.append(
            PartEvaluation(
                iou=iou,
                errors=err,
                summary=row,
                gt_mask=gt_region(session.full, gt.vertex_map),
                pred_mask=np.asarray(pr.eta) > 0.5,
            )
        )
    return out


def _history(session: Session) -> History:
    """The timeline's frames; without a saved timeline, the final η and maps of the result."""
    frames = session.timeline
    if frames is None:
        if session.result is None:
            return History()
        result = session.result
        frames = [
            TimelineFrame("solver", "final η", eta=result.etas),
            TimelineFrame("done", "final result", p2p=result.p2p, eta_ref=0),
        ]
    history = History(max_frames=max(DEFAULT_MAX_FRAMES, len(frames) + 1))
    history.frames = [
        Frame(
            f.stage,
            f.label,
            eta=None if f.eta is None else np.asarray(f.eta, np.float16),
            p2p=None if f.p2p is None else tuple(np.asarray(p, np.int32) for p in f.p2p),
            eta_ref=f.eta_ref,
        )
        for f in frames
    ]
    return history


def _checked_display(state: Any, n_parts: int, source: str | Path) -> dict:
    """Display settings that a :class:`DisplayModel` accepts (checked on a scratch model)."""
    if state is None:
        return {}
    if not isinstance(state, dict):
        raise InputError(source, "the display settings must be a table")
    state = {k: v for k, v in state.items() if k != "overlay" or v is not None}
    only = state.get("only_part")
    if only is not None and not (isinstance(only, int) and 0 <= only < n_parts):
        raise InputError(source, f"the display's part filter {only!r} names no part")
    scratch = DisplayModel()
    scratch.set_evaluated(True)
    try:
        scratch.update_from(state)
    except (ValueError, TypeError) as exc:
        raise InputError(source, f"bad display settings ({exc})") from None
    return state
