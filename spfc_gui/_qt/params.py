"""Parameters panel: the main solver and refinement settings, kept in ``QSettings``.

Defaults come from :class:`spfc_core.config.MatchConfig`; :meth:`ParametersPanel.config`
returns a full ``MatchConfig`` with the panel's values written into it (every other field keeps
its default, or the value of the base config given to the panel).
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass

from PySide6.QtCore import QSettings, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from spfc_core.config import MatchConfig

SETTINGS_ENV = "SPFC_GUI_SETTINGS"
"""Environment variable: path of an INI file used instead of the user's settings (tests)."""

REFINE_METHODS = ("regzoomout", "zoomout", "icp", "none")


def make_settings() -> QSettings:
    """The app's settings: ``$SPFC_GUI_SETTINGS`` (INI) if set, else the user's SPFC settings."""
    path = os.environ.get(SETTINGS_ENV)
    if path:
        return QSettings(path, QSettings.Format.IniFormat)
    return QSettings("SPFC", "spfc-gui")


@dataclass(frozen=True)
class Param:
    """One editable config field.

    Attributes
    ----------
    path : str
        Dotted attribute path in :class:`MatchConfig`, e.g. ``"solver.k"``.
    label : str
    kind : {"int", "float", "choice", "int_or_auto"}
    lo, hi : float
        Range of spin boxes.
    step : float
    decimals : int
    tip : str
    special : str
        Text an ``int`` spin box shows at its minimum (e.g. what 0 means), or "".
    """

    path: str
    label: str
    kind: str
    lo: float = 0
    hi: float = 1e6
    step: float = 1
    decimals: int = 3
    tip: str = ""
    special: str = ""


PARAMS: tuple[Param, ...] = (
    Param("solver.k", "k (eigenpairs)", "int", 10, 500, 10, tip="Laplacian eigenpairs per shape"),
    Param(
        "solver.hamiltonian.tau_factor",
        "τ factor",
        "float",
        0.1,
        100,
        0.5,
        2,
        "Hamiltonian step height τ = factor · λ_ref",
    ),
    Param("solver.data.alpha", "α (data)", "float", 0, 100, 0.01, 4, "Weight of the data term"),
    Param(
        "solver.gamma1",
        "γ₁ (R_part)",
        "float",
        0,
        1000,
        0.1,
        3,
        "Weight of the Hamiltonian part regulariser (0 disables it)",
    ),
    Param(
        "solver.segmentation.ms_weight",
        "γ₂ (Mumford–Shah)",
        "float",
        0,
        1000,
        0.1,
        3,
        "Weight of the Mumford–Shah segmentation term",
    ),
    Param("solver.max_outer", "Iterations", "int", 1, 100, 1, tip="Outer iterations of Alg. 1"),
    Param("refine.zoomout.k0", "ZoomOut start", "int", 2, 500, 1, tip="Initial part size"),
    Param(
        "refine.zoomout.k_end",
        "ZoomOut end",
        "int_or_auto",
        0,
        500,
        1,
        tip="Final part size (auto = estimated rank r)",
    ),
    Param("refine.method", "Refinement", "choice", tip="Point-map refinement method"),
    Param(
        "working_vertices",
        "Working vertices",
        "int",
        0,
        10_000_000,
        1000,
        tip="Large inputs: a full shape with more vertices is matched decimated to this many "
        "(parts to its density) and the results are carried back to every input vertex; "
        "0 = match at input resolution; otherwise at least 1000",
        special="input resolution",
    ),
)


def get_field(config: object, path: str) -> object:
    """Read a dotted attribute path."""
    for name in path.split("."):
        config = getattr(config, name)
    return config


def with_field(config: object, path: str, value: object) -> object:
    """Copy of a (possibly frozen) dataclass with a dotted attribute path replaced.

    Validation in ``__post_init__`` runs again (bad values raise ``InputError``).
    """
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(config, **{head: value})
    return dataclasses.replace(config, **{head: with_field(getattr(config, head), rest, value)})


