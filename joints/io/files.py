"""Atomic writes: a file is either written whole or not at all."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it onto ``path`` on success.

    If the block raises, the temporary file is removed and ``path`` is untouched,
    so no partly written output is ever left behind.

    Parameters
    ----------
    path : path-like
        Final destination.
    mode : str
        ``"w"`` (text) or ``"wb"`` (binary).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        # mkstemp makes the file owner-only; give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_open(path, "w") as fh:
        json.dump(obj, fh, indent=2, allow_nan=False)
        fh.write("\n")


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


# -- reading inputs safely ----------------------------------------------------------------------
#: The largest input file read whole [bytes]: records, joint, boom and force files beyond it
#: are refused before a byte is read (a 2 GiB file of NUL bytes is not a record).
MAX_INPUT_BYTES = 1 << 30


def check_input_file(path: str | os.PathLike[str], what: str,
                     max_bytes: int = MAX_INPUT_BYTES) -> Path:
    """Refuse what is not a regular, readable file of a sane size, before reading it.

    A FIFO or a device (``/dev/zero``) would block or never end; a folder is not a file.

    Parameters
    ----------
    path : path-like
    what : str   what the file is, named in errors ("record", "joint file", ...)
    max_bytes : int  [bytes]   the largest size accepted

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Naming the file and why it is refused.
    """
    import stat

    from joints.errors import InputError

    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{p}: no such file ({what} does not exist)") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read {what} ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{p}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else
                "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise InputError(f"{p}: is {kind}; a {what} must be a regular file")
    if st.st_size > max_bytes:
        raise InputError(f"{p}: {st.st_size} bytes is larger than the {max_bytes} bytes a "
                         f"{what} may have")
    if not os.access(p, os.R_OK):
        raise InputError(f"{p}: cannot read {what} (permission denied)")
    return p


def read_text_file(path: str | os.PathLike[str], what: str,
                   max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of a small input file (a leading byte-order mark is dropped).

    Raises
    ------
    InputError
        For a file that is not a regular file, too large, not text (NUL bytes) or not UTF-8.
    """
    from joints.errors import InputError

    p = check_input_file(path, what, max_bytes)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot read {what} ({exc.strerror})") from None
    if b"\x00" in raw[:65536]:
        raise InputError(f"{p}: holds NUL bytes; a {what} is text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: {what} is not UTF-8 text (byte {exc.start})") from None


def load_json_text(text: str, where: str) -> Any:
    """Parse JSON with limits that make hostile input an :class:`InputError`.

    Numbers beyond float range (a 400-digit integer, ``1e999``) and nesting deeper than the
    decoder's recursion limit (JSON nested 100,000 deep) are refused.  ``NaN`` and
    ``Infinity`` (not JSON, but Python writes them) are read as such, for the field's own
    check to name the field.
    """
    from joints.errors import InputError

    def big_int(s: str) -> Any:
        if len(s.lstrip("-")) > 300:
            raise InputError(f"{where}: integer of {len(s.lstrip('-'))} digits is beyond "
                             f"float range")
        return int(s)

    def finite_float(s: str) -> float:
        val = float(s)
        if not math.isfinite(val):
            raise InputError(f"{where}: number {s[:40]!r} is beyond float range")
        return val

    try:
        return json.loads(text, parse_int=big_int, parse_float=finite_float)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise InputError(f"{where}: JSON nested too deep (over {sys.getrecursionlimit()} "
                         f"levels; a joint file has 4)") from None


