"""The ``forcestate`` command line: one console script, a verb per subcommand.

Each verb is a module of this package (``cases/cli/<verb>.py``) that defines
``register(subparsers) -> None`` adding its parser with ``set_defaults(func=...)``;
``func(args) -> int`` returns the exit code.  Any error becomes one line on stderr and a
non-zero exit, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

EXIT_INPUT = 2
EXIT_INTERNAL = 3
EXIT_PIPE = 141


def _use_headless_matplotlib() -> None:
    # without a display, pick the non-interactive backend before anything imports pyplot
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("MPLBACKEND", "Agg")


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line on stderr (the CLI's error contract).

    Stock argparse prints the usage block before the error; a checker reading stderr would
    see several lines.  The usage stays one ``--help`` away, and the message names it.
    Negative numbers with an exponent (``--step -1e-3``) are values, not options: stock
    argparse's pattern knows no exponent and would answer "expected one argument" instead
    of the check that names the value.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str) -> NoReturn:
        first = message.splitlines()[0] if message else "bad arguments"
        self.exit(EXIT_INPUT, f"{self.prog}: error: {first} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every verb found in the packages."""
    parser = _Parser(
        prog="forcestate",
        description="Force-state mapping of nonlinear joints, and what they do in a structure.")
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of an internal error (for a bug report)")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(mod, "register"):
            mod.register(sub)
    return parser



def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``forcestate`` console script; returns the exit code.

    Exit codes: 0 success; 2 bad input (the product's own errors of ``joints.errors``, a
    file that cannot be read or written, a usage error), one line on stderr; 3 an internal
    error (a bug), one line saying how to report it, the traceback only with ``--debug``;
    130 interrupted (Ctrl-C), with every pre-existing output unchanged; 141 (as a process
    ended by SIGPIPE) when the reader of stdout closed it, silently.
    """
    _use_headless_matplotlib()
    from joints.errors import ForcestateError

    parser = build_parser()
    args = parser.parse_args(argv)
    verb = getattr(args, "verb", None) or "forcestate"
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"forcestate {verb}: interrupted; no output was changed", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`| head`): nothing to tell it; quiet, as a process
        # killed by SIGPIPE, and no second error when Python flushes stdout at exit
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE
    except (ForcestateError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, OSError):
            msg = exc.strerror or msg
            if exc.filename and str(exc.filename) not in msg:
                msg = f"{exc.filename}: {msg}"
        print(f"forcestate {verb}: error: {msg}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # noqa: BLE001 - the CLI promises no traceback
        if args.debug:
            import traceback

            traceback.print_exc()
        text = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        print(f"forcestate {verb}: internal error ({text}); this is a bug in forcestate, not "
              f"in your input: please report it with the command line and, from a rerun with "
              f"--debug, the traceback", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
