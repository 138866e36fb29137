"""Small CSV tables with an exact header (the pins and hints files).

Blank lines and lines starting with ``#`` are skipped; every message names the file and, for a
row, its line number in the file.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError


def read_csv_table(
    path: str | Path, columns: Sequence[str], error: type[InputError], what: str
) -> list[tuple[int, list[str]]]:
    """The data rows of a CSV file whose header is exactly ``columns``.

    Parameters
    ----------
    path : str or Path
    columns : sequence of str
        The header's column names, in order (matched case-insensitively).
    error : InputError subclass
        Raised for every problem, with ``source = str(path)``.
    what : str
        What the file holds, for the messages ("pins", "hints").

    Returns
    -------
    list of (int, list of str)
        ``(line number in the file, values)`` of every data row (possibly none); each row has
        exactly ``len(columns)`` values.

    Raises
    ------
    InputError
        Of type ``error``: a missing or unreadable file, no header, a wrong header, a
        malformed line or a row with another number of values.
    """
    source = str(path)
    header_text = ",".join(columns)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(source, f"{what} file not found") from None
    except UnicodeDecodeError:
        raise error(source, "not a text (UTF-8) CSV file") from None
    except OSError as exc:
        raise error(source, f"cannot read the {what} file: {exc.strerror or exc}") from None
    lines = [
        (n, line)
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise error(source, f"empty {what} file; expected the header {header_text}")
    try:
        rows = list(csv.reader([line for _, line in lines]))
    except csv.Error as exc:
        raise error(source, f"malformed CSV: {exc}") from None
    if [h.strip().lower() for h in rows[0]] != list(columns):
        raise error(
            source,
            f"line {lines[0][0]}: the header must be exactly {header_text}, "
            f"got {','.join(rows[0])!r}",
        )
    table = []
    for (n, _), row in zip(lines[1:], rows[1:], strict=True):
        if len(row) != len(columns):
            raise error(
                source,
                f"line {n}: expected {len(columns)} values ({header_text}), got {len(row)}",
            )
        table.append((n, row))
    return table


def as_index(value: Any, what: str, source: str, where: str, error: type[InputError]) -> int:
    """A 0-based integer index from a CSV cell or a Python value (``bool`` refused).

    Raises
    ------
    InputError
        Of type ``error``, naming ``source``, ``where`` (e.g. "line 3") and ``what``.
    """
    if isinstance(value, bool):
        raise error(source, f"{where}: {what} must be an index, got {value!r}")
    if isinstance(value, (int, np.integer)):
        return int(value)
    text = str(value).strip()
    try:
        return int(text)
    except ValueError:
        raise error(
            source, f"{where}: {what} must be a 0-based integer index, got {text!r}"
        ) from None
