"""The state of a match run: its phase, progress, recorded frames and timeline position (no Qt).

A run goes ``idle → running → (cancelling →) ending → idle``: *ending* is the time the GUI
spends showing a finished run (one step per event-loop turn), during which no new run may
start and the problem may not change. :class:`RunModel` is driven by the Qt side (the worker's
signals call :meth:`RunModel.record`, :meth:`RunModel.conclude` and :meth:`RunModel.end`) and
observed by the widgets through its events.
"""

from __future__ import annotations

from typing import Any

from spfc_core.config import MatchConfig
from spfc_core.progress import Snapshot

from .events import Event
from .history import Frame, History

PHASES = ("idle", "running", "cancelling", "ending")
OUTCOMES = ("finished", "failed", "cancelled")


def snapshot_label(snap: Snapshot) -> str:
    """Short text naming a snapshot's step (timeline label, stage text)."""
    if snap.stage in ("q-step", "z-step"):
        return f"solver {snap.stage} · outer {snap.outer} · it {snap.inner}"
    if snap.stage == "solver":
        return f"solver · outer {snap.outer} done" if snap.outer else "solver · initial η"
    if snap.stage == "zoomout":
        k = f" · k {snap.k_part}→{snap.k_full}" if snap.k_part is not None else ""
        part = f"part {snap.inner} " if snap.inner else ""
        return f"ZoomOut {part}step {snap.outer + 1}{k}"
    if snap.stage == "done":
        return "final result"
    return snap.message or snap.stage


def progress_fraction(snap: Snapshot, cfg: MatchConfig | None) -> float:
    """Rough overall progress in [0, 1]: setup 5 %, solver to 70 %, refinement to 100 %."""
    if snap.stage == "done":
        return 1.0
    if snap.stage == "setup" or cfg is None:
        return 0.02
    if snap.stage in ("q-step", "z-step", "solver"):
        n = max(cfg.solver.max_outer, 1)
        inner = min(snap.inner / max(cfg.solver.z_maxiter, 1), 1.0)
        return 0.05 + 0.65 * min((max(snap.outer - 1, 0) + 0.5 * inner) / n, 1.0)
    if snap.stage == "zoomout" and snap.k_part is not None:
        zo = cfg.refine.zoomout
        end = zo.k_end or cfg.solver.k
        return 0.7 + 0.3 * min(max((snap.k_part - zo.k0) / max(end - zo.k0, 1), 0.0), 1.0)
    if snap.stage == "evaluate":
        return 0.99
    return 0.7


def snapshot_detail(snap: Snapshot, label: str) -> str:
    """The stage text of a snapshot: its label, the total energy, the solver's message."""
    energy = snap.energies.get("total") if snap.energies else None
    extra = f" · E = {energy:.4g}" if energy is not None else ""
    return f"{label}{extra}\n{snap.message}".strip()


