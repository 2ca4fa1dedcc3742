"""Checks of numeric arguments: errors name the function, the argument and the bad value.

(:mod:`cases.cli.args` parses command-line *text*; this checks values passed in Python, where
a string or a bool is a mistake, not something to parse.)

Examples
--------
>>> number("Flexure", "k", 9553)
9553.0
>>> number("Flexure", "k", -1.0, positive=True)
Traceback (most recent call last):
...
joints.errors.InputError: Flexure: k must be > 0, got -1.0
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from joints.errors import InputError


def number(owner: str, name: str, value: Any, *, positive: bool = False,
           nonnegative: bool = False) -> float:
    """``value`` as a finite float, or an :class:`~joints.errors.InputError` (a ValueError).

    Parameters
    ----------
    owner : str   the function or class checking, e.g. ``"run_rig"``, named in errors
    name : str    the argument, e.g. ``"fs"``, named in errors
    value : int or float (Python or numpy; not bool)   [unit of the argument]
    positive, nonnegative : bool   require ``> 0`` or ``>= 0``

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    InputError
        ``"{owner}: {name} must be a number / finite / > 0 / >= 0, got {value!r}"``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{owner}: {name} must be a number, got {value!r}")
    val = float(value)
    if not math.isfinite(val):
        raise InputError(f"{owner}: {name} must be finite, got {value!r}")
    if positive and val <= 0.0:
        raise InputError(f"{owner}: {name} must be > 0, got {value!r}")
    if nonnegative and val < 0.0:
        raise InputError(f"{owner}: {name} must be >= 0, got {value!r}")
    return val


def positive(name: str, value: Any, unit: str = "") -> float:
    """``value`` as a finite float > 0, or an :class:`~joints.errors.InputError` naming ``name``.

    Parameters
    ----------
    name : str    what the value is, e.g. ``"mass"``, named in errors
    value : number (not bool)   [unit]
    unit : str    unit shown in the message, e.g. ``"kg"``

    Raises
    ------
    InputError
        ``"{name} must be a number [unit], got ..."`` or ``"... must be finite and > 0 [unit] ..."``.
    """
    u = f" [{unit}]" if unit else ""
    if isinstance(value, bool):
        raise InputError(f"{name} must be a number{u}, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number{u}, got {value!r}") from None
    if not (math.isfinite(out) and out > 0):
        raise InputError(f"{name} must be finite and > 0{u}, got {value!r}")
    return out
