"""``forcestate case NAME``: run a study from ``cases/``."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import re
import sys
from pathlib import Path
from typing import Any

from joints.errors import InputError


def available() -> dict[str, str]:
    """Study names and their one-line descriptions.

    Read from each study's source (its docstring and a module-level ``def run(``) without
    importing it, and without parsing it whole: listing the studies must not load every
    study's dependencies, nor compile thousands of lines to print five names.
    """
    import cases

    out = {}
    for info in pkgutil.iter_modules(cases.__path__):
        if not info.ispkg or info.name == "cli":
            continue
        init = Path(cases.__path__[0]) / info.name / "__init__.py"
        try:
            text = init.read_text(encoding="utf-8")
        except OSError:
            continue
        if re.search(r"^def run\(", text, re.MULTILINE):
            doc = _docstring(text)
            out[info.name] = doc.strip().splitlines()[0] if doc.strip() else ""
    return dict(sorted(out.items()))


def _docstring(text: str) -> str:
    """The module docstring of a source text: its first token when that is a string."""
    import ast
    import io
    import tokenize

    try:
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.ENCODING):
                continue
            if tok.type == tokenize.STRING:
                value = ast.literal_eval(tok.string)
                return value if isinstance(value, str) else ""
            return ""
    except (tokenize.TokenError, SyntaxError, ValueError):
        return ""
    return ""


class Progress:
    """Progress lines on a terminal's stderr; silent when piped or with --json."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def __call__(self, message: str) -> None:
        if self.enabled:
            print(f"  .. {message}", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    studies = available()
    if args.name == "list" or args.name is None:
        for name, doc in studies.items():
            print(f"{name:12s} {doc}")
        return 0
    if args.name not in studies:
        raise InputError(f"unknown study {args.name!r} (available: {', '.join(studies)})")
    out = Path(args.output or Path("forcestate-out") / args.name)
    mod = importlib.import_module(f"cases.{args.name}")
    progress = Progress(enabled=not args.json and sys.stderr.isatty())
    summary: dict[str, Any] = mod.run(out, quick=args.quick, progress=progress)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"study {args.name}: wrote {out}/report.md, summary.json and figures")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``case`` verb."""
    p = sub.add_parser("case", help="run a named study from cases/ (or 'list')",
                       description="Run a study; it writes figures (PNG), summary.json and report.md.")
    p.add_argument("name", nargs="?", help="study name, or 'list'")
    p.add_argument("-o", "--output", help="output folder (default forcestate-out/NAME)")
    p.add_argument("--quick", action="store_true", help="a small, fast setting of the study")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_run)
