"""Running a sweep's evaluations through Dask: the local scheduler, or a dask.distributed cluster.

Each evaluation is independent.  They are handed out in chunks (a modal analysis takes
milliseconds, a scheduler a fraction of one per task), each chunk a task that returns, per
evaluation, its outputs or the message of its failure -- a failed point never fails the
task.  Where they run:

* no address: Dask's local scheduler, with no set-up -- ``workers`` processes (the
  default; every analysis is partly Python) or threads (``local="threads"``: the compiled
  time integration releases the GIL), or in this process for one worker;
* an address (``--scheduler`` or the ``FORCESTATE_SCHEDULER`` environment variable): an
  existing ``dask.distributed`` scheduler, through a ``Client``.

The draws and the split into chunks are made here, before anything is handed out, so the
same sweep gives the same table wherever it runs.
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from joints.errors import ForcestateError, InputError
from structure.boom import Boom
from structure.sweep import analyses
from structure.sweep.grid import Task, draws, point_boom, point_options, tasks
from structure.sweep.spec import SweepSpec
from structure.uncertainty.params import BoomParameters

ENV_SCHEDULER = "FORCESTATE_SCHEDULER"
LOCAL = ("processes", "threads")
#: evaluations per task at most, and tasks per worker at least (load balance)
MAX_CHUNK = 25
TASKS_PER_WORKER = 16


@dataclass(frozen=True, eq=False)
class Job:
    """What every task needs: the boom, the analysis and its options, the draws."""

    boom: Boom
    analysis: str
    options: dict[str, Any]
    params: BoomParameters
    thetas: np.ndarray | None


@dataclass(frozen=True)
class Outcome:
    """One evaluation's outputs, or its failure's message."""

    task: Task
    outputs: dict[str, float] | None
    message: str = ""


def run_chunk(job: Job, chunk: Sequence[Task]) -> list[Outcome]:
    """Evaluate a chunk of tasks (what a worker runs)."""
    out = []
    for t in chunk:
        vals = dict(t.values)
        theta = None if t.sample is None or job.thetas is None else job.thetas[t.sample]
        try:
            b = point_boom(job.boom, job.params, vals, theta)
            res = analyses.evaluate(b, job.analysis, point_options(job.options, vals))
            out.append(Outcome(t, {k: float(v) for k, v in res.items()}))
        except (ForcestateError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out.append(Outcome(t, None, f"{type(exc).__name__}: {exc}".splitlines()[0]))
    return out


def scheduler_address(given: str | None) -> str | None:
    """The scheduler address: the one given, else ``$FORCESTATE_SCHEDULER``, else None."""
    return given or os.environ.get(ENV_SCHEDULER) or None


def connect(address: str, timeout: float = 10.0) -> Any:
    """A ``dask.distributed`` Client on an existing scheduler.

    Raises
    ------
    InputError
        When the scheduler cannot be reached within ``timeout`` [s] (naming the address).
    """
    try:
        from distributed import Client
    except ImportError:
        raise InputError("a scheduler address needs dask.distributed (pip install "
                         "'dask[distributed]')") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"scheduler {address!r} cannot be reached within {timeout:g} s "
                         f"({first})") from None


def _n_chunks(n: int, workers: int) -> int:
    return max(1, min(n, max(TASKS_PER_WORKER * workers, math.ceil(n / MAX_CHUNK))))


def split(items: Sequence[Any], workers: int) -> list[list[Any]]:
    """Consecutive chunks of about equal size for ``workers`` workers."""
    k = _n_chunks(len(items), workers)
    bounds = np.linspace(0, len(items), k + 1).round().astype(int)
    return [list(items[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def dask_map(fn: Callable[[Any], Any], items: Sequence[Any], *, client: Any = None,
             workers: int | None = None, local: str = "processes",
             progress: bool = False) -> list[Any]:
    """``[fn(x) for x in items]`` through Dask (module notes); order kept.

    Parameters
    ----------
    fn : callable   picklable (module-level, or a ``functools.partial`` of one)
    items : sequence
    client : distributed.Client, optional   run on that cluster (else the local scheduler)
    workers : int, optional   local workers (default the CPU count)
    local : str   "processes" or "threads"
    progress : bool   a progress bar with the elapsed time on stderr
    """
    if not items:
        return []
    if client is not None:
        futures = client.map(fn, list(items), pure=False)
        if progress:
            from distributed import as_completed

            t0, n = time.perf_counter(), len(futures)
            for i, _ in enumerate(as_completed(futures), start=1):
                el = time.perf_counter() - t0
                print(f"\r[{'#' * (40 * i // n):<40}] | {100 * i // n}% | {el:.1f} s elapsed, "
                      f"ETA {el * (n - i) / i:.1f} s  ", end="", file=sys.stderr, flush=True)
            print(file=sys.stderr)
        return list(client.gather(futures))
    import dask

    if local not in LOCAL:
        raise InputError(f"local scheduler must be one of {LOCAL}, got {local!r}")
    n = workers or os.cpu_count() or 1
    delayed = [dask.delayed(fn, pure=False)(x) for x in items]
    kw: dict[str, Any] = {"scheduler": "sync"} if n == 1 else {"scheduler": local, "num_workers": n}
    if n > 1 and local == "processes":
        # the items are chunks already: Dask's process pool would batch six of them per
        # submission (its default), which leaves one worker idle while another runs six
        kw["chunksize"] = 1
    # fork where there is one: the workers start at once with everything imported, and a
    # script without a __main__ guard still works (spawn re-runs the main module)
    context = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    with dask.config.set({"multiprocessing.context": context}):
        if progress:
            with _eta_bar():
                return list(dask.compute(*delayed, **kw))
        return list(dask.compute(*delayed, **kw))


def _eta_bar() -> Any:
    """Dask's progress bar on stderr, with the time left estimated from the rate so far."""
    from dask.diagnostics import ProgressBar
    from dask.utils import format_time

    class EtaBar(ProgressBar):
        def _draw_bar(self, frac: float, elapsed: float) -> None:
            bar = "#" * int(self._width * frac)
            eta = format_time(elapsed * (1 - frac) / frac) if frac > 0 else "?"
            self._file.write(f"\r[{bar:<{self._width}}] | {int(100 * frac)}% | "
                             f"{format_time(elapsed)} elapsed, ETA {eta}  ")
            self._file.flush()

    return EtaBar(out=sys.stderr, dt=0.5)


def mapper(client: Any = None, workers: int | None = None, local: str = "processes",
           progress: bool = False) -> Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]:
    """A ``map(fn, items)`` bound to a scheduler, for :func:`structure.uncertainty.monte_carlo`."""
    return functools.partial(_bound_map, client, workers, local, progress)


def _bound_map(client: Any, workers: int | None, local: str, progress: bool,
               fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return dask_map(fn, items, client=client, workers=workers, local=local, progress=progress)


def run_sweep(spec: SweepSpec, *, client: Any = None, workers: int | None = None,
              local: str = "processes", progress: bool = False) -> list[Outcome]:
    """Every evaluation of a sweep, in table order (point, then sample)."""
    params, thetas = draws(spec)
    job = Job(spec.boom, spec.analysis, spec.options, params, thetas)
    todo = tasks(spec)
    if client is not None:
        n_workers = max(1, sum(client.nthreads().values()))
    else:
        n_workers = workers or os.cpu_count() or 1
    chunks = split(todo, n_workers)
    parts = dask_map(functools.partial(run_chunk, job), chunks, client=client,
                     workers=workers, local=local, progress=progress)
    return [o for part in parts for o in part]
