"""``fs_laws.h``: the C of every registered law, assembled from the law registry.

Each law class of :mod:`joints.laws` carries its code (``C_CODE``) and the C statements of
its case (``C_CASE``); this module writes them, with the facts the core checks (parameter
counts and names, sign limits, switches), into one header that ``boom_core.c`` includes.
Nothing here knows a law by name: a law added to the registry reaches the compiled path and
every FMU through this header.

The header is generated, never edited, and never stored in the repository: the compiled path
and ``export`` write it beside the hand-written core when they build.
"""

from __future__ import annotations

import textwrap

from joints.laws.base import TERM_TYPES, Term, by_code

#: the name of the generated header
NAME = "fs_laws.h"
#: ``mode`` value that makes a law decide its piece from the state (not a Model Exchange mode)
MODE_STATE = 2
SWITCH_CODES = {None: 0, "v": 1, "x": 2}


def nparam() -> int:
    """Parameter slots per term in the C core: the most any registered law has."""
    return max(len(cls.PARAMS) for cls in TERM_TYPES.values())


def enum_name(cls: type[Term]) -> str:
    """The C enum constant of a law: ``FS_`` and its type in capitals."""
    return "FS_" + cls.type.upper()


def _c_string(text: str) -> str:
    # law names and parameter names are identifiers of the registry (checked below), so a
    # plain literal is safe; refuse anything else rather than escape it
    if not text.replace("_", "").isalnum() or not text.isascii():
        raise ValueError(f"law registry: {text!r} is not an identifier")
    return f'"{text}"'


def _switch_fn(name: str, ret: str, laws: list[type[Term]], value: object, default: str,
               args: str = "int code") -> str:
    lines = [f"static inline {ret} {name}({args})", "{", "    switch (code) {"]
    for cls in laws:
        lines.append(f"    case {enum_name(cls)}: return {value(cls)};")  # type: ignore[operator]
    lines += ["    default: return " + default + ";", "    }", "}"]
    return "\n".join(lines)


def _only_zero(code: str, part: str) -> bool:
    """True when a law's case sets ``*part`` once, to the literal ``0.0``, as a statement."""
    stmts = [ln.strip() for ln in code.splitlines() if f"*{part}" in ln]
    return stmts == [f"*{part} = 0.0;"]


