"""Compile an FMU's C sources into its shared library with the system C compiler.

The sources are the shared core (``boom_core.c``), the generated data header, the instance
layer and one FMI wrapper; the FMI headers are the standard's, from the installed FMPy
(``fmpy/c-code``), as an importing tool provides them.  Flags: ``-O2 -fPIC -std=c99
-fvisibility=hidden``, so that only the ``fmi2*`` / ``fmi3*`` functions (marked
``FMI2_Export`` / ``FMI3_Export`` in the headers) are exported; :func:`exported_symbols`
checks that with ``nm``.

Built libraries are cached by a hash of the sources, the flags and the compiler version in
``$FORCESTATE_CACHE/fmu`` (default ``$XDG_CACHE_HOME/forcestate/fmu`` or
``~/.cache/forcestate/fmu``): exporting the same boom twice compiles once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from joints.errors import InputError

CFLAGS = ("-O2", "-fPIC", "-std=c99", "-fvisibility=hidden", "-Wall", "-Wextra",
          "-Wno-unused-parameter")


@dataclass(frozen=True)
class BuildResult:
    """A compiled shared library.

    Parameters
    ----------
    library : Path   the ``.so``
    command : tuple of str   the compiler command (empty when taken from the cache)
    cached : bool   True when the library came from the cache
    seconds : float  [s]   compile time (0 when cached)
    warnings : str   compiler diagnostics (empty for a clean build)
    """

    library: Path
    command: tuple[str, ...]
    cached: bool
    seconds: float
    warnings: str = ""


def fmi_headers_dir() -> Path:
    """The folder of FMPy's copy of the FMI 2.0 / 3.0 headers."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise InputError(f"export: the FMI headers are missing from the installed fmpy ({d})")
    return d


def platform_folder(fmi: int) -> str:
    """``binaries/`` sub-folder of this platform: ``linux64`` (FMI 2.0), ``x86_64-linux`` (3.0)."""
    import fmpy

    return fmpy.platform if fmi == 2 else fmpy.platform_tuple


def compiler() -> str:
    """The C compiler: ``$CC`` or ``cc``."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise InputError(f"export: no C compiler found ({cc!r}); install one or set CC")
    return cc


def cache_dir() -> Path:
    """Where built FMU libraries are kept."""
    root = os.environ.get("FORCESTATE_CACHE")
    if root:
        base = Path(root)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "forcestate"
    return base / "fmu"


def _compiler_version(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True,
                              check=False).stdout
    except OSError:
        return ""


def compile_shared(source_dir: Path, c_files: Sequence[str], library_name: str,
                   use_cache: bool = True) -> BuildResult:
    """Compile ``c_files`` of ``source_dir`` into a shared library named ``library_name``.

    Parameters
    ----------
    source_dir : Path   folder with the ``.c`` and ``.h`` files (the FMU's ``sources/``)
    c_files : sequence of str   the translation units
    library_name : str   file name of the result, e.g. ``"boom.so"``
    use_cache : bool   reuse an identical earlier build

    Returns
    -------
    BuildResult
        The library lives in the cache (or a temporary folder when not caching); copy it.

    Raises
    ------
    InputError
        When the compiler fails (its first error line is in the message).
    """
    cc = compiler()
    inc = fmi_headers_dir()
    h = hashlib.sha256()
    for f in sorted(p.name for p in Path(source_dir).iterdir() if p.suffix in (".c", ".h")):
        h.update(f.encode() + b"\0" + (Path(source_dir) / f).read_bytes() + b"\0")
    for f in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
              "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"):
        h.update((inc / f).read_bytes())
    h.update(" ".join((*CFLAGS, *c_files)).encode() + _compiler_version(cc).encode())
    key = h.hexdigest()[:24]
    target_dir = cache_dir() / key if use_cache else Path(tempfile.mkdtemp(prefix="fs-fmu-"))
    lib = target_dir / library_name
    if use_cache and lib.is_file():
        return BuildResult(lib, (), True, 0.0)
    target_dir.mkdir(parents=True, exist_ok=True)
    tmp = target_dir / f".{library_name}.{os.getpid()}.tmp"
    cmd = (cc, *CFLAGS, "-shared", "-I", str(source_dir), "-I", str(inc), "-o", str(tmp),
           *[str(Path(source_dir) / f) for f in c_files], "-lm")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr[:200])
        raise InputError(f"export: the C compiler failed: {first.strip()}")
    os.replace(tmp, lib)  # atomic: a concurrent build sees the whole library or none
    return BuildResult(lib, cmd, False, seconds, proc.stderr.strip())


def exported_symbols(library: Path) -> list[str]:
    """Names of the functions and data a shared library exports (``nm -D --defined-only``)."""
    nm = shutil.which("nm")
    if nm is None:
        raise InputError("export: 'nm' is needed to check the exported symbols")
    proc = subprocess.run([nm, "-D", "--defined-only", str(library)], capture_output=True,
                          text=True, check=True)
    out = []
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1] in "TtDdBbRrVvWwi":
            out.append(parts[2])
    return sorted(out)


def with_library(result: BuildResult, library: Path) -> BuildResult:
    """The same result pointing at a copy of its library."""
    return dataclasses.replace(result, library=library)
