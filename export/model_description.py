"""``modelDescription.xml`` (FMI 2.0 and 3.0) and ``buildDescription.xml`` (FMI 3.0) of a boom FMU.

Built from one :class:`~export.variables.Layout`, so the XML and the C data header agree on
every name and value reference.  SI units are declared in ``UnitDefinitions`` with their
base-unit exponents; the log categories are those the C logger uses.

Co-Simulation capabilities declared: ``canHandleVariableCommunicationStepSize`` (any step is
cut into equal RK4 sub-steps no longer than the fixed internal step), get / set / serialize
FMU state, and for FMI 2.0 ``canInterpolateInputs`` (first input derivatives ramp the force
linearly across a communication step, like the core's f_ext0 -> f_ext1).  FMI 3.0 declares
``fixedInternalStepSize`` and early return: with ``earlyReturnAllowed`` and an
``intermediateUpdate`` callback, a long ``doStep`` calls it every 4096 sub-steps and returns
early when the importer asks (to stop a run on Ctrl-C).
"""

from __future__ import annotations

import datetime
import xml.etree.ElementTree as ET

from export.text import c_identifier, variable_name, xml_safe
from export.variables import Layout, Variable

LOG_CATEGORIES = (
    ("logEvents", "Model Exchange mode changes (debug logging only)"),
    ("logStatusWarning", "warnings, e.g. a table joint leaving its measured range"),
    ("logStatusDiscard", "a step that could not be completed (a table joint left its range "
                         "under extrapolation policy 'error')"),
    ("logStatusError", "bad parameters or inputs, calls out of order, a diverging integration"),
    ("logStatusFatal", "out of memory"),
)


def _fmt(x: float) -> str:
    return repr(float(x))


def _unit_definitions(parent: ET.Element, lay: Layout) -> None:
    units = ET.SubElement(parent, "UnitDefinitions")
    for name, exps in sorted(lay.units.items()):
        u = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in exps.items()})


def _log_categories(parent: ET.Element) -> None:
    cats = ET.SubElement(parent, "LogCategories")
    for name, desc in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", name=name, description=desc)


def _common_attrs(v: Variable) -> dict[str, str]:
    a = {"name": variable_name(v.name), "valueReference": str(v.vr), "description": v.description,
         "causality": v.causality, "variability": v.variability}
    if v.initial is not None:
        a["initial"] = v.initial
    return a


def _type_attrs(v: Variable, derivative: str | None) -> dict[str, str]:
    a: dict[str, str] = {}
    if v.start is not None:
        a["start"] = _fmt(v.start)
    if v.unit:
        a["unit"] = v.unit
    if derivative is not None:
        a["derivative"] = derivative
    if v.nominal is not None:
        a["nominal"] = _fmt(v.nominal)
    if v.min is not None:
        a["min"] = _fmt(v.min)
    if v.max is not None:
        a["max"] = _fmt(v.max)
    return a


