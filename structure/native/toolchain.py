"""The one C toolchain of the product: compiler discovery, flags and the build cache.

The compiled simulation path (``structure.simulate.compiled``) and every exported FMU
(``export.build``) compile the same core (``boom_core.c`` with the laws' ``fs_laws.h``); both
take the compiler, the flags that decide how it rounds, and the cache folder from here, so
that the two agree to the bit on the same machine.

* Compiler: ``$CC`` when set (even if it is missing: then the error names it), else the first
  of ``cc``, ``gcc``, ``clang`` on the ``PATH``.
* Flags: ``-O2 -fPIC -std=c99 -ffp-contract=off`` for every object: no fused multiply-add
  contraction, so that a compiled step rounds like the numpy reference and like the FMU.
* Build: :func:`build_library` compiles sources into a cached shared library (the compiled
  path's core, a benchmark's C); FMUs build their objects in ``export.build``.
* Cache: ``$FORCESTATE_CACHE``, else ``$XDG_CACHE_HOME/forcestate``, else
  ``~/.cache/forcestate``; each user keys its entries by a hash of the sources, the flags and
  the compiler's version.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path

from joints.errors import ForcestateError

#: flags of every object compiled from the core (part of every cache key)
CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-std=c99", "-ffp-contract=off")
#: warnings of the core and the FMU layers (they must stay warning-free C99)
WARNINGS: tuple[str, ...] = ("-Wall", "-Wextra", "-Wno-unused-parameter")
#: libraries every shared library links
LIBS: tuple[str, ...] = ("-lm",)


class BuildError(ForcestateError, RuntimeError):
    """C sources could not be compiled or loaded (no compiler, a failed build)."""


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


def build_library(texts: Mapping[str, bytes], main: str, stem: str, cc: str | None = None,
                  flags: tuple[str, ...] = (*CFLAGS, "-shared")) -> Path:
    """Compile C sources into a cached shared library; the library's path.

    The sources are written to a scratch folder and ``main`` is compiled with ``flags`` and
    :data:`LIBS`; the library is cached as ``STEM-HASH.so`` in :func:`cache_dir`, the hash
    covering the sources, the compiler, its version, the flags and the machine, so that an
    edit or another compiler builds afresh and nothing stale is ever loaded.  A build is
    written beside its final name and renamed, so concurrent first uses never load half a file.

    Parameters
    ----------
    texts : mapping of str to bytes   file name -> contents (headers included)
    main : str   the file to compile (a key of ``texts``)
    stem : str   the library's name before its hash
    cc : str, optional   compiler command (default :func:`find_compiler`)
    flags : tuple of str   compiler flags (default :data:`CFLAGS` and ``-shared``)

    Raises
    ------
    BuildError
        No compiler, or the compilation failed (its message is included).
    """
    cc = cc or find_compiler()
    if not cc:
        raise BuildError("no C compiler found (set CC, or install cc / gcc / clang)")
    version = compiler_version(cc)
    if not version:
        raise BuildError(f"C compiler {cc!r} does not run (its --version failed)")
    h = hashlib.sha256()
    for part in (*(name.encode() + b"\0" + data for name, data in sorted(texts.items())), cc.encode(),
                 version.encode(), " ".join(flags + LIBS).encode(), platform.machine().encode()):
        h.update(part)
        h.update(b"\0")
    folder = cache_dir()
    target = folder / f"{stem}-{h.hexdigest()[:20]}.so"
    if target.exists():
        return target
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{stem}-", suffix=".so", dir=folder)
        os.close(fd)
    except OSError as exc:
        raise BuildError(f"cache folder {folder} is not writable ({exc.strerror})") from None
    src = tempfile.mkdtemp(prefix=f".{stem}-src-", dir=folder)
    for name, data in texts.items():
        Path(src, name).write_bytes(data)
    cmd = [cc, *flags, "-I", src, "-o", tmp, str(Path(src, main)), *LIBS]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if out.returncode != 0:
            raise BuildError(f"compiling {main} failed ({' '.join(cmd)}): "
                             f"{out.stderr.strip()[:500]}")
        os.replace(tmp, target)
    except OSError as exc:
        raise BuildError(f"C compiler {cc!r} does not run ({exc.strerror})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        shutil.rmtree(src, ignore_errors=True)
    return target
