"""The C core of the boom: the hand-written ``boom_core.h`` / ``boom_core.c`` and the laws'
header ``fs_laws.h`` generated from the law registry (``structure.native.lawgen``).

``structure.simulate.compiled`` builds and loads it through ctypes; ``export`` copies the same
files into an FMU's sources.  This package holds only the files and their texts.
"""

from __future__ import annotations

from pathlib import Path

#: folder holding the hand-written C sources
SOURCE_DIR = Path(__file__).resolve().parent
HEADER = SOURCE_DIR / "boom_core.h"
SOURCE = SOURCE_DIR / "boom_core.c"


def core_sources() -> dict[str, bytes]:
    """The core's files by name: ``fs_laws.h`` (generated now), ``boom_core.h``, ``boom_core.c``."""
    from structure.native import lawgen

    return {lawgen.NAME: lawgen.header().encode(), HEADER.name: HEADER.read_bytes(),
            SOURCE.name: SOURCE.read_bytes()}
