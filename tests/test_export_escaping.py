"""No text of a user's file or path reaches the generated C or XML of an FMU unescaped.

The boom file's path and the joint files' names are the strings a user controls that reach
``boom_data.h`` and the documentation; model names and descriptions reach the XML.  The
header is checked by structure (outside string literals it is the header of a harmless
name, its comments are the fixed ones), the literals by the C compiler itself (a small
program prints ``FS_DATA_SOURCE`` and must print the path's bytes), and the XML by the
expat parser (which refuses anything XML 1.0 cannot hold).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from export.datagen import c_double, data_header
from export.model_description import build_description, model_description
from export.package import export_fmu
from export.text import c_identifier, c_string, display, xml_safe
from export.validate import validate
from export.variables import layout
from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from structure.boom import Boom, Link
from structure.native import core_sources

HOSTILE = ["*/", "\n", "\r", '"', "'", "<", ">", "&", "\\", "??/", "??=", "/*", "//", "%s",
           "\t", "]]>", "é", "\u2028", "\U0001f600", "\x01", "\x7f", "#include", "@FS_TOKEN@"]
# NUL-free text with the hostile pieces mixed in (NUL cannot be in a path or a TOML string)
texts = st.lists(st.one_of(st.sampled_from(HOSTILE),
                           st.text(st.characters(blacklist_categories=("Cs",),
                                                 blacklist_characters="\x00"), max_size=8)),
                 max_size=8).map("".join)

CLI = (sys.executable, "-m", "cases.cli")
_LITERAL = re.compile(r'"(?:[^"\\\n]|\\.)*"')
_COMMENT = re.compile(r"/\*.*?\*/", re.S)


def _boom(source: str, joint_source: str = "inline", k: float = 4000.0, m: float = 1.0) -> Boom:
    return Boom((m, 0.5), (Link(Surface((Linear(k=k, c=1.5), Coulomb(fc=2.0, v_slip=0.01))),
                                source=joint_source),
                           Link(Surface((Linear(k=2500.0, c=0.8),)), kind="linear")),
                source=source)


def _unescape(literal: str) -> bytes:
    """The bytes of a C string literal made by c_string (octal escapes only)."""
    body = literal[1:-1]
    assert re.fullmatch(r"(?:[ !#-/0-9:-~]|\\[0-7]{3})*", body.replace("?", "")), literal
    assert "?" not in body and "\\\\" not in body
    return re.sub(rb"\\([0-7]{3})", lambda m: bytes([int(m.group(1), 8)]),
                  body.encode("ascii"))


def _skeleton(header: str) -> tuple[str, list[str]]:
    """The header with its string literals blanked, and its comments (in that blanked text)."""
    blank = _LITERAL.sub('""', header)
    return blank, _COMMENT.findall(blank)


@settings(max_examples=150, deadline=None)
@given(source=texts, joint=texts)
def test_no_user_text_outside_string_literals_of_the_header(source, joint):
    ref = data_header(layout(_boom("plain.toml"), fmi=2, kind="cs"), 1e-4, "plain.toml")
    header = data_header(layout(_boom(source, joint), fmi=2, kind="cs"), 1e-4, source)
    # no raw byte beyond printable ASCII and newline: every other byte is an octal escape
    assert re.fullmatch(r"[\n -~]*", header)
    blank, comments = _skeleton(header)
    ref_blank, ref_comments = _skeleton(ref)
    assert blank == ref_blank  # outside literals the header does not depend on the text
    assert comments == ref_comments  # comments are the fixed ones
    literals = _LITERAL.findall(header)
    src_def = re.search(r'#define FS_DATA_SOURCE ("(?:[^"\\\n]|\\.)*")\n', header)
    assert src_def is not None
    assert _unescape(src_def.group(1)) == (source or "(in memory)").encode()
    for lit in literals:
        _unescape(lit)  # only safe characters and complete octal escapes


@settings(max_examples=100, deadline=None)
@given(name=texts, description=texts)
def test_model_description_text_is_escaped_and_legal_xml(name, description):
    lay = layout(_boom("b.toml"), fmi=3, kind="cs")
    xml = model_description(lay, "boom", name, description, "{tok}", 1e-4, ["a.c"],
                            generation_time="2000-01-01T00:00:00Z")
    root = ET.fromstring(xml.encode("utf-8"))  # expat refuses XML 1.0's illegal characters
    assert root.get("modelName") == xml_safe(name)
    assert root.get("description") == xml_safe(description)
    # markup of the text never appears raw: the only '<' are those of the elements
    assert xml.count("<") == sum(1 for _ in root.iter()) * 2 - _empty_elements(xml) + 1


def _empty_elements(xml: str) -> int:
    return xml.count("/>")


@settings(max_examples=200, deadline=None)
@given(x=st.floats(allow_nan=False, allow_infinity=False))
def test_c_double_reads_back_exactly(x):
    s = c_double(x)
    assert re.fullmatch(r"-?[0-9.e+-]+", s) and float(s) == x


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_c_double_refuses_non_finite(bad):
    with pytest.raises(InputError, match="non-finite"):
        c_double(bad)


@pytest.mark.parametrize("ident", ["", "1a", "a-b", "é", "a b", "a\n", "a*/", "boom\u0661"])
def test_identifiers_are_ascii_c_identifiers(ident):
    with pytest.raises(InputError, match="C identifier"):
        c_identifier(ident)
    with pytest.raises(InputError, match="C identifier"):
        build_description(ident, ["a.c"])
    lay = layout(_boom("b.toml"), fmi=2, kind="cs")
    with pytest.raises(InputError, match="C identifier"):
        model_description(lay, ident, "m", "d", "{t}", 1e-4, [])


def test_non_utf8_path_bytes_survive_as_escapes():
    raw = b"/tmp/\xff\xfe*/\n"
    source = os.fsdecode(raw)  # lone surrogates, as Python gives such a path
    assert _unescape(c_string(source)) == raw
    assert "\udcff" not in display(source) and "\n" not in display(source)
    ET.fromstring(f'<a b="{xml_safe(source)}"/>'.encode())


# -- the compiler reads the literal back as the path's bytes ------------------------------------
def _compile_and_print_source(header: str, tmp: Path) -> bytes:
    for name, data in core_sources().items():
        (tmp / name).write_bytes(data)
    (tmp / "boom_data.h").write_text(header)
    (tmp / "p.c").write_text('#include <stdio.h>\n#include "boom_data.h"\n'
                             'int main(void){ fputs(FS_DATA_SOURCE, stdout); '
                             'return (int)(fs_data_mass[0] == 0.0); }\n')
    exe = tmp / "p"
    proc = subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-Wno-unused-variable",
                           "-Wno-unused-const-variable", "-Wtrigraphs", "-I", str(tmp),
                           "-o", str(exe), str(tmp / "p.c")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-1500:]
    return subprocess.run([str(exe)], capture_output=True, check=True).stdout


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(source=texts)
def test_compiler_reads_the_source_literal_back(source, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lit")
    header = data_header(layout(_boom(source), fmi=2, kind="cs"), 1e-4, source)
    assert _compile_and_print_source(header, tmp) == (source or "(in memory)").encode()


# -- the whole export from hostile folders -----------------------------------------------------
BOOM_TOML = """\
[boom]
base = "fixed"
[[boom.node]]
mass = 1.0
joint = "{joint}"
[[boom.node]]
mass = 0.5
k = 2500.0
c = 0.8
[gravity]
g = 0.0
"""

# a payload that, if it left a comment, compiles to a constructor run when the library loads
PAYLOAD = ('x*\\\n/\nstatic void __attribute__((constructor)) pwn(void){ extern int '
           'puts(const char*); puts("PWNED"); }\n#define JUNK ')


def _write_boom(folder: Path, boom_name: str = "boom.toml", joint_name: str = "j.json") -> Path:
    from joints.io.jointfile import Joint, save_joint

    folder.mkdir(parents=True, exist_ok=True)
    save_joint(Joint(surface=Surface((Linear(k=4000.0, c=1.5),))), folder / joint_name)
    toml_joint = joint_name.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    (folder / boom_name).write_text(BOOM_TOML.format(joint=toml_joint))
    return folder / boom_name


def _check_fmu(fmu: Path, path_text: str) -> None:
    with zipfile.ZipFile(fmu) as zf:
        header = zf.read("sources/boom_data.h").decode("ascii")
        xml = zf.read("modelDescription.xml")
        doc = zf.read("documentation/index.html").decode("utf-8")
        json.loads(zf.read("documentation/boom.json"))
    ET.fromstring(xml)
    assert re.fullmatch(r"[\n -~]*", header)
    blank, comments = _skeleton(header)
    assert all("PWNED" not in c and "\\" not in c for c in comments)
    assert "PWNED" not in blank and "constructor" not in blank
    assert "\n" not in display(path_text) and display(path_text) in doc.replace("&quot;", '"') \
        .replace("&#x27;", "'").replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")


@pytest.mark.parametrize("folder", [
    "evil*/\n int pwn;",           # closes a comment, then code on a new line
    PAYLOAD,                        # backslash-newline splice closes '*' + '/' across lines
    "t??/\n/ int x;",               # a trigraph backslash splice (C99 has trigraphs)
])
def test_export_from_a_hostile_folder_builds_and_runs_no_injected_code(tmp_path, folder):
    boom = _write_boom(tmp_path / folder, "*b.toml", "j*/\n\"k\".json")
    out = tmp_path / "e.fmu"
    proc = subprocess.run([*CLI, "export", str(boom), "-o", str(out), "--step", "1e-3"],
                          capture_output=True, text=True, env=_env())
    assert proc.returncode == 0, proc.stderr
    _check_fmu(out, str(boom))
    run = subprocess.run([*CLI, "cosim", str(out), "--t-end", "0.01",
                          "-o", str(tmp_path / "r.csv")], capture_output=True, text=True,
                         env=_env())
    assert run.returncode == 0, run.stderr
    assert "PWNED" not in run.stdout + run.stderr


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


folder_names = st.lists(st.one_of(st.sampled_from([h for h in HOSTILE if h != "\x00"]),
                                  st.text(st.characters(blacklist_categories=("Cs",),
                                                        blacklist_characters="\x00/"),
                                          min_size=1, max_size=6)),
                        min_size=1, max_size=5).map("".join).map(
    lambda s: s.replace("/", "_")).filter(lambda s: s not in (".", "..")
                                          and len(s.encode()) < 120)


@settings(max_examples=4, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(folder=folder_names, k=st.floats(1.0, 1e6), m=st.floats(1e-3, 1e3))
def test_export_of_random_hostile_paths_validates(folder, k, m, tmp_path_factory):
    from structure.boomfile import load_boom

    base = tmp_path_factory.mktemp("hostile")
    boom_path = _write_boom(base / folder)
    boom = load_boom(boom_path)
    boom = Boom((m, 0.5), boom.links, source=boom.source)
    res = export_fmu(boom, base / "x.fmu", step=1e-3)
    assert validate(res.path).ok
    _check_fmu(res.path, str(boom_path))
