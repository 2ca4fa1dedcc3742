"""CSV text of numbers at full precision (``%.17g``), in C when a compiler is there.

A response file of a 1000-node boom holds millions of numbers; Python's ``%`` formatting
takes about 1.3 us a number and glibc's ``snprintf`` about 0.8 us.  ``structure/native/
csv_text.c`` gives the same text (every character) in a fraction of that: one rounding in
extended precision decides a number's 17 digits, and the rare numbers it cannot decide go
to ``snprintf``.  Without a compiler the rows are formatted in Python, with the same text.

Examples
--------
>>> import numpy as np
>>> csv_rows(np.array([[0.1, -2.5e-7], [1e20, 3.0]]))
'0.10000000000000001,-2.4999999999999999e-07\\n1e+20,3\\n'
"""

from __future__ import annotations

import ctypes
import functools
from typing import IO, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from structure.native import SOURCE_DIR, toolchain

#: bytes of text a number can take, its separator included ("-1.2345678901234567e-308,")
BYTES_PER_NUMBER = 26
#: numbers formatted per C call (a block of text of about 26 MB at most)
BLOCK_NUMBERS = 1 << 20


@functools.lru_cache(maxsize=1)
def _lib() -> ctypes.CDLL | None:
    try:
        path = toolchain.build_library({"csv_text.c": (SOURCE_DIR / "csv_text.c").read_bytes()},
                                       "csv_text.c", "csv_text")
        lib = ctypes.CDLL(str(path))
    except (toolchain.BuildError, OSError):
        return None
    lib.fs_csv_rows.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_void_p,
                                ctypes.c_long]
    lib.fs_csv_rows.restype = ctypes.c_long
    lib.fs_g17_fast.argtypes = []
    lib.fs_g17_fast.restype = ctypes.c_int
    return lib


def fast_path() -> bool:
    """True when the C formatter's extended-precision path is in use (x86 with an 80-bit long
    double at full precision, rounding to nearest); else it formats by ``snprintf``."""
    lib = _lib()
    return lib is not None and bool(lib.fs_g17_fast())


def compiled() -> bool:
    """True when the C formatter is available (else :func:`csv_rows` formats in Python)."""
    return _lib() is not None


def _python_rows(a: np.ndarray) -> str:
    fmt = ",".join(["%.17g"] * a.shape[1]) + "\n"
    return "".join([fmt % tuple(row) for row in a.tolist()])


def _matrix(data: ArrayLike) -> NDArray[np.float64]:
    a = np.ascontiguousarray(data, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"CSV rows need a 2-D array, got shape {a.shape}")
    return a


def csv_bytes(data: ArrayLike, use_c: bool = True) -> bytes:
    """Rows of a 2-D array as CSV lines (ASCII), each number as ``"%.17g" % x``.

    Parameters
    ----------
    data : array (n_rows, n_cols)   numbers (any unit; written as they are)
    use_c : bool   use the C formatter when it is available (the text is the same)

    Returns
    -------
    bytes
        ``n_rows`` lines, numbers joined by ``,``, each line ending in ``\\n``.
    """
    a = _matrix(data)
    if a.size == 0:
        return b"" if a.shape[1] else b"\n" * a.shape[0]
    lib = _lib() if use_c else None
    if lib is None:
        return _python_rows(a).encode("ascii")
    cap = a.size * BYTES_PER_NUMBER + 64
    buf = np.empty(cap, dtype=np.uint8)
    n = lib.fs_csv_rows(a.ctypes.data, a.shape[0], a.shape[1], buf.ctypes.data, cap)
    if n < 0:  # cannot happen with 26 bytes a number; keep the text right regardless
        return _python_rows(a).encode("ascii")
    return buf[:n].tobytes()


def csv_rows(data: ArrayLike, use_c: bool = True) -> str:
    """:func:`csv_bytes` as a string."""
    return csv_bytes(data, use_c).decode("ascii")


def write_rows(fh: IO[Any], data: ArrayLike) -> None:
    """Write the rows of a 2-D array to a binary file as :func:`csv_bytes`, in blocks.

    Parameters
    ----------
    fh : binary file open for writing
    data : array (n_rows, n_cols)
    """
    a = _matrix(data)
    step = max(1, BLOCK_NUMBERS // max(a.shape[1], 1))
    for start in range(0, a.shape[0], step):
        fh.write(csv_bytes(a[start:start + step]))