def _batch_fn(laws: list[type[Term]]) -> str:
    """The batch loops: one law's case inlined in a loop over its terms (no dispatch).

    For each memoryless law and each variant (its links' first term or not, with the
    dissipative part summed or not) a function of its own, and ``fs_batch_get`` to look one
    up once (a plan keeps the pointer).
    """
    args = ("int n, const int *restrict link, const double *restrict p_all,\n"
            "    const double *restrict d_all, const double *restrict w_all, double *restrict f,\n"
            "    double *restrict diss_sum")
    lines = [
        "/* Forces of n memoryless terms of one type, the law's case inlined in one loop: term",
        " * i has its parameters at p_all + fs_law_nparam(type) * i and acts on link link[i], at",
        " * d[link[i]], w[link[i]]; it adds cons + diss to f[link[i]] and, in the variants with",
        " * the split, diss to diss_sum[link[i]] (the dissipative part, for the energy balance),",
        " * in the same floating point operations as fs_term_force under FS_MODE_STATE.  A link",
        " * takes at most one term of a call (the arrays do not alias).  In the first-term",
        " * variants the terms are their links' first: they set the sums (0.0 + part) instead",
        " * of adding to them, as adding to sums set to zero would. */",
        f"typedef void (*fs_batch_fn)({args});",
    ]
    head = ["const int j_ = link[i];",
            "const double *p = p_all + (size_t)NP_ * i;",
            "const double d = d_all[j_], w = w_all[j_], reg = 0.0;",
            "const int mode = FS_MODE_STATE;",
            "double c_, s_, r, *cons = &c_, *diss = &s_;",
            "(void)d; (void)w; (void)mode; (void)reg; (void)r;"]
    table = []
    for c in laws:
        if c.N_STATES:
            continue
        case = textwrap.indent(textwrap.dedent(c.C_CASE).strip("\n"), " " * 8).splitlines()
        # a part the law sets to a literal 0.0 and nowhere else adds nothing: the sums start
        # at +0.0 and never become -0.0, so leaving out "+ 0.0" changes no bit
        zero = {part: _only_zero(c.C_CASE, part) for part in ("cons", "diss")}
        total = ("c_" if zero["diss"] else "s_" if zero["cons"] else "c_ + s_")
        names = []
        for first in (True, False):
            for split in (True, False):
                law = enum_name(c).lower().removeprefix("fs_")
                name = f"fs_batch_{law}_{'first' if first else 'later'}{'_split' if split else ''}"
                names.append(name)
                lines.append(f"/* {c.type} ({', '.join(c.PARAMS)}): "
                             f"{'first' if first else 'later'} terms, "
                             f"{'with' if split else 'without'} the split */")
                lines.append(f"static inline void {name}({args})")
                lines.append("{")
                lines.append("    int i;")
                if not split or (not first and zero["diss"]):   # diss_sum not written
                    lines.append("    (void)diss_sum;")
                lines.append("    for (i = 0; i < n; ++i) {")
                lines += ["        " + h.replace("NP_", str(len(c.PARAMS))) for h in head]
                lines += case
                # the first term of every link starts its sums (0.0 + part, as from zero)
                op = "= 0.0 +" if first else "+="
                lines.append(f"        f[j_] {op} " + (f"({total});" if first and "+" in total
                                                      else f"{total};"))
                if split and first:
                    lines.append("        diss_sum[j_] = " + ("0.0;" if zero["diss"] else
                                                            "0.0 + s_;"))
                elif split and not zero["diss"]:
                    lines.append("        diss_sum[j_] += s_;")
                lines.append("    }")
                lines.append("}")
        table.append((c, names))
    lines += [
        "/* The batch loop of a law (first: its links' first terms; split: the dissipative part",
        " * summed too), or NULL for a type without one (a memory law, an unknown code). */",
        "static inline fs_batch_fn fs_batch_get(int type, int first, int split)",
        "{",
        "    const int v = 2 * !first + !split;",
        "    switch (type) {",
    ]
    for c, names in table:
        lines.append(f"    case {enum_name(c)}: return v == 0 ? {names[0]} : v == 1 ? {names[1]} "
                     f": v == 2 ? {names[2]} : {names[3]};")
    lines += ["    default: return 0;", "    }", "}"]
    return "\n".join(lines)


