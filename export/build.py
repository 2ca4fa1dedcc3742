"""Compile an FMU's C sources into its shared library with the system C compiler.

The sources are the shared core (``boom_core.c``), the generated data header, the instance
layer and one FMI wrapper; the FMI headers are the standard's, from the installed FMPy
(``fmpy/c-code``), as an importing tool provides them.  The compiler, flags and cache are
the product's one toolchain (``structure.native.toolchain``: ``-O2 -fPIC -std=c99
-ffp-contract=off``, so an FMU rounds as the compiled simulation does), plus
``-fvisibility=hidden``, so that only the ``fmi2*`` / ``fmi3*`` functions (marked
``FMI2_Export`` / ``FMI3_Export`` in the headers) are exported; :func:`exported_symbols`
checks that with ``nm``.

Objects and libraries are cached by a hash of the sources, the flags and the compiler version
in ``$FORCESTATE_CACHE/fmu`` (default ``$XDG_CACHE_HOME/forcestate/fmu`` or
``~/.cache/forcestate/fmu``): exporting the same boom twice compiles once, and a new boom
compiles only the unit that includes its data header.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from joints.errors import InputError
from structure.native import toolchain

_INCLUDE = re.compile(r'\s*#\s*include\s+"([^"]+)"')
#: the product's C flags (structure.native.toolchain), and only the FMI functions exported
CFLAGS = (*toolchain.CFLAGS, "-fvisibility=hidden", *toolchain.WARNINGS)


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
    scratch : Path or None   temporary folder of an uncached build (delete it when done)
    """

    library: Path
    command: tuple[str, ...]
    cached: bool
    seconds: float
    warnings: str = ""
    scratch: Path | None = None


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
    """The C compiler of the toolchain (``$CC``, else cc, gcc or clang)."""
    cc = toolchain.find_compiler()
    if cc is None or shutil.which(cc) is None:
        raise InputError(f"export: no C compiler found ({cc or 'cc'!r}); install one or set CC")
    return cc


def cache_dir() -> Path:
    """Where built FMU libraries are kept: the toolchain's cache, ``fmu/``."""
    return toolchain.cache_dir("fmu")


_compiler_version = toolchain.compiler_version


def _includes(path: Path, dirs: Sequence[Path], seen: set[Path] | None = None) -> list[Path]:
    """``path`` and the files it includes with ``#include "..."``, transitively."""
    seen = set() if seen is None else seen
    if path in seen:
        return []
    seen.add(path)
    out = [path]
    for line in path.read_text(errors="replace").splitlines():
        m = _INCLUDE.match(line)
        if m:
            for d in dirs:
                cand = d / m.group(1)
                if cand.is_file():
                    out += _includes(cand, dirs, seen)
                    break
    return out


def _run_cc(cmd: Sequence[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(list(cmd), capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr[:200])
        raise InputError(f"export: the C compiler failed: {first.strip()}")
    return time.perf_counter() - t0, proc.stderr.strip()


def compile_shared(source_dir: Path, c_files: Sequence[str], library_name: str,
                   use_cache: bool = True) -> BuildResult:
    """Compile ``c_files`` of ``source_dir`` into a shared library named ``library_name``.

    Each translation unit is compiled to an object cached by the hash of the files it includes
    (the core and the wrappers do not depend on the boom, so only the unit that includes the
    data header is compiled again for a new boom), then the objects are linked.

    Parameters
    ----------
    source_dir : Path   folder with the ``.c`` and ``.h`` files (the FMU's ``sources/``)
    c_files : sequence of str   the translation units
    library_name : str   file name of the result, e.g. ``"boom.so"``
    use_cache : bool   reuse identical earlier builds

    Returns
    -------
    BuildResult
        The library lives in the cache (or, when not caching, in the temporary folder
        ``scratch``, which the caller removes); copy it.

    Raises
    ------
    InputError
        When the compiler fails (its first error line is in the message).
    """
    cc = compiler()
    inc = fmi_headers_dir()
    source_dir = Path(source_dir)
    salt = (" ".join(CFLAGS) + "\0" + _compiler_version(cc)).encode()
    keys = []
    for f in c_files:
        h = hashlib.sha256(salt)
        for dep in _includes(source_dir / f, [source_dir, inc]):
            h.update(dep.name.encode() + b"\0" + dep.read_bytes() + b"\0")
        keys.append(h.hexdigest()[:24])
    lib_key = hashlib.sha256(("/".join(keys) + library_name).encode()).hexdigest()[:24]
    if use_cache:
        root = cache_dir()
        lib = root / lib_key / library_name
        if lib.is_file():
            return BuildResult(lib, (), True, 0.0)
    # everything is built in a private folder and only a finished object or library is
    # moved into the cache: a failing compiler leaves no cache folder or partial file behind
    work = Path(tempfile.mkdtemp(prefix="fs-fmu-"))
    try:
        seconds, notes, objects, fresh = 0.0, [], [], []
        for f, key in zip(c_files, keys, strict=True):
            name = f"{Path(f).stem}-{key}.o"
            cached = root / "obj" / name if use_cache else None
            if cached is not None and cached.is_file():
                objects.append(cached)
                continue
            obj = work / name
            sec, err = _run_cc((cc, *CFLAGS, "-c", "-I", str(source_dir), "-I", str(inc),
                                "-o", str(obj), str(source_dir / f)))
            seconds += sec
            if err:
                notes.append(err)
            objects.append(obj)
            if cached is not None:
                fresh.append((obj, cached))
        built = work / library_name
        cmd = (cc, "-shared", "-o", str(built), *map(str, objects), "-lm")
        sec, err = _run_cc(cmd)
        if err:
            notes.append(err)
        if not use_cache:
            return BuildResult(built, cmd, False, seconds + sec, "\n".join(notes), work)
        for obj, cached in fresh:
            _install(obj, cached)
        _install(built, lib)
        shutil.rmtree(work, ignore_errors=True)
        return BuildResult(lib, cmd, False, seconds + sec, "\n".join(notes), None)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise


def _install(src: Path, dst: Path) -> None:
    """Copy a built file into the cache atomically: a concurrent build sees all of it or
    nothing (a copy beside the target, then a rename)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(src, tmp)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)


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


@contextlib.contextmanager
def captured_output() -> Iterator[Path]:
    """Send what native code writes to the process's stdout and stderr (build tools, FMU
    loaders such as ecospy's) to a temporary file, yielded; it is removed afterwards."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.NamedTemporaryFile(prefix="fs-build-", suffix=".log", delete=False) as fh:
        log = Path(fh.name)
    saved = os.dup(1), os.dup(2)
    fd = os.open(log, os.O_WRONLY)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield log
    finally:
        # C stdio buffers what native code printed: flush it into the file, not the terminal
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (fd, *saved):
            os.close(f)
        log.unlink(missing_ok=True)
