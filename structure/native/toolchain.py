"""The one C toolchain of the product: compiler discovery, flags and the build cache.

The compiled simulation path (``structure.simulate.compiled``) and every exported FMU
(``export.build``) compile the same core (``boom_core.c`` with the laws' ``fs_laws.h``); both
take the compiler, the flags that decide how it rounds, and the cache folder from here, so
that the two agree to the bit on the same machine.

* Compiler: ``$CC`` when set (even if it is missing: then the error names it), else the first
  of ``cc``, ``gcc``, ``clang`` on the ``PATH``.
* Flags: ``-O2 -fPIC -std=c99 -ffp-contract=off`` for every object: no fused multiply-add
  contraction, so that a compiled step rounds like the numpy reference and like the FMU.
* Cache: ``$FORCESTATE_CACHE``, else ``$XDG_CACHE_HOME/forcestate``, else
  ``~/.cache/forcestate``; each user keys its entries by a hash of the sources, the flags and
  the compiler's version.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

#: flags of every object compiled from the core (part of every cache key)
CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-std=c99", "-ffp-contract=off")
#: warnings of the core and the FMU layers (they must stay warning-free C99)
WARNINGS: tuple[str, ...] = ("-Wall", "-Wextra", "-Wno-unused-parameter")
#: libraries every shared library links
LIBS: tuple[str, ...] = ("-lm",)


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` when set, else ``cc``, ``gcc`` or ``clang``; None when none."""
    if os.environ.get("CC"):
        return os.environ["CC"]
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def compiler_version(cc: str) -> str:
    """``cc --version`` (part of the cache keys); empty when it does not run."""
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout if out.returncode == 0 else ""


def cache_dir(part: str = "") -> Path:
    """The build cache folder, or its sub-folder ``part`` (``"fmu"`` for FMU libraries)."""
    root = os.environ.get("FORCESTATE_CACHE")
    if root:
        base = Path(root)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "forcestate"
    return base / part if part else base
