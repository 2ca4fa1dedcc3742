"""The hand-written C core of the boom (``boom_core.h``, ``boom_core.c``), shared as files.

``structure.simulate.compiled`` builds and loads it through ctypes; ``export`` copies the same two
files into an FMU's sources.  This package holds only the files and their location.
"""

from __future__ import annotations

from pathlib import Path

#: folder holding the C sources
SOURCE_DIR = Path(__file__).resolve().parent
HEADER = SOURCE_DIR / "boom_core.h"
SOURCE = SOURCE_DIR / "boom_core.c"


def source_files() -> tuple[Path, Path]:
    """The core's header and source, ``(boom_core.h, boom_core.c)``."""
    return HEADER, SOURCE
