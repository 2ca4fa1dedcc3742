"""Export a boom as an FMU: sources, data header, model description, binary, zip.

An FMU of a boom holds

* ``modelDescription.xml`` (:mod:`export.model_description`),
* ``binaries/linux64/<id>.so`` (FMI 2.0) or ``binaries/x86_64-linux/<id>.so`` (FMI 3.0),
  compiled here with the system C compiler (:mod:`export.build`),
* ``sources/``: the shared core ``boom_core.c/.h`` copied from ``structure/native`` at export
  time, the generated ``boom_data.h`` (:mod:`export.datagen`), ``fs_instance.c/.h`` and the
  FMI wrapper, plus ``buildDescription.xml`` for FMI 3.0 -- so ``fmpy compile`` rebuilds it
  elsewhere (the FMI headers come from the importing tool, as the standard intends),
* ``documentation/index.html``: the boom summary, the variables and the numerical notes.

The GUID / instantiation token is a hash of the data header (every number of the boom and
every variable) and of the C sources, so two FMUs share a token only if they compute the
same thing.  The FMU needs no Python at run time.

Co-Simulation integrates with the fixed-step RK4 of ``structure.simulate.integrate`` (the same
``fs_step``), so at the same step and input it reproduces ``forcestate simulate`` to
round-off.  Model Exchange exposes the state derivatives; its treatment of Coulomb steps and
deadband contacts is described in ``export/fmi/fs_instance.h`` (modes and event indicators;
ideal Coulomb steps regularised by ``coulomb_v_reg``).
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from export import build
from export.datagen import TOKEN_PLACEHOLDER, data_header
from export.model_description import build_description, model_description
from export.text import c_identifier, c_string, display
from export.variables import Layout, layout
from joints.errors import InputError
from joints.io.files import atomic_open
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.boom import Boom

FMI_DIR = Path(__file__).resolve().parent / "fmi"
KINDS = ("cs", "me")
STATES = ("orbit", "earth")


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_fmu` wrote.

    Parameters
    ----------
    path : Path   the ``.fmu``
    fmi : int   2 or 3
    kind : str   "cs" or "me"
    model_identifier : str
    token : str   GUID / instantiation token
    step : float  [s]   fixed internal RK4 step (Co-Simulation)
    v_reg : float  [m/s]   Model Exchange regularisation of ideal Coulomb steps (0: none needed)
    state : str   "orbit" or "earth" (start values of gravity and state)
    n_inputs : int   node force inputs ``force[1..N]`` (N:
        callers take it for the node count)
    base_input : bool   the FMU also has ``force[0]``, the force on its free base
    n_outputs, n_parameters, n_event_indicators : int
    exported : tuple of str   functions the shared library exports
    compiled : bool   False when the library came from the build cache
    compile_seconds : float  [s]
    """

    path: Path
    fmi: int
    kind: str
    model_identifier: str
    token: str
    step: float
    v_reg: float
    state: str
    n_inputs: int
    base_input: bool
    n_outputs: int
    n_parameters: int
    n_event_indicators: int
    exported: tuple[str, ...]
    compiled: bool
    compile_seconds: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"fmu": str(self.path), "fmi": self.fmi, "kind": self.kind,
                "model_identifier": self.model_identifier, "token": self.token,
                "step": self.step, "v_reg": self.v_reg, "state": self.state,
                "inputs": self.n_inputs, "base_input": self.base_input,
                "outputs": self.n_outputs,
                "parameters": self.n_parameters, "event_indicators": self.n_event_indicators,
                "exported_functions": len(self.exported), "compiled": self.compiled,
                "compile_seconds": self.compile_seconds}


def model_identifier_for(boom: Boom) -> str:
    """A C identifier from the boom file's name (``boom`` for a boom made in memory)."""
    stem = Path(boom.source).stem if boom.source and not boom.source.startswith("<") else "boom"
    ident = re.sub(r"[^A-Za-z0-9_]", "_", stem) or "boom"  # ASCII: FMI needs a C identifier
    return ident if ident[0].isalpha() else f"boom_{ident}"


def _has_ideal_coulomb(boom: Boom) -> list[int]:
    out = []
    for j, lk in enumerate(boom.links, start=1):
        # a velocity step of zero width (ideal friction) that carries a force
        if isinstance(lk.law, Surface) and any(
                t.SWITCH is not None and t.SWITCH.variable == "v"
                and getattr(t, t.SWITCH.band_param) == 0 and float(abs(t.force(0.0, 1.0))) > 0
                for t in lk.law.terms):
            out.append(j)
    return out


