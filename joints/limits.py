"""Memory limits: a request is estimated before it runs, and refused beyond half the memory.

The budget is half the machine's physical memory (or of a container's limit where one is
set); a request that would need more is refused with an :class:`~joints.errors.InputError`
that gives both numbers, instead of running out of memory half way through its outputs.

Examples
--------
>>> check_memory(1024, "a small request")
>>> memory_budget() > 0
True
"""

from __future__ import annotations

import os

from joints.errors import InputError


def _physical() -> int:
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        total = 8 << 30
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            text = fh.read().strip()
        if text.isdigit():
            total = min(total, int(text))
    except OSError:
        pass
    return int(total)


def memory_budget() -> int:
    """The most memory one request may use [bytes]: half the machine's (or container's)."""
    return _physical() // 2


def gib(nbytes: float) -> str:
    """A byte count in words: ``"3.2 GiB"``, ``"12 MiB"``."""
    if nbytes >= 1 << 30:
        return f"{nbytes / (1 << 30):.3g} GiB"
    return f"{nbytes / (1 << 20):.3g} MiB"


def check_memory(nbytes: float, what: str, hint: str = "") -> None:
    """Refuse a request needing more than :func:`memory_budget`.

    Parameters
    ----------
    nbytes : float  [bytes]   estimated need
    what : str   the request, e.g. ``"--t-end 1e7 s at dt 1e-4 s (1e11 steps)"``
    hint : str   what to change, appended to the message

    Raises
    ------
    InputError
        With the estimate and the budget.
    """
    budget = memory_budget()
    if not nbytes <= budget:  # also refuses NaN
        more = f"; {hint}" if hint else ""
        raise InputError(f"{what} needs about {gib(nbytes)} of memory, more than the "
                         f"{gib(budget)} allowed (half of this machine's {gib(_physical())})"
                         f"{more}")
