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


#: distinct short lengths that push every long transform out of scipy.fft's plan caches
_PLAN_EVICTION = 32


def release_fft_plans() -> None:
    """Let go of the plans scipy.fft keeps for the last transform lengths it ran.

    pocketfft caches a plan, with its twiddle factors, for each of the last few lengths of
    each kind of transform: about 8 bytes per sample for every distinct long length, held
    after the arrays are gone (measured: 80 MB of resident memory left by one ``rfft`` of
    10^7 samples, 640 MB by one of 9,999,930, 1.3 GB by a type-1 ``dct`` of 10^7).  A few
    dozen transforms of short distinct lengths of each kind push them out (about 50 ms);
    the next long transform plans again (tens of ms at 10^7 samples).  The pipeline calls
    this between its steps.
    """
    import numpy as np
    from scipy import fft

    for k in range(2, 2 + _PLAN_EVICTION):
        for ones in (np.ones(k), np.ones(k, np.float32)):   # the plans per precision
            fft.irfft(fft.rfft(ones), n=k)
            fft.ifft(fft.fft(ones.astype(np.result_type(ones, np.complex64))))
            for kind in (1, 2, 4):         # the DCT and DST plans: types 1, 2-3 and 4
                fft.dct(ones, type=kind)
            fft.dst(ones, type=1)
