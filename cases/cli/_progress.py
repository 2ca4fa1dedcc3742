"""A progress bar with the remaining time on a terminal (tqdm, the optional extra
``forcestate[progress]``); nothing when stderr is piped, with ``--json``, or without tqdm."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def bar(desc: str, enabled: bool, unit: str = "step"
        ) -> Iterator[Callable[[int, int], None] | None]:
    """A ``progress(done, total)`` callback drawing a bar, or None where none is drawn.

    Parameters
    ----------
    desc : str   label of the bar
    enabled : bool   False: no bar (``--json``)
    unit : str   what is counted
    """
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    try:
        from tqdm import tqdm
    except ImportError:
        yield None
        return
    with tqdm(desc=desc, unit=unit, unit_scale=True, leave=False, file=sys.stderr,
              dynamic_ncols=True) as pb:
        def update(done: int, total: int) -> None:
            if pb.total != total:
                pb.reset(total=total)
            pb.update(done - pb.n)
        yield update