def _nominals(boom: Boom, n_state: int, base_free: bool) -> list[float]:
    """State scales for Model Exchange: the smallest length / velocity scale of the laws
    (deadband gaps, microslip widths, table ranges), at most 1 m and 1 m/s."""
    xs, vs = [1.0], [1.0]
    for lk in boom.links:
        law = lk.law
        if isinstance(law, Table):
            xs.append(max(abs(law.x_range[0]), abs(law.x_range[1])))
            vs.append(max(abs(law.v_range[0]), abs(law.v_range[1])))
        else:
            for t in law.terms:
                tx, tv = t.nominals()
                xs += tx
                vs += tv
    xn, vn = min(a for a in xs if a > 0), min(a for a in vs if a > 0)
    nd = n_state // 2
    return [xn] * nd + [vn] * nd


def _internal_nominals(boom: Boom) -> list[float]:
    """Model Exchange scales of the memory laws' internal states [their units, N]: the
    force the law reaches (slip force, saturation) or 1 N."""
    out: list[float] = []
    for lk in boom.links:
        if isinstance(lk.law, Surface):
            for t in lk.law.terms:
                if t.N_STATES:
                    scale = next((float(getattr(t, p)) for p in ("fs",) if p in t.PARAMS
                                  and getattr(t, p) > 0), 1.0)
                    out += [min(scale, 1.0)] * t.N_STATES
    return out


def _start_state(boom: Boom, state: str) -> tuple[Boom, list[float] | None]:
    """The boom as the FMU starts (gravity as in ``forcestate simulate --state``) and x0."""
    if state == "orbit":
        return boom.in_orbit(), None
    if boom.g_eff == 0.0:
        raise InputError(f"{boom.source}: state 'earth' needs gravity (g != 0 and offload < 1)")
    if boom.base == "free":
        raise InputError(f"{boom.source}: state 'earth' needs a fixed base (the FMU does not "
                         "start a free base held in 1 g by its fixture)")
    from structure.statics import equilibrium

    x = np.asarray(equilibrium(boom).x, float).reshape(-1)
    from structure.simulate.integrate import _internal_start

    z = _internal_start(boom, x, "earth")
    return boom, [*x.tolist(), *[0.0] * x.size, *z.tolist()]


