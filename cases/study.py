"""What every study shares: progress messages, markdown tables, the figure list of a report.

A study is a package of ``cases/`` with ``run(out, quick, progress) -> summary`` that writes
PNG figures, ``summary.json`` and ``report.md`` into ``out`` (``forcestate case NAME``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: told about each stage of a study; None: quiet
Progress = Callable[[str], None] | None


def say(progress: Progress, msg: str) -> None:
    """Pass a stage message to ``progress`` (nothing when it is None)."""
    if progress is not None:
        progress(msg)


def md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    """A markdown table's lines: the header, the separator, one line per row.

    >>> md_table(["a", "b"], [[1, "x"]])
    ['| a | b |', '|---|---|', '| 1 | x |']
    """
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


@dataclass
class Figures:
    """The figures a study wrote, in order, each with its caption, for ``report.md``."""

    out: Path
    items: list[tuple[str, str]] = field(default_factory=list)

    def add(self, name: str, caption: str) -> str:
        """Register ``out / name`` (already written) with its caption; returns ``name``."""
        if not (self.out / name).is_file():
            raise FileNotFoundError(f"study figure {self.out / name} was not written")
        self.items.append((name, caption))
        return name

    def markdown(self) -> list[str]:
        """``![caption](name)`` lines, a blank line after each."""
        lines: list[str] = []
        for name, caption in self.items:
            lines += [f"![{caption}]({name})", ""]
        return lines