# -- outputs that must not destroy inputs, written all or nothing -------------------------------
def _same(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def refuse_clobber(inputs: Mapping[str, str | os.PathLike[str] | None],
                   files: Mapping[str, str | os.PathLike[str] | None] | None = None,
                   folders: Mapping[str, tuple[str | os.PathLike[str] | None,
                                               Callable[[str], bool]]] | None = None) -> None:
    """Refuse any output that resolves (symlinks and hard links included) to an input.

    Parameters
    ----------
    inputs : mapping   label (e.g. ``"record"``) -> input path (None: not given)
    files : mapping   option (e.g. ``"-o"``) -> output file path
    folders : mapping   option -> (output folder, ``owns(relative_posix_path) -> bool``): an
        input inside the folder whose relative path the verb writes is refused

    Raises
    ------
    InputError
        Naming the option, the output and the input it would overwrite.
    """
    from joints.errors import InputError

    ins = [(label, Path(p)) for label, p in inputs.items() if p is not None]
    for flag, out in (files or {}).items():
        if out is None:
            continue
        for label, p in ins:
            if _same(Path(out), p):
                raise InputError(f"{flag} {out}: is the {label} {p}; writing it would destroy "
                                 f"the input (choose another output)")
    for flag, (folder, owns) in (folders or {}).items():
        if folder is None:
            continue
        root = os.path.realpath(folder)
        for label, p in ins:
            rel = os.path.relpath(os.path.realpath(p), root)
            if rel != ".." and not rel.startswith(".." + os.sep) and owns(Path(rel).as_posix()):
                raise InputError(f"{flag} {folder}: would overwrite the {label} {p} (choose "
                                 f"another output folder)")


class Staging:
    """Outputs written to temporaries beside their targets and moved into place at the end.

    Used as a context manager: on an error (or Ctrl-C) inside the block every temporary is
    removed and no target is touched; on success every output is moved into place, with
    Ctrl-C held back for those few renames.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> with Staging() as st:
    ...     write_text(st.file(d / "a.txt"), "x")
    ...     write_text(st.folder(d / "figs") / "b.txt", "y")
    >>> sorted(p.name for p in d.rglob("*"))
    ['a.txt', 'b.txt', 'figs']
    """

    def __init__(self) -> None:
        self._stage: dict[Path, Path] = {}   # existing ancestor -> its staging folder
        self._files: list[tuple[Path, Path]] = []    # (temporary, target)
        self._folders: list[tuple[Path, Path]] = []  # (temporary folder, target folder)

    def _anchor(self, target: Path) -> tuple[Path, Path]:
        """The nearest existing folder above ``target``, and its staging folder."""
        anc = target.absolute().parent
        while not anc.exists():
            anc = anc.parent
        if anc not in self._stage:
            self._stage[anc] = Path(tempfile.mkdtemp(prefix=".forcestate-", suffix=".tmp",
                                                     dir=anc))
        return anc, self._stage[anc]

    def file(self, target: str | os.PathLike[str]) -> Path:
        """A temporary path to write ``target`` to."""
        from joints.errors import InputError

        target = Path(target)
        if target.is_dir():
            raise InputError(f"{target}: is a folder; give a file name")
        _, stage = self._anchor(target)
        tmp = stage / f"f{len(self._files)}" / target.name
        tmp.parent.mkdir()
        self._files.append((tmp, target))
        return tmp

    def folder(self, target: str | os.PathLike[str]) -> Path:
        """A temporary folder whose files end up in ``target`` (other files there stay)."""
        from joints.errors import InputError

        target = Path(target)
        if target.exists() and not target.is_dir():
            raise InputError(f"{target}: exists and is not a folder")
        _, stage = self._anchor(target / "x")
        tmp = stage / f"d{len(self._folders)}"
        tmp.mkdir()
        self._folders.append((tmp, target))
        return tmp

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is None:
                with _sigint_held():
                    self._commit()
        finally:
            for stage in self._stage.values():
                shutil.rmtree(stage, ignore_errors=True)

    def _commit(self) -> None:
        for tmp, target in self._files:
            if tmp.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp, target)
        for tmp, target in self._folders:
            target.mkdir(parents=True, exist_ok=True)
            for src in sorted(tmp.rglob("*")):
                dst = target / src.relative_to(tmp)
                if src.is_dir():
                    dst.mkdir(parents=True, exist_ok=True)
                else:
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(src, dst)


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a Ctrl-C back until the block ends (then raise it), in the main thread."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt
