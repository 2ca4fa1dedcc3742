"""forcestate.cases: runnable studies (``forcestate case NAME``) and the command line.

Each study is a subpackage ``cases/<name>/`` whose ``__init__`` defines
``run(out: pathlib.Path, quick: bool = False, progress=None) -> dict`` and a one-line
module docstring; it writes PNG figures, ``summary.json`` and ``report.md`` into ``out``.
"""
