"""``modelDescription.xml`` (FMI 3.0 Co-Simulation, and Model Exchange) of a block, and the
FMI 3.0 build description of its sources.

The variables and value references are those of the FMI 2.0 description
(:mod:`ptczd_cosim.fmu.model_description`): inputs, outputs, parameters, then the continuous
states and their derivatives (Model Exchange), followed by the independent variable ``time``.
In FMI 3.0 the ``ModelStructure`` names its variables by value reference.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from .._version import __version__
from ..blocks.base import Block, Variable
from .model_description import (
    LOG_CATEGORIES,
    flat_indices,
    state_variable_names,
    unit_exponents,
    value_attributes,
)

__all__ = ["model_description3_xml", "build_description_xml", "PLATFORM_TUPLE"]

#: FMI 3.0 platform tuple of the binary the exporter builds.
PLATFORM_TUPLE = "x86_64-linux"


def _fmt(x: float) -> str:
    return repr(float(x))


def _float64(parent: ET.Element, v: Variable, vr: int, attrs: dict[str, str],
             with_start: bool) -> None:
    ET.SubElement(parent, "Float64", {
        "name": v.name, "valueReference": str(vr), "description": v.description, **attrs,
        **value_attributes(v, with_start)})


def _unknown(parent: ET.Element, tag: str, vr: int, deps: list[int]) -> None:
    ET.SubElement(parent, tag, {
        "valueReference": str(vr), "dependencies": " ".join(str(d) for d in deps),
        "dependenciesKind": " ".join(["dependent"] * len(deps))})


def model_description3_xml(
    block: Block,
    *,
    instantiation_token: str,
    feedthrough: np.ndarray,
    initial_dependencies: np.ndarray,
    tunable: np.ndarray,
    continuous=None,
) -> str:
    """The text of the FMI 3.0 ``modelDescription.xml`` for ``block``.

    Parameters
    ----------
    block : Block
        The block described.
    instantiation_token : str
        The FMU's ``{uuid}`` (the GUID of the FMI 2.0 description).
    feedthrough, initial_dependencies, tunable
        As for :func:`~ptczd_cosim.fmu.model_description.model_description_xml`.
    continuous : ContinuousStructure or None
        The Model Exchange interface; None for Co-Simulation only.

    Returns
    -------
    str
        The XML document, UTF-8 declaration first, newline-terminated.
    """
    nu, ny, n_p = len(block.inputs), len(block.outputs), len(block.parameters)
    nx = 0 if continuous is None else len(continuous.state_names)
    vr_x0 = nu + ny + n_p
    vr_time = vr_x0 + 2 * nx
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": block.name,
        "instantiationToken": instantiation_token,
        "description": block.description,
        "generationTool": f"ptczd-cosim {__version__}",
        "variableNamingConvention": "structured",
    })
    common = {
        "modelIdentifier": block.name,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "true",
        "providesAdjointDerivatives": "true",
        "providesPerElementDependencies": "false",
    }
    if continuous is not None:
        ET.SubElement(root, "ModelExchange", {
            **common, "needsCompletedIntegratorStep": "false",
            "providesEvaluateDiscreteStates": "false"})
    ET.SubElement(root, "CoSimulation", {
        **common,
        "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    })

    variables = (*block.inputs, *block.outputs, *block.parameters)
    units = sorted({v.unit for v in variables if v.unit} | {"s"})
    ud = ET.SubElement(root, "UnitDefinitions")
    for name in units:
        unit = ET.SubElement(ud, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in unit_exponents(name).items()})

    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": text})

    ET.SubElement(root, "DefaultExperiment", {
        "startTime": "0.0", "stopTime": _fmt(block.default_stop),
        "tolerance": _fmt(block.default_tolerance), "stepSize": _fmt(block.default_step)})

    mv = ET.SubElement(root, "ModelVariables")
    tunable = np.asarray(tunable, dtype=bool)
    vr = 0
    for v in block.inputs:
        _float64(mv, v, vr, {"causality": "input", "variability": "continuous"}, True)
        vr += 1
    for v in block.outputs:
        _float64(mv, v, vr, {"causality": "output", "variability": "continuous",
                             "initial": "calculated"}, False)
        vr += 1
    for k, v in enumerate(block.parameters):
        _float64(mv, v, vr, {"causality": "parameter",
                             "variability": "tunable" if tunable[k] else "fixed",
                             "initial": "exact"}, True)
        vr += 1
    if continuous is not None:
        states, ders = state_variable_names(continuous.state_names)
        for k, name in enumerate(states):
            ET.SubElement(mv, "Float64", {
                "name": name, "valueReference": str(vr_x0 + k),
                "description": f"continuous state {continuous.state_names[k]}",
                "causality": "local", "variability": "continuous", "initial": "calculated"})
        for k, name in enumerate(ders):
            ET.SubElement(mv, "Float64", {
                "name": name, "valueReference": str(vr_x0 + nx + k),
                "description": f"time derivative of {states[k]}",
                "causality": "local", "variability": "continuous", "initial": "calculated",
                "derivative": str(vr_x0 + k)})
    ET.SubElement(mv, "Float64", {
        "name": "time", "valueReference": str(vr_time), "description": "simulation time",
        "causality": "independent", "variability": "continuous", "unit": "s"})

    ms = ET.SubElement(root, "ModelStructure")
    u_vr = list(range(nu))
    x_vr = [vr_x0 + k for k in range(nx)]
    up_vr = u_vr + [nu + ny + k for k in range(n_p)]
    feed = np.asarray(feedthrough, dtype=bool).reshape(ny, nu)
    init_dep = np.asarray(initial_dependencies, dtype=bool).reshape(ny, nu + n_p)
    for i in range(ny):
        if continuous is None:
            deps = flat_indices(feed[i], u_vr)
        else:
            out_dep = np.asarray(continuous.output_dependencies, dtype=bool).reshape(ny, nx + nu)
            deps = flat_indices(out_dep[i], x_vr + u_vr)
        _unknown(ms, "Output", nu + i, deps)
    if continuous is not None:
        der_dep = np.asarray(continuous.derivative_dependencies, dtype=bool).reshape(nx, nx + nu)
        for k in range(nx):
            _unknown(ms, "ContinuousStateDerivative", vr_x0 + nx + k,
                     flat_indices(der_dep[k], x_vr + u_vr))
    for i in range(ny):
        _unknown(ms, "InitialUnknown", nu + i, flat_indices(init_dep[i], up_vr))
    if continuous is not None:
        for pattern, first in ((continuous.initial_state_dependencies, vr_x0),
                               (continuous.initial_derivative_dependencies, vr_x0 + nx)):
            rows = np.asarray(pattern, dtype=bool).reshape(nx, nu + n_p)
            for k in range(nx):
                _unknown(ms, "InitialUnknown", first + k, flat_indices(rows[k], up_vr))

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def build_description_xml(model_identifier: str, source_files: Sequence[str]) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0, section 2.5.2): the C files of the FMU.

    Parameters
    ----------
    model_identifier : str
        The FMU's model identifier.
    source_files : sequence of str
        The C files to compile, in ``sources/`` (the headers are found there too).
    """
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.SubElement(config, "Library", {"name": "m"})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
