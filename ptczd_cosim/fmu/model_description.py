"""``modelDescription.xml`` (FMI 2.0 Co-Simulation, and Model Exchange) of a block.

Variables are laid out as the wrapper expects: inputs, outputs, then parameters, with value
references ``0 .. n-1`` in that order (so ``index = valueReference + 1``); a block with a
continuous-time form (Model Exchange) adds its states ``state.<name>`` and their derivatives
``der(state.<name>)`` after the parameters. The GUID, the ``ModelStructure`` (CasADi sparsity
patterns) and the source file names are arguments: the code generator
(:mod:`ptczd_cosim.fmu.codegen`) computes them and hashes this text with its sources.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence

import numpy as np

from .._version import __version__
from ..blocks.base import Block, Variable
from ..errors import ExportError

__all__ = ["model_description_xml", "unit_exponents", "LOG_CATEGORIES", "state_variable_names",
           "flat_indices", "value_attributes"]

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


def value_attributes(v: Variable, with_start: bool) -> dict[str, str]:
    """``unit``, ``min``, ``max`` and (``with_start``) ``start`` of a variable, as XML
    attributes (the ``Real`` element of FMI 2.0, the ``Float64`` element of FMI 3.0)."""
    attrs = {}
    if v.unit:
        attrs["unit"] = v.unit
    if v.min is not None:
        attrs["min"] = _fmt(v.min)
    if v.max is not None:
        attrs["max"] = _fmt(v.max)
    if with_start:
        attrs["start"] = _fmt(v.start)
    return attrs


def _real(parent: ET.Element, v: Variable, with_start: bool) -> None:
    ET.SubElement(parent, "Real", value_attributes(v, with_start))


def _dependencies(row: np.ndarray, offset: int) -> dict[str, str]:
    idx = [str(offset + int(j) + 1) for j in np.flatnonzero(row)]
    return {"dependencies": " ".join(idx), "dependenciesKind": " ".join(["dependent"] * len(idx))}


def flat_indices(row: np.ndarray, columns: Sequence[int]) -> list[int]:
    """The entries of ``columns`` where ``row`` (a dependency pattern) is set."""
    return [int(columns[j]) for j in np.flatnonzero(np.asarray(row, dtype=bool))]


def state_variable_names(state_names: Sequence[str]) -> tuple[list[str], list[str]]:
    """FMI names of the continuous states and of their derivatives: ``state.<name>`` and
    ``der(state.<name>)`` (structured naming; the outputs may hold the same quantity)."""
    states = [f"state.{n}" for n in state_names]
    return states, [f"der({n})" for n in states]


def _me_variables(mv: ET.Element, continuous, first_vr: int) -> None:
    """The ``ScalarVariable`` elements of the continuous states and their derivatives."""
    states, ders = state_variable_names(continuous.state_names)
    n = len(states)
    for k, name in enumerate(states):
        sv = ET.SubElement(mv, "ScalarVariable", {
            "name": name, "valueReference": str(first_vr + k),
            "description": f"continuous state {continuous.state_names[k]}",
            "causality": "local", "variability": "continuous", "initial": "calculated"})
        ET.SubElement(sv, "Real")
    for k, name in enumerate(ders):
        sv = ET.SubElement(mv, "ScalarVariable", {
            "name": name, "valueReference": str(first_vr + n + k),
            "description": f"time derivative of {states[k]}",
            "causality": "local", "variability": "continuous", "initial": "calculated"})
        # index of the state (indices are value reference + 1)
        ET.SubElement(sv, "Real", {"derivative": str(first_vr + k + 1)})


def _unknown(parent: ET.Element, index: int, deps: list[int]) -> None:
    ET.SubElement(parent, "Unknown", {
        "index": str(index), "dependencies": " ".join(str(d) for d in deps),
        "dependenciesKind": " ".join(["dependent"] * len(deps))})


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
    continuous=None,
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
    continuous : ContinuousStructure or None
        The Model Exchange interface (:class:`~ptczd_cosim.fmu.codegen.ContinuousStructure`):
        adds ``ModelExchange``, the states and derivatives and their ``ModelStructure``.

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
    capabilities = {
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "true",
    }
    if continuous is not None:
        me = ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": block.name, "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "true", **capabilities})
        me_src = ET.SubElement(me, "SourceFiles")
        for name in source_files:
            ET.SubElement(me_src, "File", {"name": name})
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
            **capabilities,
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
         "tolerance": _fmt(block.default_tolerance), "stepSize": _fmt(block.default_step)},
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
    if continuous is not None:
        _me_variables(mv, continuous, vr)

    ms = ET.SubElement(root, "ModelStructure")
    feed = np.asarray(feedthrough, dtype=bool).reshape(ny, nu)
    init_dep = np.asarray(initial_dependencies, dtype=bool).reshape(ny, -1)
    n_p = len(block.parameters)
    nx = 0 if continuous is None else len(continuous.state_names)
    x_index = [nu + ny + n_p + k + 1 for k in range(nx)]  # indices of the states
    u_index = [k + 1 for k in range(nu)]
    up_index = u_index + [nu + ny + k + 1 for k in range(n_p)]
    if continuous is not None:
        out_dep = np.asarray(continuous.output_dependencies, dtype=bool).reshape(ny, nx + nu)
        der_dep = np.asarray(continuous.derivative_dependencies, dtype=bool).reshape(nx, nx + nu)
    if ny:
        outs = ET.SubElement(ms, "Outputs")
        for i in range(ny):
            if continuous is None:
                ET.SubElement(outs, "Unknown",
                              {"index": str(nu + i + 1), **_dependencies(feed[i], 0)})
            else:
                _unknown(outs, nu + i + 1, flat_indices(out_dep[i], x_index + u_index))
    if nx:
        ders = ET.SubElement(ms, "Derivatives")
        for k in range(nx):
            _unknown(ders, nu + ny + n_p + nx + k + 1, flat_indices(der_dep[k], x_index + u_index))
    if ny or nx:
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
        if nx:
            for pattern, first in ((continuous.initial_state_dependencies, nu + ny + n_p),
                                   (continuous.initial_derivative_dependencies,
                                    nu + ny + n_p + nx)):
                rows = np.asarray(pattern, dtype=bool).reshape(nx, nu + n_p)
                for k in range(nx):
                    _unknown(inits, first + k + 1, flat_indices(rows[k], up_index))

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
