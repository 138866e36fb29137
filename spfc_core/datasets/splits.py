"""The evaluation regime: which benchmark problems are for development and which for testing.

* **Development split** (``"dev"``): SHREC'16 ``shape_1``, ``shape_2`` and every odd-numbered
  shape (3, 5, 7, ...) of every class, cuts and holes. Parameters are tuned here only.
* **Test split** (``"test"``): the even-numbered SHREC'16 shapes from 4 up (4, 6, 8, ...) of
  every class, and every FAUST_r problem. It is a final check, never a loop to tune on.

This module is the only place that defines the split; benchmarks, scripts and tests ask
:func:`split_of` or filter with :func:`select_split`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from ..errors import InputError

#: Values of ``--split``: the two splits and ``"all"`` (no filtering).
SPLITS = ("dev", "test", "all")

_SHREC = re.compile(r"^(?:cuts|holes)_[A-Za-z]+_shape_(\d+)(?:_|$)")
_FAUST = re.compile(r"^tr_reg_\d+(?:_|$)")


def shape_split(shape_index: int) -> str:
    """Split of the SHREC'16 partial ``shape_<shape_index>`` (of any class, cuts or holes).

    Returns
    -------
    str
        ``"dev"`` for 1, 2 and odd numbers, ``"test"`` for even numbers from 4 up.
    """
    k = int(shape_index)
    if k < 1:
        raise InputError("shape index", f"SHREC'16 shapes are numbered from 1, got {k}")
    return "dev" if k <= 2 or k % 2 == 1 else "test"


def split_of(problem: str | int) -> str:
    """Split (``"dev"`` or ``"test"``) of a benchmark problem.

    Parameters
    ----------
    problem : str or int
        A SHREC'16 shape index (``3``), a SHREC'16 partial name (``"cuts_cat_shape_3"``) or a
        problem name built from one (``"cuts_cat_shape_3_m3_s0"``), or a FAUST_r scan or
        problem name (``"tr_reg_001_to_tr_reg_010_m3_s0"``: always ``"test"``).

    Raises
    ------
    InputError
        A name that belongs to neither benchmark.
    """
    if isinstance(problem, int) and not isinstance(problem, bool):
        return shape_split(problem)
    name = str(problem)
    m = _SHREC.match(name)
    if m:
        return shape_split(int(m.group(1)))
    if _FAUST.match(name):
        return "test"
    raise InputError(
        name,
        "not a SHREC'16 partial ('cuts_cat_shape_3...') or FAUST_r ('tr_reg_001...') name; "
        "its split is unknown",
    )


def check_split(split: str) -> str:
    """``split`` if it is one of :data:`SPLITS`, else an :class:`InputError` naming them."""
    if split not in SPLITS:
        raise InputError("--split", f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    return split


def select_split(names: Iterable[str], split: str) -> list[str]:
    """The names of ``names`` in ``split`` (all of them for ``"all"``), order kept."""
    names = list(names)
    if check_split(split) == "all":
        return names
    return [n for n in names if split_of(n) == split]


__all__ = ["SPLITS", "check_split", "select_split", "shape_split", "split_of"]
