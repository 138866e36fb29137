"""Checked configuration dataclasses: a table of rules per class, checked on construction.

Every stage config (``ZoomOutConfig``, ``SolverConfig``, ...) derives from
:class:`CheckedConfig` and lists one :class:`Rule` per field in ``RULES``. A bad value raises
:class:`~spfc_core.errors.ConfigError` naming the field and the allowed values
(``ZoomOutConfig.step: must be an integer >= 1, got 0``) when the object is built, so that a
bad config fails before any mesh is read or any solver runs, not halfway through a match.
:func:`spfc_core.config.MatchConfig.from_dict` reports the same error with the dotted key and
the file (``bad.toml: refine.zoomout.step: must be ...``).

Values are normalised while checked: numpy scalars become Python ``int``/``float``/``bool``,
lists of numbers become tuples, so configs compare, hash and serialise the same way whatever
built them.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import ConfigError

__all__ = [
    "CheckedConfig",
    "Rule",
    "choice",
    "flag",
    "integer",
    "integers",
    "nested",
    "optional",
    "real",
    "reals",
    "zero_or_integer",
]


def _same(value: Any) -> Any:
    return value


@dataclass(frozen=True)
class Rule:
    """What one field accepts.

    Attributes
    ----------
    text : str
        The allowed values in words, completing "must be ..." (``"an integer >= 1"``).
    accepts : callable
        ``accepts(value) -> bool``.
    convert : callable
        Applied to accepted values (e.g. ``numpy.int64`` → ``int``).
    config : type or None
        For a nested config: its class (used to read nested tables from files).
    """

    text: str
    accepts: Callable[[Any], bool]
    convert: Callable[[Any], Any] = _same
    config: type | None = None


def _is_int(value: Any) -> bool:
    return not isinstance(value, bool | np.bool_) and isinstance(
        value, numbers.Integral | np.integer
    )


def _is_real(value: Any) -> bool:
    """A finite real number (Python or numpy), not a bool or a string."""
    if isinstance(value, bool | np.bool_ | str | bytes) or not isinstance(
        value, numbers.Real | np.number
    ):
        return False
    return bool(np.isfinite(float(value)))


def _bound_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return ""


def _in_bounds(x: float, lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> bool:
    if lo is not None and (x <= lo if lo_open else x < lo):
        return False
    return not (hi is not None and (x >= hi if hi_open else x > hi))


def integer(lo: int | None = None, hi: int | None = None) -> Rule:
    """An integer (numpy integers too, not bools or integral floats) in ``[lo, hi]``."""
    bound = _bound_text(lo, hi, False, False)
    return Rule(
        f"an integer {bound}".rstrip(),
        lambda v: _is_int(v) and _in_bounds(int(v), lo, hi, False, False),
        int,
    )


def zero_or_integer(lo: int, zero_means: str) -> Rule:
    """``0`` (which switches something off) or an integer ``>= lo``."""
    return Rule(
        f"0 ({zero_means}) or an integer >= {lo}",
        lambda v: _is_int(v) and (int(v) == 0 or int(v) >= lo),
        int,
    )


def real(
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Rule:
    """A finite real number (ints accepted, stored as float) within the given bounds."""
    bound = _bound_text(lo, hi, lo_open, hi_open)
    text = f"a number {bound}" if lo is not None and hi is not None else f"a finite number {bound}"
    return Rule(
        text.rstrip(),
        lambda v: _is_real(v) and _in_bounds(float(v), lo, hi, lo_open, hi_open),
        float,
    )


def flag() -> Rule:
    """``True`` or ``False`` (numpy bools too; not 0/1 or strings)."""
    return Rule("true or false", lambda v: isinstance(v, bool | np.bool_), bool)


def choice(*values: str) -> Rule:
    """One of the given strings."""
    quoted = [repr(v) for v in values]
    text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return Rule(text, lambda v: isinstance(v, str) and v in values)


def optional(rule: Rule, meaning: str = "") -> Rule:
    """``rule`` or ``None`` (``null`` in JSON; leave the key out of TOML for the default)."""
    extra = f" ({meaning})" if meaning else ""
    return Rule(
        f"{rule.text} or None{extra}",
        lambda v: v is None or rule.accepts(v),
        lambda v: None if v is None else rule.convert(v),
    )


def integers(lo: int, allow_empty: bool = False) -> Rule:
    """A non-empty (or, with ``allow_empty``, any) list or tuple of integers ``>= lo``,
    stored as a tuple."""
    return Rule(
        f"a list of integers >= {lo}" if allow_empty else f"a non-empty list of integers >= {lo}",
        lambda v: (
            isinstance(v, list | tuple)
            and (allow_empty or bool(v))
            and all(_is_int(x) and x >= lo for x in v)
        ),
        lambda v: tuple(int(x) for x in v),
    )


def reals(lo: float, lo_open: bool = True) -> Rule:
    """A non-empty list (or tuple) of finite numbers above ``lo``, stored as a tuple."""
    op = ">" if lo_open else ">="
    return Rule(
        f"a non-empty list of finite numbers {op} {lo:g}",
        lambda v: (
            isinstance(v, list | tuple)
            and bool(v)
            and all(_is_real(x) and _in_bounds(float(x), lo, None, lo_open, False) for x in v)
        ),
        lambda v: tuple(float(x) for x in v),
    )


def nested(cls: type) -> Rule:
    """A nested config of class ``cls`` (a table in a TOML/JSON file)."""
    return Rule(f"a {cls.__name__}", lambda v: isinstance(v, cls), config=cls)


class CheckedConfig:
    """Mixin of config dataclasses: every field is checked against ``RULES`` on construction.

    Subclasses set ``RULES`` (one :class:`Rule` per field; a test checks none is missing) and
    may override :meth:`check_combination` for rules that involve several fields.
    :meth:`check` re-runs the checks (after fields were assigned), nested configs included.
    """

    RULES: ClassVar[Mapping[str, Rule]] = {}

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Check (and normalise) every field.

        Raises
        ------
        ConfigError
            For the first bad field; its ``key`` is the dotted path below this config
            (``"zoomout.step"`` for a bad step of a ``RefineConfig``'s ZoomOut).
        """
        owner = type(self).__name__
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            rule = self.RULES[f.name]
            value = getattr(self, f.name)
            if not rule.accepts(value):
                raise ConfigError(f.name, f"must be {rule.text}, got {value!r}", owner)
            if isinstance(value, CheckedConfig):
                try:
                    value.check()
                except ConfigError as exc:
                    raise ConfigError(f"{f.name}.{exc.key}", exc.reason, owner) from None
            else:
                # frozen dataclasses too: the value is the same, only its type is normalised
                object.__setattr__(self, f.name, rule.convert(value))
        self.check_combination()

    def check_combination(self) -> None:
        """Rules across fields; raise :meth:`bad` for the field to change."""

    def bad(self, name: str, reason: str) -> ConfigError:
        """The :class:`ConfigError` of field ``name`` of this config."""
        return ConfigError(name, reason, type(self).__name__)
