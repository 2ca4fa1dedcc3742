"""Command-line number arguments, parsed with errors that name the flag and the bad text.

Examples
--------
>>> number("--t-end", "2.5", positive=True)
2.5
>>> number("--step", None) is None
True
"""

from __future__ import annotations

import math

from joints.errors import InputError


def number(flag: str, text: str | None, *, positive: bool = False, nonnegative: bool = False,
           unit: str = "") -> float | None:
    """Parse an optional finite number given as ``flag`` on the command line.

    Parameters
    ----------
    flag : str   the option, e.g. ``"--t-end"``, named in errors
    text : str or None   the text given (None: the option was not given; returns None)
    positive, nonnegative : bool   require ``> 0`` or ``>= 0``
    unit : str   unit named in errors, e.g. ``"m"``

    Raises
    ------
    InputError
        When the text is not a finite number or breaks the sign requirement.
    """
    if text is None:
        return None
    u = f" {unit}" if unit else ""
    try:
        val = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{flag} must be a number{f' [{unit}]' if unit else ''}, got {text!r}") from None
    if not math.isfinite(val):
        raise InputError(f"{flag} must be finite, got {text!r}")
    if positive and not val > 0.0:
        raise InputError(f"{flag} must be > 0{u}, got {text!r}")
    if nonnegative and not val >= 0.0:
        raise InputError(f"{flag} must be >= 0{u}, got {text!r}")
    return val