def _header(root: ET.Element, lay: Layout, model_name: str, description: str, token: str) -> None:
    root.set("modelName", model_name)
    root.set("instantiationToken" if lay.fmi == 3 else "guid", token)
    root.set("description", description)
    root.set("generationTool", "forcestate export")
    root.set("generationDateAndTime",
             datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"))
    root.set("variableNamingConvention", "structured")


def model_description(lay: Layout, model_identifier: str, model_name: str, description: str,
                      token: str, step: float, sources: list[str],
                      generation_time: str | None = None) -> str:
    """The ``modelDescription.xml`` text.

    Parameters
    ----------
    lay : Layout
    model_identifier : str   C identifier: the shared library's name
    model_name, description : str
    token : str   GUID (FMI 2.0) / instantiation token (FMI 3.0)
    step : float  [s]   fixed internal step (Co-Simulation)
    sources : list of str   the C files under ``sources/`` (FMI 2.0 lists them here)
    generation_time : str, optional   ISO time stamp (fixed in tests for reproducibility)
    """
    c_identifier(model_identifier, "model identifier")
    root = ET.Element("fmiModelDescription", fmiVersion="2.0" if lay.fmi == 2 else "3.0")
    _header(root, lay, model_name, description, token)
    if generation_time is not None:
        root.set("generationDateAndTime", generation_time)
    if lay.fmi == 2:
        if lay.kind == "me":
            root.set("numberOfEventIndicators", str(lay.n_event))
        _fmi2(root, lay, model_identifier, step, sources)
    else:
        _fmi3(root, lay, model_identifier, step)
    return _serialize(root)


def _serialize(root: ET.Element) -> str:
    """The XML text; every attribute and text made XML 1.0 legal (:func:`export.text.xml_safe`;
    the serializer escapes markup characters)."""
    for el in root.iter():
        for k, val in list(el.attrib.items()):
            el.set(k, xml_safe(val))
        if el.text:
            el.text = xml_safe(el.text)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _fmi2(root: ET.Element, lay: Layout, mid: str, step: float, sources: list[str]) -> None:
    common = {"modelIdentifier": mid, "canGetAndSetFMUstate": "true",
              "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"}
    if lay.kind == "cs":
        el = ET.SubElement(root, "CoSimulation", {
            **common, "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "true", "maxOutputDerivativeOrder": "0"})
    else:
        el = ET.SubElement(root, "ModelExchange", {**common,
                                                   "completedIntegratorStepNotNeeded": "true"})
    files = ET.SubElement(el, "SourceFiles")
    for s in sources:
        ET.SubElement(files, "File", name=s)
    _unit_definitions(root, lay)
    _log_categories(root)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stepSize=_fmt(step))
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.vr: i + 1 for i, v in enumerate(lay.variables)}  # FMI 2 refers by 1-based index
    for v in lay.variables:
        sv = ET.SubElement(mv, "ScalarVariable", _common_attrs(v))
        der = None if v.derivative_of is None else str(index[v.derivative_of])
        ET.SubElement(sv, "Real", _type_attrs(v, der))
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for v in lay.outputs:
        ET.SubElement(outs, "Unknown", index=str(index[v.vr]))
    if lay.kind == "me":
        ders = ET.SubElement(ms, "Derivatives")
        for v in lay.derivatives:
            ET.SubElement(ders, "Unknown", index=str(index[v.vr]))
    unknowns = _initial_unknowns(lay)
    if unknowns:
        ini = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted(unknowns, key=lambda v: index[v.vr]):
            ET.SubElement(ini, "Unknown", index=str(index[v.vr]))


def _initial_unknowns(lay: Layout) -> list[Variable]:
    out = [v for v in lay.variables if v.causality == "output" and v.initial == "calculated"]
    out += [v for v in lay.derivatives if v not in out]
    return out


def _fmi3(root: ET.Element, lay: Layout, mid: str, step: float) -> None:
    common = {"modelIdentifier": mid, "canGetAndSetFMUState": "true",
              "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false"}
    if lay.kind == "cs":
        ET.SubElement(root, "CoSimulation", {
            **common, "canHandleVariableCommunicationStepSize": "true",
            "fixedInternalStepSize": _fmt(step), "maxOutputDerivativeOrder": "0",
            "hasEventMode": "false", "providesIntermediateUpdate": "true",
            "mightReturnEarlyFromDoStep": "true",
            "canReturnEarlyAfterIntermediateUpdate": "true"})
    else:
        ET.SubElement(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    _unit_definitions(root, lay)
    _log_categories(root)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stepSize=_fmt(step))
    mv = ET.SubElement(root, "ModelVariables")
    for v in lay.variables:
        der = None if v.derivative_of is None else str(v.derivative_of)
        ET.SubElement(mv, "Float64", {**_common_attrs(v), **_type_attrs(v, der)})
    ms = ET.SubElement(root, "ModelStructure")
    for v in lay.outputs:
        ET.SubElement(ms, "Output", valueReference=str(v.vr))
    for v in lay.derivatives:
        ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr))
    for v in sorted(_initial_unknowns(lay), key=lambda v: v.vr):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    for v in lay.variables:
        if v.name.startswith("event_indicator["):
            ET.SubElement(ms, "EventIndicator", valueReference=str(v.vr))


def build_description(model_identifier: str, sources: list[str]) -> str:
    """The FMI 3.0 ``sources/buildDescription.xml``: one C99 source set, linked with libm."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration",
                       modelIdentifier=c_identifier(model_identifier, "model identifier"))
    sfs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for s in sources:
        ET.SubElement(sfs, "SourceFile", name=s)
    ET.SubElement(bc, "Library", name="m", description="the C math library")
    return _serialize(root)
