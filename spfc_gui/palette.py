"""Colours of the GUI, in one place.

Parts get distinct, colour-blind-friendly colours (Okabe–Ito, then Tol's bright scheme); the
full shape is a neutral grey so that part colours stand out when a later issue paints matched
regions onto it. Colours are ``#rrggbb`` strings, accepted by pyvista and by Qt.
"""

from __future__ import annotations

FULL_COLOR = "#c8c8c8"
"""Surface colour of the full shape."""

BACKGROUND = "#2b2f36"
"""Background of every 3D view."""

TEXT_COLOR = "#e8e8e8"
"""Colour of text drawn inside 3D views."""

PART_COLORS: tuple[str, ...] = (
    "#e69f00",  # orange
    "#56b4e9",  # sky blue
    "#009e73",  # bluish green
    "#f0e442",  # yellow
    "#d55e00",  # vermillion
    "#cc79a7",  # reddish purple
    "#0072b2",  # blue
    "#aa3377",  # purple
    "#66ccee",  # cyan
    "#228833",  # green
    "#ccbb44",  # olive yellow
    "#ee6677",  # rose
)
"""Part colours in order; part ``i`` uses ``PART_COLORS[i % len(PART_COLORS)]``."""


def part_color(index: int) -> str:
    """Colour of part ``index`` (0-based), cycling through :data:`PART_COLORS`.

    Parameters
    ----------
    index : int
        Position of the part in the problem.

    Returns
    -------
    str
        ``#rrggbb`` colour.
    """
    if index < 0:
        raise ValueError(f"part index must be >= 0, got {index}")
    return PART_COLORS[index % len(PART_COLORS)]


def hex_to_rgb(color: str) -> tuple[float, float, float]:
    """Convert ``#rrggbb`` to an RGB triple in [0, 1]."""
    c = color.lstrip("#")
    if len(c) != 6:
        raise ValueError(f"expected a #rrggbb colour, got {color!r}")
    return tuple(int(c[i : i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]