def header() -> str:
    """The text of ``fs_laws.h`` for the laws registered now."""
    laws = sorted(by_code().values(), key=lambda c: c.C_CODE)
    n = nparam()
    pre = [
        "/* fs_laws.h -- the joint laws of the C core, generated from the law registry",
        " * (joints.laws); do not edit.  Every law reads p[0..] in the order of its PARAMS. */",
        "#ifndef FS_LAWS_H",
        "#define FS_LAWS_H",
        "",
        "#include <math.h>",
        "",
        f"#define FS_NPARAM {n}",
        "/* mode argument of fs_term_force: decide the piece from the state */",
        f"#define FS_MODE_STATE {MODE_STATE}",
        "/* where a law switches pieces: nowhere, in a band of the velocity, of the displacement */",
        "enum fs_switch { FS_SWITCH_NONE = 0, FS_SWITCH_V = 1, FS_SWITCH_X = 2 };",
        "",
        "enum fs_term_type {",
        ",\n".join(f"    {enum_name(c)} = {c.C_CODE}" for c in laws),
        "};",
    ]
    out = [
        _switch_fn("fs_law_known", "int", laws, lambda c: 1, "0"),
        _switch_fn("fs_law_nparam", "int", laws, lambda c: len(c.PARAMS), "0"),
        _switch_fn("fs_law_nstate", "int", laws, lambda c: c.N_STATES, "0"),
        _switch_fn("fs_law_name", "const char *", laws, lambda c: _c_string(c.type), '"unknown"'),
        _switch_fn("fs_law_switch", "int", laws, lambda c: SWITCH_CODES[c.SWITCH.variable if c.SWITCH
                                                                          else None], "0"),
        _switch_fn("fs_law_band_slot", "int", laws,
                   lambda c: c.PARAMS.index(c.SWITCH.band_param) if c.SWITCH else -1, "-1"),
        _switch_fn("fs_law_switch_label", "const char *", laws,
                   lambda c: _c_string(c.SWITCH.label) if c.SWITCH else '"switch"', '"switch"'),
    ]
    # parameter names and sign limits: a switch over the law, then over the slot
    for fname, ret, val, default in (
            ("fs_law_param_name", "const char *", lambda c, i: _c_string(c.PARAMS[i]), '"?"'),
            ("fs_law_nonneg", "int", lambda c, i: int(c.PARAMS[i] in c.NONNEGATIVE), "0")):
        lines = [f"static inline {ret} {fname}(int code, int slot)", "{", "    switch (code) {"]
        for c in laws:
            cases = " ".join(f"if (slot == {i}) return {val(c, i)};" for i in range(len(c.PARAMS)))
            lines.append(f"    case {enum_name(c)}: {cases} break;")
        lines += ["    default: break;", "    }", f"    return {default};", "}"]
        out.append("\n".join(lines))
    body = [
        "/* One term's force split into its conservative and dissipative parts [N] at the link",
        " * state d [m], w [m/s].  mode: FS_MODE_STATE, or -1, 0, 1 for the piece of a Model",
        " * Exchange mode (below, inside, above the switch band); reg [m/s]: the band of an ideal",
        " * velocity step under a mode.  A law with memory (fs_law_nstate > 0) reads its internal",
        " * states z[0..nstate) and gives its whole force in *cons; with dz != NULL it also sets",
        " * their rates dz[0..nstate).  An unknown type gives NaN (fs_check refuses it first). */",
        "static inline void fs_term_force(int type, const double *p, double d, double w,",
        "                                 const double *z, int mode, double reg, double *cons,",
        "                                 double *diss, double *dz)",
        "{",
        "    double r;",
        "    (void)d; (void)w; (void)z; (void)dz; (void)mode; (void)reg; (void)r;",
        "    switch (type) {",
    ]
    for c in laws:
        body.append(f"    case {enum_name(c)}: {{  /* {c.type}: {', '.join(c.PARAMS)} */")
        body += textwrap.indent(textwrap.dedent(c.C_CASE).strip("\n"), " " * 8).splitlines()
        if c.N_STATES and c.C_RATE.strip():
            body.append("        if (dz) {")
            body += textwrap.indent(textwrap.dedent(c.C_RATE).strip("\n"), " " * 12).splitlines()
            body.append("        }")
        body.append("        return;")
        body.append("    }")
    body += ["    default:", "        *cons = NAN;", "        *diss = NAN;", "    }", "}"]
    out.append("\n".join(body))
    out.append(_batch_fn(laws))
    power = [
        "/* Rate of the energy stored in a memory law's internal states [W], sum dU/dz_i dz_i,",
        " * at states z and rates dz; 0 for a memoryless law. */",
        "static inline double fs_term_power(int type, const double *p, const double *z,",
        "                                   const double *dz)",
        "{",
        "    double pw = 0.0, *pst = &pw;",
        "    (void)p; (void)z; (void)dz;",
        "    switch (type) {",
    ]
    for c in laws:
        if not c.N_STATES:
            continue
        power.append(f"    case {enum_name(c)}: {{  /* {c.type} */")
        power += textwrap.indent(textwrap.dedent(c.C_POWER).strip("\n"), " " * 8).splitlines()
        power.append("        break;")
        power.append("    }")
    power += ["    default:", "        break;", "    }", "    return *pst;", "}"]
    out.append("\n".join(power))
    return "\n".join(pre) + "\n\n" + "\n\n".join(out) + "\n\n#endif\n"
