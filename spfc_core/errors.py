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


class ConfigError(InputError):
    """A configuration value is not allowed.

    The message reads ``"ZoomOutConfig.step: must be an integer >= 1, got 0"`` for a config
    built in code, ``"bad.toml: refine.zoomout.step: must be ..."`` for one read from a file.

    Parameters
    ----------
    key : str
        Dotted path of the field below ``owner`` (``"zoomout.step"``), or below the file's root.
    reason : str
        What is wrong and what is allowed (``"must be an integer >= 1, got 0"``).
    owner : str
        Class name of the config the key belongs to (configs built in code).
    source : str or Path, optional
        The config file the value was read from.
    """

    def __init__(self, key: str, reason: str, owner: str = "", source: str | Path | None = None):
        self.key = key
        self.reason = reason
        self.owner = owner
        if source is None:
            super().__init__(f"{owner}.{key}" if owner else key, reason)
        else:
            super().__init__(source, f"{key}: {reason}")


class MeshError(InputError):
    """A mesh file or mesh arrays cannot be used."""


class GroundTruthError(InputError):
    """A ground-truth file cannot be read or does not fit its shapes."""


class Cancelled(SPFCError):
    """Raised by long computations when their cancel flag is set."""


class MeshWarning(UserWarning):
    """Something in a mesh was repaired or is unusual but usable."""