def _documentation(boom: Boom, lay: Layout, res: dict[str, Any]) -> str:
    rows = []
    for j, lk in enumerate(boom.links, start=1):
        law = lk.law
        if isinstance(law, Table):
            desc = (f"table {law.x.size} x {law.v.size} cells, x in [{law.x_range[0]:g}, "
                    f"{law.x_range[1]:g}] m, v in [{law.v_range[0]:g}, {law.v_range[1]:g}] m/s, "
                    f"extrapolation {law.extrapolation}")
        else:
            desc = " + ".join(f"{t.type}(" + ", ".join(f"{k}={v:g}" for k, v in t.params.items())
                              + ")" for t in law.terms) or "(no terms)"
        rows.append(f"<tr><td>{j}</td><td>{boom.masses[j - 1]:g}</td><td>{html.escape(lk.kind)}"
                    f"</td><td>{html.escape(display(lk.source))}</td><td>{html.escape(desc)}</td></tr>")
    var_rows = "\n".join(
        f"<tr><td>{html.escape(v.name)}</td><td>{v.vr}</td><td>{v.causality}</td>"
        f"<td>{v.variability}</td><td>{'' if v.start is None else repr(v.start)}</td>"
        f"<td>{v.unit or ''}</td><td>{html.escape(v.description)}</td></tr>"
        for v in lay.variables)
    kind = "Co-Simulation" if lay.kind == "cs" else "Model Exchange"
    notes = (
        f"<p>Co-Simulation integrates with classical RK4 at the fixed internal step "
        f"{res['step']:g} s (as <code>forcestate simulate</code>); a communication step that is "
        "not a multiple of it is cut into equal sub-steps no longer than it. FMI 2.0 input "
        "derivatives (first order) ramp the force linearly across a communication step; "
        "without them the input is held.</p>"
        if lay.kind == "cs" else
        "<p>Model Exchange: between events every Coulomb and deadband term is replaced by the "
        "smooth law of its present mode (slip +, microslip ramp, slip -; contact +, free, "
        "contact -); the modes change at events located by two indicators per term "
        "(w -+ v_s, d -+ gap). Ideal Coulomb steps (v_slip = 0) are regularised to a ramp of "
        f"width coulomb_v_reg = {res['v_reg']:g} m/s. Tables are continuous and need no "
        "events.</p>")
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(res['model_identifier'])}</title></head>
<body>
<h1>Boom FMU {html.escape(res['model_identifier'])}</h1>
<p>FMI {lay.fmi}.0 {kind}, exported by forcestate from {html.escape(display(boom.source))}.
Token {html.escape(res['token'])}. Start: {res['state']} ({'gravity off, at rest' if
res['state'] == 'orbit' else 'gravity on, at the 1 g equilibrium'}).</p>
<h2>Boom</h2>
<p>Base: {boom.base}{f', base mass {boom.base_mass:g} kg' if boom.base == 'free' else ''};
the boom file's gravity g = {boom.g:g} m/s^2 along the boom axis, off-loaded fraction
{boom.offload:g}; the FMU's parameter gravity.g starts at
{lay.by_name['gravity.g'].start:g} m/s^2 ({res['state']}).</p>
<table border="1"><tr><th>node / link</th><th>mass [kg]</th><th>kind</th><th>source</th>
<th>law</th></tr>
{chr(10).join(rows)}
</table>
<p>Link j joins node j-1 (0: the base) to node j; its force f_j(d, w) over d = x_j - x_(j-1),
w = v_j - v_(j-1) acts -f_j on node j and +f_j on node j-1.</p>
<p>Inputs: force[i] [N] is the external force on node i along the boom axis{
'; force[0] [N] is the external force on the free base (node 0), e.g. the push of a '
'spacecraft position or attitude actuator' if boom.base == 'free' else
' (the base is fixed: it has no force input)'}. A FORCES.csv of <code>forcestate simulate</code>
drives the FMU unchanged (<code>forcestate cosim --input</code>).</p>
<h2>Numerics</h2>
{notes}
<p>Errors (bad parameter values, non-finite inputs, a communication point that does not match
the model time, a diverging integration) are reported through the logger with Error; a table
joint leaving its range under extrapolation policy "error" ends the step with Discard
(terminated; last successful time reported). A table joint leaving its range under "clamp" or
"linear" is reported once as a Warning.</p>
<h2>Variables</h2>
<table border="1"><tr><th>name</th><th>vr</th><th>causality</th><th>variability</th>
<th>start</th><th>unit</th><th>description</th></tr>
{var_rows}
</table>
</body></html>
"""


def export_fmu(boom: Boom, path: str | Path, *, fmi: int = 2, kind: str = "cs",
               step: float | None = None, state: str = "orbit", v_reg: float | None = None,
               start: Sequence[float] | None = None, model_identifier: str | None = None,
               use_cache: bool = True) -> ExportResult:
    """Write a boom as an FMU.

    Parameters
    ----------
    boom : Boom
    path : path   the ``.fmu`` to write (atomically)
    fmi : int   2 (default) or 3
    kind : str   "cs" (Co-Simulation, default) or "me" (Model Exchange)
    step : float, optional  [s]   fixed internal RK4 step of Co-Simulation (default
        :func:`structure.simulate.integrate.suggest_dt` of the boom as started)
    state : str   "orbit" (default): gravity parameter 0, at rest, as ``forcestate simulate``;
        "earth": the boom's gravity, starting at its 1 g equilibrium (fixed base)
    v_reg : float, optional  [m/s]   Model Exchange: ramp width replacing ideal Coulomb steps;
        required when the boom has a Coulomb term with v_slip = 0
    start : sequence of float, optional  [m, m/s]   initial state (positions then velocities,
        free base first) instead of the state's default
    model_identifier : str, optional   default from the boom file's name
    use_cache : bool   reuse an identical earlier compilation

    Returns
    -------
    ExportResult
    """
    from structure.simulate.integrate import suggest_dt

    if not isinstance(boom, Boom):
        raise InputError(f"export: boom must be a structure.boom.Boom, got {type(boom).__name__}")
    if kind not in KINDS:
        raise InputError(f"export: kind must be 'cs' or 'me', got {kind!r}")
    if fmi not in (2, 3):
        raise InputError(f"export: fmi must be 2 or 3, got {fmi!r}")
    if state not in STATES:
        raise InputError(f"export: state must be 'orbit' or 'earth', got {state!r}")
    sim, x0 = _start_state(boom, state)
    if start is not None:
        x0 = [float(s) for s in start]
    if step is None:
        step = suggest_dt(sim)
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise InputError(f"export: step must be a finite time > 0 s, got {step!r}")
    if kind == "me":
        for j, lk in enumerate(boom.links, start=1):
            for t in getattr(lk.law, "terms", ()):
                if t.ME_REFUSAL:
                    raise InputError(f"export: link {j} has a {t.type} term: {t.ME_REFUSAL}")
    ideal = _has_ideal_coulomb(boom)
    if v_reg is None:
        if kind == "me" and ideal:
            raise InputError(
                f"export: link(s) {ideal} have ideal Coulomb friction (v_slip = 0); Model "
                "Exchange needs a regularisation: give v_reg (m/s), e.g. --v-reg 1e-4")
        v_reg = 0.0
    if not (isinstance(v_reg, (int, float)) and math.isfinite(v_reg) and v_reg >= 0):
        raise InputError(f"export: v_reg must be a finite speed >= 0 m/s, got {v_reg!r}")
    mid = model_identifier or model_identifier_for(boom)
    c_identifier(mid, "model identifier")

    ns = 2 * (boom.n_nodes + (boom.base == "free"))
    nominal = _nominals(boom, ns, boom.base == "free") if kind == "me" else None
    if nominal is not None:
        nominal += _internal_nominals(boom)
    lay = layout(sim, fmi=fmi, kind=kind, start=x0, v_reg=float(v_reg), nominal=nominal)
    wrapper = f"fmi{fmi}_wrapper.c"
    # boom_core.c is compiled through fs_core.c, which gives it hidden visibility
    c_files = ["fs_core.c", "fs_instance.c", wrapper]
    from structure.native import core_sources

    texts: dict[str, bytes] = {
        **core_sources(),
        "fs_instance.h": (FMI_DIR / "fs_instance.h").read_bytes(),
        "fs_instance.c": (FMI_DIR / "fs_instance.c").read_bytes(),
        "fs_core.c": (FMI_DIR / "fs_core.c").read_bytes(),
        wrapper: (FMI_DIR / wrapper).read_bytes(),
    }
    header = data_header(lay, float(step), boom.source, TOKEN_PLACEHOLDER, float(v_reg))
    h = hashlib.sha256(f"fmi{fmi}/{kind}/{mid}\0".encode() + header.encode())
    for name in sorted(texts):
        h.update(name.encode() + b"\0" + texts[name])
    d = h.hexdigest()
    token = f"{{{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}}}"
    # only the token's own definition: no other text of the header is rewritten
    token_line = f"#define FS_DATA_TOKEN {c_string(TOKEN_PLACEHOLDER)}\n"
    texts["boom_data.h"] = header.replace(
        token_line, f"#define FS_DATA_TOKEN {c_string(token)}\n", 1).encode()

    with tempfile.TemporaryDirectory(prefix="fs-export-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in texts.items():
            (src / name).write_bytes(data)
        res = build.compile_shared(src, c_files, f"{mid}.so", use_cache=use_cache)
        try:
            exported = tuple(build.exported_symbols(res.library))
            stray = [s for s in exported if not s.startswith(f"fmi{fmi}")]
            if stray:
                raise InputError(f"export: the library exports non-FMI symbols {stray[:5]}")
            info = {"model_identifier": mid, "token": token, "step": float(step),
                    "v_reg": float(v_reg), "state": state}
            md = model_description(lay, mid, boom_name(boom), _description(boom, lay), token,
                                   float(step), c_files)
            files: dict[str, bytes] = {"modelDescription.xml": md.encode()}
            plat = build.platform_folder(fmi)
            files[f"binaries/{plat}/{mid}.so"] = res.library.read_bytes()
            for name in sorted(texts):
                files[f"sources/{name}"] = texts[name]
            if fmi == 3:
                files["sources/buildDescription.xml"] = build_description(mid, c_files).encode()
            files["documentation/index.html"] = _documentation(boom, lay, info).encode()
            files["documentation/boom.json"] = (json.dumps(
                {"source": boom.source, "state": state, "step": float(step), "v_reg": float(v_reg),
                 "packed": lay.packed.to_dict()}, indent=1) + "\n").encode()
            path = Path(path)
            with atomic_open(path, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
                for name, data in files.items():
                    zf.writestr(name, data)
            # the atomic write's temporary file is private (0600); an FMU is for other tools
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(path, 0o666 & ~mask)
        finally:
            if res.scratch is not None:
                shutil.rmtree(res.scratch, ignore_errors=True)
    return ExportResult(path, fmi, kind, mid, token, float(step), float(v_reg), state,
                        len(lay.inputs) - lay.packed.base_free, bool(lay.packed.base_free),
                        len(lay.outputs), len(lay.parameters),
                        lay.n_event if kind == "me" else 0,
                        exported, not res.cached, res.seconds)


def boom_name(boom: Boom) -> str:
    """Model name: the boom file's stem."""
    return model_identifier_for(boom)


def _description(boom: Boom, lay: Layout) -> str:
    return (f"Lumped boom of {boom.n_nodes} nodes on a {boom.base} base (forcestate), "
            f"{sum(isinstance(lk.law, Table) for lk in boom.links)} table joint(s)")