class RunModel:
    """One run at a time: phase, outcome, progress and the frame history for the timeline.

    Events
    ------
    started()
    progress(fraction, stage, detail)
        After each snapshot: overall fraction in [0, 1], the snapshot's stage, and the
        text of :func:`snapshot_detail`.
    concluded(outcome, detail)
        The worker reported its outcome (one of :data:`OUTCOMES`) with its detail: the
        :class:`~spfc_gui.solver_process.RunOutput` when finished, the message when failed,
        ``None`` when cancelled. The GUI then shows the end of the run.
    ended(outcome)
        Back to idle: every step of showing the run is done.
    history_reset()
        :attr:`history` was replaced (a new run or a new problem).
    position_changed(index)
        The timeline moved to frame ``index``.

    Attributes
    ----------
    history : History
    config : MatchConfig or None
        The config of the current (or last) run.
    """

    def __init__(self) -> None:
        self.started = Event("run.started")
        self.progress = Event("run.progress")
        self.concluded = Event("run.concluded")
        self.ended = Event("run.ended")
        self.history_reset = Event("run.history_reset")
        self.position_changed = Event("run.position_changed")
        self.history = History()
        self.config: MatchConfig | None = None
        self._phase = "idle"
        self._outcome = ""
        self._position = 0
        self._n_shown = 0  # frames already handed out by take_live_frame
        self._label_prefix = ""  # of the frames of an appended re-match
        self._appended_run: int | None = None

    # ---- phase ---------------------------------------------------------------------------

    @property
    def phase(self) -> str:
        """One of :data:`PHASES`."""
        return self._phase

    @property
    def is_running(self) -> bool:
        """True from :meth:`start` until :meth:`end` (the result being shown included)."""
        return self._phase != "idle"

    @property
    def outcome(self) -> str:
        """Outcome of the current or last run (``""`` before the worker reported one)."""
        return self._outcome

    def start(self, config: MatchConfig | None, append_as: str | None = None) -> None:
        """A new run begins: a fresh history, no outcome. With ``append_as`` (a re-match of
        one part, e.g. ``"re-match arm"``) the earlier frames stay and the new ones follow
        them, labelled ``"<append_as> · ..."``; they are dropped again if the run does not
        finish."""
        if self.is_running:
            raise RuntimeError(f"a run is already {self._phase}")
        self.config = config
        self._outcome = ""
        self._phase = "running"
        if append_as is None:
            self._label_prefix, self._appended_run = "", None
            self._replace_history(History())
        else:
            self._label_prefix = f"{append_as} · "
            self._appended_run = self.history.begin_run()
        self.started.emit()

    def cancel(self) -> bool:
        """Mark a running run as cancelling; False when there is nothing to cancel."""
        if self._phase != "running":
            return False
        self._phase = "cancelling"
        return True

    def conclude(self, outcome: str, detail: Any = None) -> None:
        """The worker's outcome arrived; the GUI now shows the end of the run (ignored
        unless a run is on)."""
        if outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {outcome!r}")
        if not self.is_running:
            return
        self._outcome = outcome
        self._phase = "ending"
        if outcome != "finished" and self._appended_run is not None:
            self.history.drop_run(self._appended_run)  # the earlier run is what stays shown
            self._n_shown = min(self._n_shown, len(self.history) + self.history.n_dropped)
        self.concluded.emit(outcome, detail)

    def end(self) -> str:
        """The run is over (the GUI showed all of it); returns the outcome (``"failed"`` when
        the worker never reported one)."""
        outcome = self._outcome or "failed"
        self._outcome = outcome
        self._phase = "idle"
        self.ended.emit(outcome)
        return outcome

    # ---- snapshots and frames ------------------------------------------------------------

    def record(self, snap: Snapshot) -> Frame | None:
        """Record a snapshot's arrays as timeline frames and report its progress.

        Returns the last frame added (``None`` when the snapshot has no η or map). Ignored
        unless a run is on.
        """
        if self._phase not in ("running", "cancelling"):
            return None
        label = self._label_prefix + snapshot_label(snap)
        frame = None
        if snap.eta is not None:
            frame = self.history.add_eta(snap.stage, label, snap.eta)
        if snap.p2p is not None:
            frame = self.history.add_map(snap.stage, label, snap.p2p)
        self.progress.emit(
            progress_fraction(snap, self.config), snap.stage, snapshot_detail(snap, label)
        )
        return frame

    def take_live_frame(self) -> int | None:
        """Index of the newest frame if frames arrived since the last call, else ``None``
        (the live display shows only the latest frame, at its own pace)."""
        n = len(self.history) + self.history.n_dropped
        if n == self._n_shown or not len(self.history):
            return None
        self._n_shown = n
        return len(self.history) - 1

    def reset(self) -> None:
        """Forget the recorded frames (the problem changed)."""
        self._replace_history(History())

    def set_history(self, history: History) -> None:
        """Replace the recorded frames (e.g. a run loaded from elsewhere)."""
        self._replace_history(history)

    def _replace_history(self, history: History) -> None:
        self.history = history
        self._position = 0
        self._n_shown = 0
        self.history_reset.emit()

    # ---- timeline ------------------------------------------------------------------------

    @property
    def position(self) -> int:
        """Index of the frame the timeline shows."""
        return self._position

    def clamp(self, index: int) -> int:
        """``index`` limited to the recorded frames (0 when there are none)."""
        return max(0, min(int(index), len(self.history) - 1))

    def set_position(self, index: int) -> int:
        """Move the timeline to frame ``index`` (clamped); returns the index."""
        index = self.clamp(index)
        if index != self._position:
            self._position = index
            self.position_changed.emit(index)
        return index

    def frame_text(self, index: int) -> str:
        """``"i / n · label"`` of frame ``index`` (1-based), as the timeline shows it."""
        n = len(self.history)
        return f"{index + 1} / {n} · {self.history[index].label}"
