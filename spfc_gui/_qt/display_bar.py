"""The bar under the views: the timeline, and the controls of the
:class:`~spfc_gui.components.DisplayModel` (display mode, transfer, part filter, linked cameras).

The controls and the model stay in step both ways: a control sets the model, and a change of
the model (from a menu, a script or a session) moves the control, without a loop.
"""

from __future__ import annotations

from collections.abc import Sequence

from PySide6.QtWidgets import QCheckBox, QComboBox, QSizePolicy, QToolBar, QWidget

from ..components.display_mode import INSPECTION_OVERLAYS, OVERLAY_TEXT, DisplayModel
from .timeline import Timeline

TRANSFER_TEXT = {"colour": "Colour transfer", "texture": "Texture transfer"}


class DisplayBar(QToolBar):
    """Timeline and display controls, bound to ``display``.

    Parameters
    ----------
    display : DisplayModel
    parent : QWidget, optional
    """

    def __init__(self, display: DisplayModel, parent: QWidget | None = None) -> None:
        super().__init__("Timeline", parent)
        self.setObjectName("timeline")
        self.setMovable(False)
        self.display = display
        self.timeline = Timeline(self)
        self.overlay_box = QComboBox(self)
        for key, text in OVERLAY_TEXT.items():
            self.overlay_box.addItem(text, key)
        self.overlay_box.currentIndexChanged.connect(
            lambda _i: display.set_overlay(self.overlay_box.currentData())
        )
        self.transfer_box = QComboBox(self)
        for key, text in TRANSFER_TEXT.items():
            self.transfer_box.addItem(text, key)
        self.transfer_box.setToolTip("What ZoomOut frames show: colour field or texture")
        self.transfer_box.currentIndexChanged.connect(
            lambda _i: display.set_transfer(self.transfer_box.currentData())
        )
        self.part_filter = QComboBox(self)
        self.part_filter.setToolTip("TP / FP / FN of all parts or of one part")
        self.part_filter.currentIndexChanged.connect(
            lambda _i: display.set_only_part(self.part_filter.currentData())
        )
        self.link_box = QCheckBox("Link cameras", self)
        self.link_box.toggled.connect(display.set_cameras_linked)
        self.addWidget(self.timeline)
        for w in (self.overlay_box, self.transfer_box, self.part_filter, self.link_box):
            self.addSeparator()
            self.addWidget(w)
        self.timeline.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)
        self.set_parts([])
        display.changed.connect(self._sync)
        for name in ("overlay", "transfer", "cameras_linked", "evaluated"):
            self._sync(name)

    def set_parts(self, names: Sequence[str]) -> None:
        """Fill the part filter: "All parts", then one entry per part."""
        self.part_filter.blockSignals(True)
        self.part_filter.clear()
        self.part_filter.addItem("All parts", None)
        for i, name in enumerate(names):
            self.part_filter.addItem(name, i)
        self.part_filter.setCurrentIndex(max(self.part_filter.findData(self.display.only_part), 0))
        self.part_filter.blockSignals(False)

    def detach(self) -> None:
        """Stop following the model (the window closes)."""
        self.display.changed.disconnect(self._sync)

    def _sync(self, name: str) -> None:
        d = self.display
        if name == "overlay":
            _select(self.overlay_box, self.overlay_box.findData(d.overlay))
        elif name == "transfer":
            _select(self.transfer_box, self.transfer_box.findData(d.transfer))
        elif name == "only_part":
            _select(self.part_filter, max(self.part_filter.findData(d.only_part), 0))
        elif name == "cameras_linked":
            self.link_box.blockSignals(True)
            self.link_box.setChecked(d.cameras_linked)
            self.link_box.blockSignals(False)
        elif name == "evaluated":
            for key in INSPECTION_OVERLAYS:
                self.overlay_box.model().item(self.overlay_box.findData(key)).setEnabled(
                    d.evaluated
                )


def _select(box: QComboBox, index: int) -> None:
    box.blockSignals(True)
    box.setCurrentIndex(index)
    box.blockSignals(False)
