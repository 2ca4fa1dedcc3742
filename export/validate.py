"""Check an exported FMU: FMPy's validation, the exported symbols, and a rebuild from sources.

* ``fmpy.validation.validate_fmu``: the model description against the FMI schema, variable
  names (structured convention), causality / variability / initial combinations, units,
  model structure;
* the shared library exports only FMI functions (``nm``);
* optionally (``rebuild=True``), the ``sources/`` rebuild with FMPy's own build (CMake, as
  ``fmpy compile`` does) into a library that exports the same functions.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from export import build
from joints.errors import InputError


@dataclass(frozen=True)
class Validation:
    """The findings on one FMU.

    Parameters
    ----------
    path : Path
    fmi : int   2 or 3
    kinds : tuple of str   "cs" and / or "me"
    problems : tuple of str   FMPy's findings (empty: none)
    exported : tuple of str   symbols the binary exports
    non_fmi : tuple of str   exported symbols that are not FMI functions (should be empty)
    rebuilt : bool or None   the sources rebuilt with FMPy's CMake build (None: not tried)
    rebuild_message : str
    """

    path: Path
    fmi: int
    kinds: tuple[str, ...]
    problems: tuple[str, ...]
    exported: tuple[str, ...]
    non_fmi: tuple[str, ...]
    rebuilt: bool | None = None
    rebuild_message: str = ""

    @property
    def ok(self) -> bool:
        """No problem found (and the rebuild worked, when tried)."""
        return not self.problems and not self.non_fmi and self.rebuilt is not False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"fmu": str(self.path), "fmi": self.fmi, "kinds": list(self.kinds), "ok": self.ok,
                "problems": list(self.problems), "exported_functions": len(self.exported),
                "non_fmi_symbols": list(self.non_fmi), "rebuilt": self.rebuilt,
                "rebuild_message": self.rebuild_message}


def validate(path: str | Path, rebuild: bool = False) -> Validation:
    """Validate an FMU.

    Parameters
    ----------
    path : path   the ``.fmu``
    rebuild : bool   also rebuild the binary from ``sources/`` with FMPy's CMake build

    Returns
    -------
    Validation
    """
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: FMU does not exist")
    try:
        md = read_model_description(str(p), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions for broken archives
        raise InputError(f"{p}: not a readable FMU ({exc})") from None
    fmi = 3 if md.fmiVersion.startswith("3") else 2
    kinds = tuple(k for k, el in (("cs", md.coSimulation), ("me", md.modelExchange)) if el)
    mid = (md.coSimulation or md.modelExchange).modelIdentifier
    problems = tuple(validate_fmu(str(p)))
    lib_name = f"binaries/{build.platform_folder(fmi)}/{mid}.so"
    with tempfile.TemporaryDirectory(prefix="fs-validate-") as tmp:
        with zipfile.ZipFile(p) as zf:
            if lib_name not in zf.namelist():
                return Validation(p, fmi, kinds, problems + (f"no binary {lib_name}",), (), ())
            zf.extractall(tmp)
        exported = tuple(build.exported_symbols(Path(tmp) / lib_name))
        non_fmi = tuple(s for s in exported if not s.startswith(f"fmi{fmi}"))
        rebuilt, msg = None, ""
        if rebuild:
            rebuilt, msg = _rebuild(Path(tmp), Path(tmp) / lib_name, exported)
    return Validation(p, fmi, kinds, problems, exported, non_fmi, rebuilt, msg)


def _rebuild(unzipped: Path, lib: Path, exported: tuple[str, ...]) -> tuple[bool, str]:
    """Rebuild the binary from sources with FMPy's build (as ``fmpy compile``)."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        return False, "cmake is not installed: the rebuild could not be tried"
    lib.unlink()
    with tempfile.TemporaryDirectory(prefix="fs-rebuild-") as bdir, build.captured_output() as log:
        try:
            build_platform_binary(unzipped, build_dir=bdir)
        except Exception as exc:  # noqa: BLE001 - report any build failure as a finding
            tail = log.read_text(errors="replace").strip().splitlines()[-3:]
            return False, f"fmpy's build failed: {exc} ({' / '.join(tail)})"
    if not lib.is_file():
        return False, f"fmpy's build wrote no {lib.name}"
    again = tuple(build.exported_symbols(lib))
    if again != exported:
        diff = sorted(set(again) ^ set(exported))
        return False, f"the rebuilt library exports other symbols: {diff[:5]}"
    return True, f"rebuilt from sources with fmpy's CMake build: {len(again)} FMI functions"
