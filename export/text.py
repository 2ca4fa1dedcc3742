"""Text that reaches the generated sources and XML of an FMU: C string literals, identifiers,
XML-safe and display-safe strings.

A boom file's path, a joint file's name or any other string a user controls is never
written into C except as a string literal made by :func:`c_string`, whose bytes are
printable ASCII other than the backslash, the quote and the question mark (which could
start a trigraph); everything else is a three-digit octal escape.  No user text goes into
a C comment.  Identifiers (the model identifier, the FMU's variable names) are checked
against ASCII patterns and refused otherwise.  In XML, ``xml.etree`` escapes ``&``, ``<``,
``>`` and quotes; :func:`xml_safe` removes what XML 1.0 cannot hold at all (control
characters, lone surrogates, U+FFFE / U+FFFF) by writing them as visible ``\\x..`` /
``\\u....`` escapes.

Examples
--------
>>> c_string('a*/\\n"??/')
'"a*/\\\\012\\\\042\\\\077\\\\077/"'
>>> xml_safe("x\\x01y")
'x\\\\x01y'
>>> c_identifier("boom_1")
'boom_1'
"""

from __future__ import annotations

import re

from joints.errors import InputError

#: what a C identifier (and an FMI modelIdentifier) is: ASCII only
C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: an FMU variable name of this exporter: structured ASCII names such as
#: ``link[2].coulomb[1].fc``, ``der(x[1])``, ``gravity.g``
VARIABLE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_\[\]().,]*")
_SAFE_C = frozenset(range(0x20, 0x7F)) - {ord("\\"), ord('"'), ord("?")}


def c_string(s: str) -> str:
    """A C string literal holding the UTF-8 bytes of ``s``, safe against any content.

    Printable ASCII is kept except ``\\``, ``"`` and ``?`` (``??/`` is a trigraph); these and
    every other byte (newlines, NUL, UTF-8 of non-ASCII text) is a three-digit octal escape, which
    ends after three digits so a following character cannot extend it.

    Parameters
    ----------
    s : str

    Returns
    -------
    str
        The literal, with its quotes.
    """
    try:
        # surrogateescape: a path with bytes that are not UTF-8 (os.fsdecode) keeps them
        raw = str(s).encode("utf-8", "surrogateescape")
    except UnicodeEncodeError:  # a lone surrogate that surrogateescape cannot map
        raw = str(s).encode("utf-8", "backslashreplace")
    return '"' + "".join(chr(b) if b in _SAFE_C else f"\\{b:03o}" for b in raw) + '"'


def c_identifier(s: str, what: str = "identifier") -> str:
    """``s`` when it is an ASCII C identifier, else an :class:`InputError` naming ``what``."""
    if not isinstance(s, str) or not C_IDENTIFIER.fullmatch(s):
        raise InputError(f"export: {what} must be a C identifier (ASCII letters, digits, "
                         f"'_'), got {display(str(s))!r}")
    return s


def variable_name(s: str) -> str:
    """``s`` when it is a structured ASCII variable name, else an :class:`InputError`."""
    if not isinstance(s, str) or not VARIABLE_NAME.fullmatch(s):
        raise InputError(f"export: FMU variable name {display(str(s))!r} is not a structured "
                         "ASCII name")
    return s


def _legal_xml(ch: str) -> bool:
    o = ord(ch)
    return (o in (0x9, 0xA, 0xD) or 0x20 <= o <= 0xD7FF or 0xE000 <= o <= 0xFFFD
            or 0x10000 <= o <= 0x10FFFF)


def xml_safe(s: str) -> str:
    """``s`` with every character XML 1.0 cannot hold written as a visible escape.

    Tabs and newlines are legal (the serializer escapes them in attributes); C0 controls,
    lone surrogates (undecodable bytes of a path), U+FFFE and U+FFFF become ``\\xNN`` /
    ``\\uNNNN``.  Markup characters are left to the XML serializer.
    """
    return "".join(ch if _legal_xml(ch) else
                   (f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")
                   for ch in str(s))


def display(s: str) -> str:
    """``s`` on one line, for HTML, XML descriptions and messages: controls, line breaks and
    characters that cannot be encoded are written as ``\\x..`` / ``\\u....`` escapes."""
    out = []
    for ch in str(s):
        o = ord(ch)
        if ch.isprintable() and not 0xD800 <= o <= 0xDFFF and o not in (0xFFFE, 0xFFFF):
            out.append(ch)
        elif o < 0x100:
            out.append(f"\\x{o:02x}")
        else:
            out.append(f"\\u{o:04x}" if o <= 0xFFFF else f"\\U{o:08x}")
    return "".join(out)

