"""``modelDescription.xml`` (FMI 2.0 Co-Simulation) of a block.

Variables are laid out as the wrapper expects: inputs, outputs, then parameters, with value
references ``0 .. n-1`` in that order (so ``index = valueReference + 1``). The GUID, the
``ModelStructure`` (CasADi sparsity patterns) and the source file names are arguments: the code
generator (:mod:`ptczd_cosim.fmu.codegen`) computes them and hashes this text with its sources.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence

import numpy as np

from .._version import __version__
from ..blocks.base import Block, Variable
from ..errors import ExportError

__all__ = ["model_description_xml", "unit_exponents", "LOG_CATEGORIES"]

#: Log categories the wrapper knows (``fmi2SetDebugLogging``).
LOG_CATEGORIES = (
    ("logStatusError",
     "Errors: rejected inputs or parameters, failed status checks, calls in the wrong state"),
    ("logCalls", "A trace of the FMI calls (when debug logging is on)"),
)

_SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: derived SI units in base-unit exponents
_DERIVED: dict[str, dict[str, int]] = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Hz": {"s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_TOKEN_RE = re.compile(r"^([A-Za-z]+)(-?[0-9]+)?$")


def unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit string such as ``"m/s2"``, ``"N.m"``, ``"rad/s"``, ``"1"``.

    Raises
    ------
    ExportError
        For a unit that is not built from the SI base units and ``N, Pa, J, W, Hz, V``.
    """
    if unit == "1":
        return {}
    exps: dict[str, int] = {}
    numerator, *denominators = unit.split("/")
    if len(denominators) > 1:
        raise ExportError(f"unit {unit!r}: at most one '/' is allowed")
    for sign, part in ((1, numerator), *((-1, d) for d in denominators)):
        for token in part.split("."):
            if sign == 1 and token == "1":
                continue
            m = _TOKEN_RE.match(token)
            if not m or (m.group(1) not in _SI_BASE and m.group(1) not in _DERIVED):
                raise ExportError(
                    f"unit {unit!r}: {token!r} is not an SI base unit {_SI_BASE} or one of "
                    f"{sorted(_DERIVED)} with an optional integer exponent"
                )
            power = sign * int(m.group(2) or 1)
            base = _DERIVED.get(m.group(1), {m.group(1): 1})
            for b, e in base.items():
                exps[b] = exps.get(b, 0) + e * power
    return {k: v for k, v in exps.items() if v}


def _fmt(x: float) -> str:
    return repr(float(x))


def _real(parent: ET.Element, v: Variable, with_start: bool) -> None:
    attrs = {}
    if v.unit:
        attrs["unit"] = v.unit
    if v.min is not None:
        attrs["min"] = _fmt(v.min)
    if v.max is not None:
        attrs["max"] = _fmt(v.max)
    if with_start:
        attrs["start"] = _fmt(v.start)
    ET.SubElement(parent, "Real", attrs)


def _dependencies(row: np.ndarray, offset: int) -> dict[str, str]:
    idx = [str(offset + int(j) + 1) for j in np.flatnonzero(row)]
    return {"dependencies": " ".join(idx), "dependenciesKind": " ".join(["dependent"] * len(idx))}


def _units(variables: Iterable[Variable]) -> list[str]:
    return sorted({v.unit for v in variables if v.unit})


def model_description_xml(
    block: Block,
    *,
    guid: str,
    feedthrough: np.ndarray,
    initial_dependencies: np.ndarray,
    tunable: np.ndarray,
    source_files: Sequence[str],
) -> str:
    """The text of ``modelDescription.xml`` for ``block``.

    Parameters
    ----------
    block : Block
        The block described.
    guid : str
        The FMU's ``{uuid}``.
    feedthrough : numpy.ndarray of bool, shape (n_outputs, n_inputs)
        Output -> input direct dependencies (``ModelStructure/Outputs``).
    initial_dependencies : numpy.ndarray of bool, shape (n_outputs, n_inputs + n_parameters)
        Dependencies of the initial outputs on ``[u; p]`` (``ModelStructure/InitialUnknowns``).
    tunable : numpy.ndarray of bool, shape (n_parameters,)
        Parameters written ``variability="tunable"``; the others are ``"fixed"``.
    source_files : sequence of str
        The C files to compile, in order (``CoSimulation/SourceFiles``).

    Returns
    -------
    str
        The XML document, UTF-8 declaration first, newline-terminated.
    """
    nu, ny = len(block.inputs), len(block.outputs)
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": block.name,
            "guid": guid,
            "description": block.description,
            "generationTool": f"ptczd-cosim {__version__}",
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    cs = ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": block.name,
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "true",
        },
    )
    src = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(src, "File", {"name": name})

    variables = (*block.inputs, *block.outputs, *block.parameters)
    units = _units(variables)
    if units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for name in units:
            unit = ET.SubElement(ud, "Unit", {"name": name})
            ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in unit_exponents(name).items()})

    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": text})

    ET.SubElement(
        root,
        "DefaultExperiment",
        {"startTime": "0.0", "stopTime": _fmt(block.default_stop),
         "stepSize": _fmt(block.default_step)},
    )

    mv = ET.SubElement(root, "ModelVariables")
    kinds = (
        (block.inputs, {"causality": "input", "variability": "continuous"}, True),
        (block.outputs, {"causality": "output", "variability": "continuous",
                         "initial": "calculated"}, False),
        (block.parameters, {"causality": "parameter", "variability": "tunable",
                            "initial": "exact"}, True),
    )
    tunable = np.asarray(tunable, dtype=bool)
    vr = 0
    for group, attrs, with_start in kinds:
        for v in group:
            fixed = attrs["causality"] == "parameter" and not tunable[vr - nu - ny]
            sv = ET.SubElement(mv, "ScalarVariable", {
                "name": v.name, "valueReference": str(vr), "description": v.description, **attrs,
                **({"variability": "fixed"} if fixed else {})})
            _real(sv, v, with_start=with_start)
            vr += 1

    ms = ET.SubElement(root, "ModelStructure")
    feed = np.asarray(feedthrough, dtype=bool).reshape(ny, nu)
    init_dep = np.asarray(initial_dependencies, dtype=bool).reshape(ny, -1)
    if ny:
        outs = ET.SubElement(ms, "Outputs")
        for i in range(ny):
            ET.SubElement(outs, "Unknown", {"index": str(nu + i + 1), **_dependencies(feed[i], 0)})
        inits = ET.SubElement(ms, "InitialUnknowns")
        for i in range(ny):
            # knowns in initialisation mode: inputs (indices 1..nu) and parameters (after outputs)
            deps_u = init_dep[i, :nu]
            deps_p = init_dep[i, nu:]
            idx = [str(int(j) + 1) for j in np.flatnonzero(deps_u)]
            idx += [str(nu + ny + int(j) + 1) for j in np.flatnonzero(deps_p)]
            ET.SubElement(inits, "Unknown", {
                "index": str(nu + i + 1), "dependencies": " ".join(idx),
                "dependenciesKind": " ".join(["dependent"] * len(idx))})

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
