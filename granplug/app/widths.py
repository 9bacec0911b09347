"""Figure widths without matplotlib: a number of inches, a length with its unit, or a journal
column's name, in inches (:func:`inches`). The picture options of the observers are checked
with these when a scenario is read, so that a run whose pictures are drawn in the painter
process (:mod:`granplug.app.painter`) never imports matplotlib itself;
:mod:`granplug.app.pictures` re-exports them."""

from __future__ import annotations

import math
import re
from typing import Any

WIDTHS = {"single": 3.4, "onehalf": 5.5, "double": 7.0}
"""Named figure widths, inches: a journal's single column (3.4 in, 8.6 cm), one and a half
columns (5.5 in, 14 cm) and the full page width of two columns (7.0 in, 17.8 cm)."""

_UNITS = {"in": 1.0, "cm": 1.0 / 2.54, "mm": 1.0 / 25.4, "pt": 1.0 / 72.0}

Width = float | int | str
"""A figure width: a number of inches, a string with a unit (``"8.6cm"``, ``"86 mm"``,
``"3.4in"``, ``"246pt"``) or a name of :data:`WIDTHS` (``"single"``, ``"onehalf"``,
``"double"``)."""


def inches(width: Width) -> float:
    """``width`` (see :data:`Width`) in inches; a ValueError for a width that is not positive
    and finite or a string that is neither a preset nor a number with a unit."""
    if isinstance(width, bool):
        raise ValueError(f"a figure width is a number or a string, not {width!r}")
    if isinstance(width, int | float):
        value = float(width)
    elif isinstance(width, str):
        key = width.strip().lower()
        if key in WIDTHS:
            return WIDTHS[key]
        m = re.fullmatch(r"([0-9]*\.?[0-9]+(?:e[-+]?[0-9]+)?)\s*(in|cm|mm|pt)?", key)
        if m is None:
            raise ValueError(
                f"figure width {width!r}: expected inches, a number with a unit "
                f"(in, cm, mm, pt) such as '8.6cm', or one of {', '.join(WIDTHS)}"
            )
        value = float(m.group(1)) * _UNITS[m.group(2) or "in"]
    else:
        raise ValueError(f"a figure width is a number or a string, not {width!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"figure width {width!r} is not a positive length")
    return value


def width_ok(width: Any) -> bool:
    """Whether ``width`` is a valid :data:`Width` (an observer option's check)."""
    try:
        inches(width)
    except ValueError:
        return False
    return True
