"""What the views show: display mode, transfer, part filter, linked cameras (no Qt).

The inspection modes (TP / FP / FN and the error heat map) need an evaluated result;
:meth:`DisplayModel.set_evaluated` turns them on and off, and falls back to the timeline when
they go away. The state is plain data (:meth:`DisplayModel.to_dict`), for session files.
"""

from __future__ import annotations

from typing import Any

from .events import Event

OVERLAYS = ("timeline", "tpfpfn", "error")
"""Display modes: the run's frames, TP / FP / FN on the full shape, geodesic error on parts."""

INSPECTION_OVERLAYS = ("tpfpfn", "error")
"""Modes that need an evaluated result."""

TRANSFERS = ("colour", "texture")
"""What map frames show: a colour field or a texture pulled back to the parts."""

OVERLAY_TEXT = {
    "timeline": "Timeline (η / transfer)",
    "tpfpfn": "TP / FP / FN",
    "error": "Geodesic error",
}


class DisplayModel:
    """The views' display settings.

    Events
    ------
    changed(name)
        ``"overlay"``, ``"transfer"``, ``"only_part"``, ``"cameras_linked"`` or
        ``"evaluated"``, after that attribute changed.
    """

    def __init__(self) -> None:
        self.changed = Event("display.changed")
        self._overlay = "timeline"
        self._transfer = "colour"
        self._only_part: int | None = None
        self._cameras_linked = True
        self._evaluated = False

    @property
    def overlay(self) -> str:
        """One of :data:`OVERLAYS`."""
        return self._overlay

    @property
    def transfer(self) -> str:
        """One of :data:`TRANSFERS`."""
        return self._transfer

    @property
    def only_part(self) -> int | None:
        """TP / FP / FN of this part only (``None``: all parts)."""
        return self._only_part

    @property
    def cameras_linked(self) -> bool:
        """All views turn together."""
        return self._cameras_linked

    @property
    def evaluated(self) -> bool:
        """An evaluated result exists: the inspection modes are available."""
        return self._evaluated

    def available(self, overlay: str) -> bool:
        """Whether ``overlay`` can be shown now."""
        return overlay not in INSPECTION_OVERLAYS or self._evaluated

    def set_overlay(self, overlay: str) -> None:
        """Switch the display mode (any of :data:`OVERLAYS`; the inspection modes show
        nothing new until a result is evaluated)."""
        if overlay not in OVERLAYS:
            raise ValueError(f"display mode must be one of {OVERLAYS}, got {overlay!r}")
        self._set("overlay", overlay)

    def set_transfer(self, transfer: str) -> None:
        """``"colour"`` or ``"texture"``."""
        if transfer not in TRANSFERS:
            raise ValueError(f"transfer must be one of {TRANSFERS}, got {transfer!r}")
        self._set("transfer", transfer)

    def set_only_part(self, part: int | None) -> None:
        """Restrict TP / FP / FN to one part (``None``: all)."""
        self._set("only_part", None if part is None else int(part))

    def set_cameras_linked(self, linked: bool) -> None:
        self._set("cameras_linked", bool(linked))

    def set_evaluated(self, evaluated: bool) -> None:
        """Make the inspection modes available or not (back to the timeline when not)."""
        self._set("evaluated", bool(evaluated))
        if not self._evaluated and self._overlay in INSPECTION_OVERLAYS:
            self.set_overlay("timeline")

    def _set(self, name: str, value: Any) -> None:
        if getattr(self, f"_{name}") == value:
            return
        setattr(self, f"_{name}", value)
        self.changed.emit(name)

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain data (JSON-able)."""
        return {
            "overlay": self._overlay,
            "transfer": self._transfer,
            "only_part": self._only_part,
            "cameras_linked": self._cameras_linked,
        }

    def update_from(self, state: dict[str, Any]) -> None:
        """Apply settings of :meth:`to_dict` (unknown keys are an error; missing ones stay)."""
        unknown = set(state) - {"overlay", "transfer", "only_part", "cameras_linked"}
        if unknown:
            raise ValueError(f"unknown display settings: {sorted(unknown)}")
        if "transfer" in state:
            self.set_transfer(state["transfer"])
        if "only_part" in state:
            self.set_only_part(state["only_part"])
        if "cameras_linked" in state:
            self.set_cameras_linked(state["cameras_linked"])
        if "overlay" in state:
            self.set_overlay(state["overlay"])
