"""The whole state of the app, as plain Python objects (no Qt): :class:`AppModel`.

It composes the models of :mod:`spfc_gui.components` and keeps them consistent: a new
problem forgets the run's frames and the pick, a result (or its loss) switches the inspection
modes on (or off). The Qt window observes it and calls it; a test can drive it with no
display at all.
"""

from __future__ import annotations

import numpy as np

from .display_mode import DisplayModel
from .hints import HintsModel
from .picks import PickModel
from .pins import PinsModel
from .problem import ProblemModel
from .run import RunModel


class AppModel:
    """Problem, run, pick and display state of one window.

    Parameters
    ----------
    problem : ProblemModel, optional
        The problem to start with (a new empty one by default).

    Attributes
    ----------
    problem : ProblemModel
    run : RunModel
    picks : PickModel
    pins : PinsModel
        The user's pins (session files store them as an (n, 3) array).
    display : DisplayModel
    region_hints : HintsModel
        The region hints the user brushes on the full shape.
    hints : (m, n_full) bool ndarray or None
        Region hints "part i is here" as session files store them (``region_hints``'s).
    hints_null : (n_full,) bool ndarray or None
        Region hints "no part here".
    unsaved : bool
        A result exists that no session file holds yet.
    """

    def __init__(self, problem: ProblemModel | None = None) -> None:
        self.problem = problem if problem is not None else ProblemModel()
        self.run = RunModel()
        self.picks = PickModel(self.problem)
        self.pins = PinsModel(self.problem)
        self.display = DisplayModel()
        self.region_hints = HintsModel(self.problem)
        self.unsaved = False
        self.problem.full_changed.connect(self._problem_changed)
        self.problem.parts_changed.connect(self._problem_changed)
        self.problem.result_changed.connect(self._result_changed)
        self.problem.gts_changed.connect(self._result_changed)
        self._result_changed()

    def _problem_changed(self, *_args) -> None:
        self.run.reset()
        self.picks.clear()
        self.pins.reset()
        self.region_hints.reset()  # they index the old shapes
        if self.display.only_part is not None and self.display.only_part >= self.problem.n_parts:
            self.display.set_only_part(None)

    @property
    def hints(self) -> np.ndarray | None:
        return self.region_hints.as_arrays()[0]

    @hints.setter
    def hints(self, here: np.ndarray | None) -> None:
        self.region_hints.restore(here, self.region_hints.as_arrays()[1])

    @property
    def hints_null(self) -> np.ndarray | None:
        return self.region_hints.as_arrays()[1]

    @hints_null.setter
    def hints_null(self, none: np.ndarray | None) -> None:
        self.region_hints.restore(self.region_hints.as_arrays()[0], none)

    def _result_changed(self, *_args) -> None:
        self.display.set_evaluated(self.problem.is_evaluated)
        self.unsaved = self.problem.result is not None

    def saved(self) -> None:
        """The state is in a session file now (saved or just opened)."""
        self.unsaved = False

    def can_change_problem(self) -> bool:
        """False while a run is on (its result would not belong to the new problem)."""
        return not self.run.is_running
