"""Exceptions and warnings raised by spfc_core."""

from __future__ import annotations

from pathlib import Path


class SPFCError(Exception):
    """Base class of all errors spfc_core raises on purpose."""


class InputError(SPFCError, ValueError):
    """Bad input: the message names the file (or argument) and the problem.

    Parameters
    ----------
    source : str or Path
        File path or argument name the problem is about.
    problem : str
        Human-readable description.
    """

    def __init__(self, source: str | Path, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")


class MeshError(InputError):
    """A mesh file or mesh arrays cannot be used."""


class GroundTruthError(InputError):
    """A ground-truth file cannot be read or does not fit its shapes."""


class Cancelled(SPFCError):
    """Raised by long computations when their cancel flag is set."""


class MeshWarning(UserWarning):
    """Something in a mesh was repaired or is unusual but usable."""
