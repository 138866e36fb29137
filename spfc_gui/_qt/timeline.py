"""Timeline bar: play/pause, a slider over the recorded frames, and the frame's label."""

from __future__ import annotations

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QSlider, QToolButton, QWidget

PLAY_INTERVAL_MS = 80
"""Replay speed: about 12 frames per second."""


class Timeline(QWidget):
    """Slider over ``count`` frames with play/pause.

    Signals
    -------
    frame_changed(int)
        The user (or playback) moved to a frame.
    """

    frame_changed = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.play_button = QToolButton(self)
        self.play_button.setText("▶")
        self.play_button.setToolTip("Play / pause the recorded iterations")
        self.play_button.setCheckable(True)
        self.play_button.toggled.connect(self._on_play_toggled)
        self.slider = QSlider(Qt.Orientation.Horizontal, self)
        self.slider.setRange(0, 0)
        self.slider.valueChanged.connect(self.frame_changed)
        self.label = QLabel("no run yet", self)
        self.label.setMinimumWidth(260)
        self._timer = QTimer(self)
        self._timer.setInterval(PLAY_INTERVAL_MS)
        self._timer.timeout.connect(self._advance)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(4, 0, 4, 0)
        layout.addWidget(self.play_button)
        layout.addWidget(self.slider, stretch=1)
        layout.addWidget(self.label)
        self.set_enabled(False)

    @property
    def count(self) -> int:
        return self.slider.maximum() + 1 if self.slider.isEnabled() else 0

    @property
    def index(self) -> int:
        return self.slider.value()

    @property
    def playing(self) -> bool:
        return self._timer.isActive()

    def set_enabled(self, enabled: bool) -> None:
        """Enable replay (after a run) or disable it (during a run / before any)."""
        if not enabled:
            self.pause()
        self.slider.setEnabled(enabled)
        self.play_button.setEnabled(enabled)

    def set_count(self, n: int, index: int | None = None, emit: bool = False) -> None:
        """Set the number of frames and move to ``index`` (last by default)."""
        self.slider.blockSignals(not emit)
        try:
            self.slider.setRange(0, max(n - 1, 0))
            self.slider.setValue(n - 1 if index is None else index)
        finally:
            self.slider.blockSignals(False)

    def set_index(self, index: int) -> None:
        """Move to a frame (emits :attr:`frame_changed` if it changes)."""
        self.slider.setValue(index)

    def play(self) -> None:
        """Start playback (from the start when at the end)."""
        self.play_button.setChecked(True)

    def pause(self) -> None:
        self.play_button.setChecked(False)

    def _on_play_toggled(self, on: bool) -> None:
        self.play_button.setText("⏸" if on else "▶")
        if on:
            if self.slider.value() >= self.slider.maximum():
                self.slider.setValue(0)
            self._timer.start()
        else:
            self._timer.stop()

    def _advance(self) -> None:
        if self.slider.value() >= self.slider.maximum():
            self.pause()
            return
        self.slider.setValue(self.slider.value() + 1)
