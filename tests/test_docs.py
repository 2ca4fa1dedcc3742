"""The documentation in docs/ against the code: its examples load, and no verb, option or term
type is missing from it."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from cases.cli import build_parser
from joints.io.jointfile import load_joint
from joints.laws.terms import TERM_TYPES
from structure.boomfile import load_boom

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _read(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


def _example(doc: str, marker: str, lang: str) -> str:
    """The fenced ``lang`` block that follows ``<!-- example: marker -->`` in ``doc``."""
    m = re.search(rf"<!-- example: {re.escape(marker)} -->\s*```{lang}\n(.*?)^```", _read(doc),
                  re.S | re.M)
    assert m, f"{doc}: no ```{lang} block after <!-- example: {marker} -->"
    return m.group(1)


def _section(text: str, heading: str, level: int) -> str:
    """The text under a heading line ``heading`` up to the next heading of that level or above."""
    lines = text.splitlines()
    start = lines.index(heading)  # ValueError: the heading is missing
    stop = next((i for i in range(start + 1, len(lines))
                 if re.match(rf"#{{1,{level}}} ", lines[i])), len(lines))
    return "\n".join(lines[start + 1:stop])


def _verbs() -> dict[str, argparse.ArgumentParser]:
    """The verbs ``forcestate --help`` lists, with their parsers."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_example_joint_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "joint.json"
    path.write_text(_example("joint-file.md", "joint file", "json"))
    joint = load_joint(path)
    assert joint.surface is not None and joint.table is not None
    assert joint.surface.types() == ["linear", "cubic", "coulomb"]
    assert joint.test_mass is not None and joint.test_mass.value == 2.0
    # the text says the table's cells are the surface at the centres (42.5 N at the corner)
    for x in joint.table.x:
        for v in joint.table.v:
            assert float(joint.table.force(x, v)) == pytest.approx(float(joint.surface.force(x, v)),
                                                                   abs=1e-9)
    assert float(joint.surface.force(0.003, 0.1)) == pytest.approx(42.5, abs=1e-12)


def test_example_boom_file_loads(tmp_path: Path) -> None:
    (tmp_path / "joint.json").write_text(_example("joint-file.md", "joint file", "json"))
    path = tmp_path / "boom.toml"
    path.write_text(_example("boom-file.md", "boom file", "toml"))
    boom = load_boom(path)
    assert boom.n_nodes == 4 and boom.base == "free" and boom.base_mass == 120.0
    assert [lk.kind for lk in boom.links] == ["joint", "joint", "linear", "joint"]
    assert type(boom.links[1].law).__name__ == "Table"
    assert boom.g_eff == pytest.approx(4.905)  # as the text after the example says


def test_every_verb_and_option_is_in_cli_md() -> None:
    text = _read("cli.md")
    verbs = _verbs()
    assert verbs, "the parser has no verbs"
    for verb, sub in verbs.items():
        section = _section(text, f"## `{verb}`", 2)
        for action in sub._actions:
            for opt in action.option_strings:
                if opt in ("-h", "--help"):
                    continue
                assert f"`{opt}" in section or f"{opt} " in section, \
                    f"docs/cli.md: section `{verb}` does not name its option {opt}"
            if not action.option_strings and action.dest != "help":
                name = action.metavar or action.dest
                assert f"`{name}`" in section, \
                    f"docs/cli.md: section `{verb}` does not name its argument {name}"


def test_every_term_type_is_in_joint_file_md() -> None:
    text = _section(_read("joint-file.md"), "## Term types", 2)
    for kind, cls in TERM_TYPES.items():
        entry = _section(text, f"### `{kind}`", 3)
        for p in cls.PARAMS:
            row = next((ln for ln in entry.splitlines() if ln.startswith(f"| `{p}` |")), None)
            assert row is not None, f"docs/joint-file.md: `{kind}` lists no parameter {p}"
            assert f"`{cls.UNITS[p]}`" in row, \
                f"docs/joint-file.md: `{kind}` parameter {p} is not in {cls.UNITS[p]}"
            if p in cls.NONNEGATIVE:
                assert ">= 0" in row, f"docs/joint-file.md: `{kind}` {p} must say >= 0"


def test_index_links_every_page() -> None:
    index = _read("README.md")
    pages = sorted(p.name for p in DOCS.glob("*.md") if p.name != "README.md")
    for page in pages:
        assert f"]({page})" in index, f"docs/README.md does not link {page}"


def _anchors(text: str) -> set[str]:
    """Heading anchors as GitHub makes them: lower case, punctuation dropped, spaces to '-'."""
    out = set()
    for line in text.splitlines():
        m = re.match(r"#+ (.*)", line)
        if m:
            out.add(re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-"))
    return out


def test_relative_links_resolve() -> None:
    for page in DOCS.glob("*.md"):
        text = page.read_text()
        for target, anchor in re.findall(r"\]\(([^)#\s]*\.md|)(?:#([^)]*))?\)", text):
            if not target and not anchor:
                continue
            doc = DOCS / target if target else page
            assert doc.exists(), f"{page.name}: link to missing {target}"
            if anchor:
                assert anchor in _anchors(doc.read_text()), \
                    f"{page.name}: link to missing heading {target}#{anchor}"


@pytest.mark.parametrize("word", [r"\bissues?\b", r"\bas before\b", r"\bsessions?\b",
                                  r"\bchecker\b"])
def test_no_history_or_process_words(word: str) -> None:
    for page in DOCS.glob("*.md"):
        hit = re.search(word, page.read_text(), re.I)
        assert hit is None, f"{page.name}: {hit.group(0)!r}"
