"""Output paths of the CLI verbs: an output must never be one of the inputs."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from joints.errors import InputError


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file: the same inode when both exist (hard links, symbolic
    links), else the same resolved path (a symbolic link to a file not written yet)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def refuse_output_over_inputs(output: str | os.PathLike[str],
                              inputs: Iterable[tuple[str, str | os.PathLike[str]]],
                              option: str = "-o") -> None:
    """Raise :class:`InputError` when ``output`` resolves to one of ``inputs``.

    Parameters
    ----------
    output : path   the file a verb would write
    inputs : iterable of (str, path)   what each input is ("the FMU", "the boom file") and its
        path
    option : str   the option that named the output, for the message
    """
    for what, path in inputs:
        if same_file(output, path):
            raise InputError(f"{option} {output}: is {what} ({path}); writing it would destroy "
                             "an input: choose another output file")