class ParametersPanel(QWidget):
    """Form with one editor per :data:`PARAMS` entry and a reset-to-defaults button.

    Parameters
    ----------
    settings : QSettings
        Where values are kept (group ``params``).
    base : MatchConfig, optional
        Config whose other fields :meth:`config` keeps (e.g. from ``--config``); its values of
        the panel's fields are the defaults.
    use_stored : bool
        Start from the values kept in ``settings`` (True) or from ``base`` (False: an explicit
        ``--config`` wins over remembered values). Edits are stored either way.
    parent : QWidget, optional

    Signals
    -------
    changed()
        A value was edited.
    """

    changed = Signal()

    def __init__(
        self,
        settings: QSettings,
        base: MatchConfig | None = None,
        use_stored: bool = True,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self._settings = settings
        self._base = base if base is not None else MatchConfig()
        self.editors: dict[str, QWidget] = {}
        form = QFormLayout()
        for p in PARAMS:
            editor = self._make_editor(p)
            editor.setToolTip(p.tip)
            self.editors[p.path] = editor
            form.addRow(p.label, editor)
        self.reset_button = QPushButton("Reset to defaults", self)
        self.reset_button.clicked.connect(self.reset_defaults)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addLayout(form)
        layout.addWidget(self.reset_button)
        self._load(use_stored)
        for p in PARAMS:
            self._connect(self.editors[p.path])

    # ---- editors -------------------------------------------------------------------------

    def _make_editor(self, p: Param) -> QWidget:
        if p.kind == "choice":
            box = QComboBox(self)
            box.addItems(REFINE_METHODS)
            return box
        if p.kind == "float":
            spin = QDoubleSpinBox(self)
            spin.setDecimals(p.decimals)
        else:
            spin = QSpinBox(self)
            if p.kind == "int_or_auto":
                spin.setSpecialValueText("auto")
            elif p.special:
                spin.setSpecialValueText(p.special)
        spin.setRange(p.lo, p.hi)
        spin.setSingleStep(p.step)
        spin.setKeyboardTracking(False)
        return spin

    def _connect(self, editor: QWidget) -> None:
        if isinstance(editor, QComboBox):
            editor.currentTextChanged.connect(self._edited)
        else:
            editor.valueChanged.connect(self._edited)

    def _edited(self, *_args) -> None:
        self._save()
        self.changed.emit()

    def value(self, path: str) -> object:
        """The config value an editor stands for (``None`` for ``auto``)."""
        p = next(q for q in PARAMS if q.path == path)
        editor = self.editors[path]
        if p.kind == "choice":
            return editor.currentText()
        if p.kind == "int_or_auto":
            v = editor.value()
            return None if v == editor.minimum() else int(v)
        return int(editor.value()) if p.kind == "int" else float(editor.value())

    def set_value(self, path: str, value: object) -> None:
        """Show ``value`` (a config value) in the editor of ``path``."""
        p = next(q for q in PARAMS if q.path == path)
        editor = self.editors[path]
        if p.kind == "choice":
            editor.setCurrentText(str(value))
        elif p.kind == "int_or_auto":
            editor.setValue(editor.minimum() if value is None else int(value))
        else:
            editor.setValue(float(value) if p.kind == "float" else int(value))

    def set_config(self, config: MatchConfig) -> None:
        """Show ``config`` (e.g. an opened session's) and keep its other fields; its values
        become the defaults."""
        self._base = copy.deepcopy(config)
        for p in PARAMS:
            self._quiet_set(p.path, get_field(config, p.path))
        self._save()
        self.changed.emit()

    # ---- defaults and settings -----------------------------------------------------------

    def defaults(self) -> dict[str, object]:
        """Default of every field (from the base config)."""
        return {p.path: get_field(self._base, p.path) for p in PARAMS}

    def reset_defaults(self) -> None:
        """Show the defaults and store them."""
        for path, value in self.defaults().items():
            self._quiet_set(path, value)
        self._save()
        self.changed.emit()

    def _quiet_set(self, path: str, value: object) -> None:
        editor = self.editors[path]
        editor.blockSignals(True)
        try:
            self.set_value(path, value)
        finally:
            editor.blockSignals(False)

    def _load(self, use_stored: bool) -> None:
        for path, default in self.defaults().items():
            stored = self._settings.value(f"params/{path}") if use_stored else None
            self._quiet_set(path, default)
            if stored is None or stored == "":
                continue
            try:
                self._quiet_set(path, self._parse(path, stored))
            except (TypeError, ValueError):
                pass  # a bad stored value falls back to the default

    def _parse(self, path: str, stored: object) -> object:
        p = next(q for q in PARAMS if q.path == path)
        if p.kind == "choice":
            if str(stored) not in REFINE_METHODS:
                raise ValueError(stored)
            return str(stored)
        if p.kind == "int_or_auto":
            return None if str(stored) == "auto" else int(float(stored))
        return float(stored) if p.kind == "float" else int(float(stored))

    def _save(self) -> None:
        for p in PARAMS:
            v = self.value(p.path)
            self._settings.setValue(f"params/{p.path}", "auto" if v is None else v)

    def config(self) -> MatchConfig:
        """A copy of the base config with the panel's values.

        Raises
        ------
        spfc_core.InputError
            When a value is rejected by the config's validation.
        """
        cfg = copy.deepcopy(self._base)
        for p in PARAMS:
            cfg = with_field(cfg, p.path, self.value(p.path))
        return cfg
