"""Read and write system structures as SSP 1.0: ``.ssd`` descriptions, ``.ssv`` parameter sets
and ``.ssp`` archives.

The objects below are a faithful, frozen picture of the parts of SSP 1.0 a co-simulation of FMUs
needs: components (with their connectors and parameter bindings), connections (with an optional
linear transformation ``end = factor * start + offset``), system-level parameter bindings and the
default experiment. What SSP 1.0 has no element for is kept in annotations of type
:data:`ANNOTATION_TYPE`, which other tools ignore: the communication step of the default
experiment, the algorithm, and a component's rate (it is stepped every ``rate`` base steps).

Files written here validate against the SSP 1.0 schemas shipped with fmpy, and fmpy's own SSP
reader and simulator (``fmpy.ssp``) open them. The default experiment and every component with
a rate also carry the Open Simulation Platform's annotation (:data:`OSP_ANNOTATION_TYPE`: the
fixed-step algorithm's base step, a component's step-size hint), which libcosim reads and
needs to run a system at all. :func:`with_component_bindings` gives the form of a structure
that libcosim's SSP loader, which reads parameter bindings only on components, applies fully.

Only top-level components are supported (no nested systems), as the master runs flat systems.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from lxml import etree

from ._io import atomic_write, atomic_write_bytes, unsafe_member
from ._xml import parse_xml
from .errors import ExportError, SystemInputError
from .plants.registry import ROBOTS

__all__ = [
    "ANNOTATION_TYPE",
    "SCENARIO_ANNOTATION_TYPE",
    "ScenarioInfo",
    "Connector",
    "ParameterSet",
    "ParameterBinding",
    "Component",
    "Connection",
    "DefaultExperiment",
    "SystemStructure",
    "read_ssd",
    "read_ssv",
    "write_ssd",
    "write_ssv",
    "write_ssp",
    "with_component_bindings",
    "qualified_parameter_set",
    "OSP_ANNOTATION_TYPE",
    "open_system",
    "ssd_to_string",
]

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: Type of the annotations that hold what SSP 1.0 has no element for.
ANNOTATION_TYPE = "org.ptczd-cosim.master"
_PT_NS = "http://ptczd-cosim.org/SSP1/master"
#: Type of the annotation that describes the scenario a system is (:class:`ScenarioInfo`).
SCENARIO_ANNOTATION_TYPE = "org.ptczd-cosim.scenario"
_SCENARIO_NS = "http://ptczd-cosim.org/SSP1/scenario"
_ROBOTS = tuple(ROBOTS)
_METHODS = ("ours", "oznd", "akf")
#: Type of the Open Simulation Platform's annotations (libcosim's algorithm and step hints).
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
_OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout", "unspecified")
_ALGORITHMS = ("jacobi", "gauss-seidel")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(value: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(value))


@dataclass(frozen=True)
class Connector:
    """A connector of a component: one FMU variable exposed to connections.

    Parameters
    ----------
    name : str
        The FMU variable name (``"r_a[1]"``).
    kind : str
        ``"input"``, ``"output"``, ``"parameter"``, ... (SSP 1.0 connector kinds).
    unit : str or None
        Unit of a Real connector, if known.
    type : str
        The connector's type element (``"Real"``, ``"Integer"``, ``"Boolean"``, ...).
    """

    name: str
    kind: str
    unit: str | None = None
    type: str = "Real"

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ValueError(
                f"connector {self.name!r}: type {self.type!r}; expected one of {_TYPES}"
            )
        if self.kind not in _KINDS:
            raise ValueError(
                f"connector {self.name!r}: kind {self.kind!r}; expected one of {_KINDS}"
            )


@dataclass(frozen=True)
class ParameterSet:
    """An SSV parameter set: Real values by (possibly component-qualified) name."""

    name: str
    values: Mapping[str, float]

    def __post_init__(self) -> None:
        for key, value in self.values.items():
            if not math.isfinite(float(value)):
                raise ValueError(
                    f"parameter set {self.name!r}: {key} = {value}; expected a finite number"
                )


@dataclass(frozen=True)
class ParameterBinding:
    """A parameter binding: an external ``.ssv`` (``source``) or an inline set.

    Parameters
    ----------
    parameters : ParameterSet
        The values (read from ``source`` when the binding is read).
    source : str or None
        Path of the ``.ssv`` relative to the ``.ssd`` (None: written inline).
    prefix : str
        Prefix stripped from the parameter names before they are matched (SSP 1.0 ``prefix``).
    """

    parameters: ParameterSet
    source: str | None = None
    prefix: str = ""


@dataclass(frozen=True)
class Component:
    """A component: one FMU instance.

    Parameters
    ----------
    name : str
        Instance name, unique in the system.
    source : str
        Path of the FMU relative to the ``.ssd`` (``"resources/plant.fmu"``).
    connectors : tuple of Connector
        Variables exposed to connections.
    parameter_bindings : tuple of ParameterBinding
        Parameter values for this component (names relative to the component).
    rate : int
        Stepped every ``rate`` base communication steps (multirate; 1 = every step).
    """

    name: str
    source: str
    connectors: tuple[Connector, ...] = ()
    parameter_bindings: tuple[ParameterBinding, ...] = ()
    rate: int = 1

    def __post_init__(self) -> None:
        if not self.name or "." in self.name:
            raise ValueError(f"component name {self.name!r}: expected a non-empty name without '.'")
        if int(self.rate) != self.rate or self.rate < 1:
            raise ValueError(
                f"component {self.name!r}: rate {self.rate!r}; expected an integer >= 1"
            )

    def connector(self, name: str) -> Connector:
        for c in self.connectors:
            if c.name == name:
                return c
        raise KeyError(f"component {self.name!r} has no connector {name!r}")


@dataclass(frozen=True)
class Connection:
    """A connection ``end_element.end_connector := factor * start + offset``.

    ``factor`` and ``offset`` are None when the connection has no linear transformation.
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float | None = None
    offset: float | None = None

    def __post_init__(self) -> None:
        for name, v in (("factor", self.factor), ("offset", self.offset)):
            if v is not None and not math.isfinite(float(v)):
                raise ValueError(
                    f"connection to {self.end}: {name} = {v}; expected a finite number"
                )

    @property
    def start(self) -> str:
        return f"{self.start_element}.{self.start_connector}"

    @property
    def end(self) -> str:
        return f"{self.end_element}.{self.end_connector}"

    @property
    def has_transformation(self) -> bool:
        return self.factor is not None or self.offset is not None


@dataclass(frozen=True)
class DefaultExperiment:
    """Default experiment: start and stop time in s, and (annotation) step and algorithm."""

    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    algorithm: str | None = None

    def __post_init__(self) -> None:
        if self.stop_time is not None and not self.stop_time > self.start_time:
            raise ValueError(
                f"default experiment: stop_time {self.stop_time} s; expected > start_time "
                f"{self.start_time} s"
            )
        if self.step is not None and not (math.isfinite(self.step) and self.step > 0):
            raise ValueError(f"default experiment: step {self.step} s; expected a finite step > 0")
        if self.algorithm is not None and self.algorithm not in _ALGORITHMS:
            raise ValueError(f"algorithm {self.algorithm!r}; expected one of {_ALGORITHMS}")


def _times(what: str, values: Sequence[float] | None, n: int | None) -> tuple[float, ...] | None:
    if values is None:
        return None
    out = tuple(float(v) for v in values)
    if (n is not None and len(out) != n) or not all(math.isfinite(v) for v in out):
        raise ValueError(f"scenario annotation: {what} = {values!r}; expected {n or 'some'} "
                         "finite numbers")
    return out


@dataclass(frozen=True)
class ScenarioAnnotation:
    """What the annotation :data:`SCENARIO_ANNOTATION_TYPE` of an ``.ssd`` says about the study.

    Parameters
    ----------
    robot : str
        A robot of :data:`~ptczd_cosim.plants.registry.ROBOTS` (``"cdr"``, ``"ctr"``,
        ``"cdr_cosserat"``, ``"pcr"``): which robot model the plant FMU is.
    method : str
        ``"ours"`` (PTCZD), ``"oznd"`` or ``"akf"``: which controller FMU is in the loop.
    t_control : float
        Start of control, s: the end of the J_A(0) probing phase and the task's time 0.
    duration : float
        Task length after ``t_control``, s.
    t_conv : float
        Design convergence time t_c of the controller (eq. 8, 21), s.
    actuator_scale : tuple of float or None
        Plant units per controller unit of each actuator (None: all 1), as written in the
        linear transformations of the connections between controller and plant.
    push_window : (float, float) or None
        Task-time window of the disturbance force on the robot's body, s (None: no push).
    """

    robot: str
    method: str
    t_control: float
    duration: float
    t_conv: float
    actuator_scale: tuple[float, ...] | None = None
    push_window: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.robot not in _ROBOTS:
            raise ValueError(f"scenario annotation: robot {self.robot!r}; expected one of "
                             f"{_ROBOTS}")
        if self.method not in _METHODS:
            raise ValueError(f"scenario annotation: method {self.method!r}; expected one of "
                             f"{_METHODS}")
        for name in ("t_control", "duration", "t_conv"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"scenario annotation: {name} = {v!r} s; expected > 0")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "actuator_scale", _times("actuator_scale",
                                                          self.actuator_scale, None))
        window = _times("push_window", self.push_window, 2)
        if window is not None and not window[0] < window[1]:
            raise ValueError(f"scenario annotation: push_window = {window} s; expected "
                             "start < end")
        object.__setattr__(self, "push_window", window)

    def element(self) -> etree._Element:
        """The ``<ssc:Annotation type="org.ptczd-cosim.scenario">`` element."""
        ann = etree.Element(_q("ssc", "Annotation"), type=SCENARIO_ANNOTATION_TYPE)
        attrs = {"robot": self.robot, "method": self.method, "tControl": _fmt(self.t_control),
                 "duration": _fmt(self.duration), "tConv": _fmt(self.t_conv)}
        if self.actuator_scale is not None:
            attrs["actuatorScale"] = " ".join(_fmt(v) for v in self.actuator_scale)
        if self.push_window is not None:
            attrs["pushWindow"] = " ".join(_fmt(v) for v in self.push_window)
        etree.SubElement(ann, f"{{{_SCENARIO_NS}}}Scenario", nsmap={"sc": _SCENARIO_NS},
                         **attrs)
        return ann

    @classmethod
    def from_element(cls, ann: etree._Element) -> ScenarioAnnotation:
        """Read the annotation element written by :meth:`element`."""
        e = ann.find(f"{{{_SCENARIO_NS}}}Scenario")
        if e is None:
            raise SystemInputError(f"annotation {SCENARIO_ANNOTATION_TYPE}: no sc:Scenario element")

        def floats(key: str) -> tuple[float, ...] | None:
            text = e.get(key)
            return None if text is None else tuple(float(v) for v in text.split())

        try:
            return cls(robot=e.get("robot"), method=e.get("method"),
                       t_control=float(e.get("tControl")), duration=float(e.get("duration")),
                       t_conv=float(e.get("tConv")), actuator_scale=floats("actuatorScale"),
                       push_window=floats("pushWindow"))
        except (TypeError, ValueError) as exc:
            raise SystemInputError(f"annotation {SCENARIO_ANNOTATION_TYPE}: {exc}") from None


@dataclass(frozen=True)
class ScenarioInfo:
    """Everything a study reads of a scenario at run time, from its ``.ssd`` alone.

    The scenario annotation (:class:`ScenarioAnnotation`) together with what the system itself
    says: its name and description, the base communication step, the default stop time and the
    component rates.

    Parameters
    ----------
    name : str
        System name (``models/<name>.ssd``).
    description : str
        What the study is and what the run does.
    annotation : ScenarioAnnotation
        Robot, method, t_control, duration, t_conv, actuator scale, push window.
    step : float
        Base communication step, s.
    stop_time : float
        End of the default experiment, s.
    rates : mapping
        Component -> stepped every ``rate`` base steps (only those not stepped every step).
    """

    name: str
    description: str
    annotation: ScenarioAnnotation
    step: float
    stop_time: float
    rates: Mapping[str, int] = field(default_factory=dict)

    @property
    def robot(self) -> str:
        return self.annotation.robot

    @property
    def method(self) -> str:
        return self.annotation.method

    @property
    def t_control(self) -> float:
        """Start of control = task time 0, s."""
        return self.annotation.t_control

    @property
    def duration(self) -> float:
        """Task length after ``t_control``, s."""
        return self.annotation.duration

    @property
    def t_conv(self) -> float:
        """Design convergence time t_c, s."""
        return self.annotation.t_conv

    @property
    def actuator_scale(self) -> tuple[float, ...] | None:
        return self.annotation.actuator_scale

    @property
    def push_window(self) -> tuple[float, float] | None:
        return self.annotation.push_window

    @classmethod
    def from_structure(cls, s: SystemStructure) -> ScenarioInfo:
        """From a read system structure (SimulationError when it has no scenario annotation)."""
        if s.scenario is None:
            raise SystemInputError(f"system {s.name!r} has no {SCENARIO_ANNOTATION_TYPE} "
                                  "annotation (not one of the project's scenarios)")
        de = s.default_experiment
        if de.step is None or de.stop_time is None:
            raise SystemInputError(f"system {s.name!r}: the default experiment has no step or "
                                  "stop time")
        return cls(s.name, s.description or "", s.scenario, de.step, de.stop_time,
                   {c.name: c.rate for c in s.components if c.rate != 1})

    @classmethod
    def from_ssd(cls, path: str | Path) -> ScenarioInfo:
        """Read the scenario described by the ``.ssd`` file ``path``."""
        return cls.from_structure(read_ssd(path))


@dataclass(frozen=True)
class SystemStructure:
    """An SSP 1.0 system structure with one flat system of FMU components."""

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    parameter_bindings: tuple[ParameterBinding, ...] = ()
    default_experiment: DefaultExperiment = field(default_factory=DefaultExperiment)
    system_name: str = "root"
    description: str | None = None
    scenario: ScenarioAnnotation | None = None

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"system {self.name!r}: component names used twice: {dup}")
        ends = [c.end for c in self.connections]
        dup = sorted({n for n in ends if ends.count(n) > 1})
        if dup:
            raise ValueError(f"system {self.name!r}: inputs connected more than once: {dup}")
        by_name = {c.name: c for c in self.components}
        for con in self.connections:
            for elem, conn, what in (
                (con.start_element, con.start_connector, "start"),
                (con.end_element, con.end_connector, "end"),
            ):
                if elem not in by_name:
                    raise ValueError(
                        f"connection {con.start} -> {con.end}: {what} element {elem!r} is not a "
                        f"component; components are {sorted(by_name)}"
                    )
                try:
                    by_name[elem].connector(conn)
                except KeyError:
                    raise ValueError(
                        f"connection {con.start} -> {con.end}: component {elem!r} has no "
                        f"connector {conn!r}"
                    ) from None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"system {self.name!r} has no component {name!r}")

    def parameter_values(self) -> dict[str, dict[str, float]]:
        """Parameter values per component after applying every binding (system bindings first,
        then the component's own, later ones overriding earlier ones)."""
        out: dict[str, dict[str, float]] = {c.name: {} for c in self.components}
        for b in self.parameter_bindings:
            for key, value in b.parameters.values.items():
                name = key[len(b.prefix) :] if b.prefix and key.startswith(b.prefix) else key
                comp, _, var = name.partition(".")
                if comp not in out or not var:
                    raise ValueError(
                        f"system parameter {key!r}: expected 'component.variable' with a component "
                        f"in {sorted(out)}"
                    )
                out[comp][var] = float(value)
        for c in self.components:
            for b in c.parameter_bindings:
                for key, value in b.parameters.values.items():
                    name = key[len(b.prefix) :] if b.prefix and key.startswith(b.prefix) else key
                    out[c.name][name] = float(value)
        return out


# ---------------------------------------------------------------------------------- reading
def _where(path: Path | str, elem: etree._Element) -> str:
    """``file: line N: <Tag name="...">``: where an element is, for messages."""
    tag = etree.QName(elem).localname
    name = elem.get("name")
    return f"{path}: line {elem.sourceline}: <{tag}{f' name={name!r}' if name else ''}>"


def _number(path: Path | str, elem: etree._Element, attr: str, kind=float,
            default: str | None = None) -> float:
    """The number in attribute ``attr`` of ``elem`` (SystemInputError naming the element)."""
    text = elem.get(attr, default)
    try:
        return kind(text)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise SystemInputError(f"{_where(path, elem)}: {attr} = {text!r}; expected {what}"
                               ) from None


def _parse_xml(path: Path, what: str, referenced_by: str = "") -> etree._Element:
    """Parse the XML file ``path`` (an ``.ssd``/``.ssv``) into its root element
    (:func:`ptczd_cosim._xml.parse_xml`: no DTD, no entities, no network).

    Raises
    ------
    SystemInputError
        For a missing file, XML that is not well formed (the message has the line), or a
        document type declaration.
    """
    via = f" ({referenced_by})" if referenced_by else ""
    if not path.is_file():
        raise SystemInputError(f"{path}: no such {what} file{via}")
    return parse_xml(path, path, what, SystemInputError, via)


def _parse_parameter_set(elem: etree._Element, path: Path | str = "") -> ParameterSet:
    values: dict[str, float] = {}
    for p in elem.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SystemInputError(f"{_where(path, p)}: a parameter without a name")
        if name in values:
            raise SystemInputError(f"{_where(path, p)}: parameter {name!r} is given twice in "
                                   "this parameter set")
        real = p.find("ssv:Real", NS)
        if real is None:
            integer = p.find("ssv:Integer", NS)
            if integer is None:
                raise SystemInputError(
                    f"{_where(path, p)}: only Real and Integer parameters are supported"
                )
            values[name] = float(_number(path, integer, "value", int))
        else:
            value = _number(path, real, "value")
            if not math.isfinite(value):
                raise SystemInputError(f"{_where(path, real)}: value = {real.get('value')!r}; "
                                       "expected a finite number")
            values[name] = value
    return ParameterSet(name=elem.get("name", ""), values=values)


def read_ssv(path: str | Path, referenced_by: str = "") -> ParameterSet:
    """Read an SSV parameter set file.

    Raises
    ------
    SystemInputError
        Naming the file and element: missing file, malformed XML, a DTD, a parameter given
        twice, a value that is not a finite number.
    """
    path = Path(path)
    root = _parse_xml(path, ".ssv", referenced_by)
    if root.tag != _q("ssv", "ParameterSet"):
        raise SystemInputError(f"{path}: root element {root.tag} is not ssv:ParameterSet")
    return _parse_parameter_set(root, path)


def _annotation(elem: etree._Element) -> etree._Element | None:
    for a in elem.findall("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") == ANNOTATION_TYPE:
            child = a.find(f"{{{_PT_NS}}}*")
            return child if child is not None else a
    return None


def _read_bindings(elem: etree._Element, base: Path, path: Path,
                   confine: Path | None) -> tuple[ParameterBinding, ...]:
    out = []
    for b in elem.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = b.get("source")
        prefix = b.get("prefix", "")
        btype = b.get("type", "application/x-ssp-parameter-set")
        if btype != "application/x-ssp-parameter-set":
            raise SystemInputError(
                f"{_where(path, b)}: parameter binding of type {btype!r}: only SSV parameter "
                "sets are supported"
            )
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SystemInputError(
                f"{_where(path, b)}: parameter bindings with a ParameterMapping (.ssm) are not "
                "supported; give the values under their variable names"
            )
        if source is not None:
            target = _source_path(path, b, "source", base, confine)
            ps = read_ssv(target, f"the ParameterBinding source of {_where(path, elem)}")
        else:
            inline = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if inline is None:
                raise SystemInputError(
                    f"{_where(path, b)}: a ParameterBinding has neither a source nor inline "
                    "values")
            ps = _parse_parameter_set(inline, path)
        out.append(ParameterBinding(parameters=ps, source=source, prefix=prefix))
    return tuple(out)


def _source_path(path: Path, elem: etree._Element, attr: str, base: Path,
                 confine: Path | None) -> Path:
    """``base / elem.attr`` of a file reference; with ``confine`` (an archive's extraction
    folder) it must lie inside it: a relative path without ``..`` that leaves the folder, no
    absolute path, no URI."""
    source = elem.get(attr)
    if not source:
        raise SystemInputError(f"{_where(path, elem)}: no {attr} attribute")
    if confine is not None:
        inside = (base / source).resolve()
        root = confine.resolve()
        if ("://" in source or source.startswith(("/", "\\")) or ":" in source
                or not inside.is_relative_to(root)):
            raise SystemInputError(f"{_where(path, elem)}: {attr} = {source!r} points outside "
                                   "the archive; expected a path inside it")
    return base / source


def read_ssd(path: str | Path, confine: str | Path | None = None) -> SystemStructure:
    """Read a ``.ssd`` file (``.ssv`` sources are resolved relative to it).

    Parameters
    ----------
    path : str or Path
        The ``.ssd`` file.
    confine : str or Path, optional
        A folder every referenced file (component and parameter-binding sources) must lie in
        (an archive's extraction folder, :func:`open_system`).

    Raises
    ------
    SystemInputError
        If the file is not an SSP 1.0 system structure, is malformed (the message names the
        file, line and element), references a file outside ``confine``, or uses what the
        master cannot run (nested systems).
    """
    path = Path(path)
    try:
        return _read_ssd(path, None if confine is None else Path(confine))
    except SystemInputError:
        raise
    except (ValueError, TypeError, KeyError) as exc:  # a dataclass rejected a read value
        raise SystemInputError(f"{path}: {' '.join(str(exc).split())}") from None


def _read_ssd(path: Path, confine: Path | None) -> SystemStructure:
    root = _parse_xml(path, ".ssd")
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SystemInputError(
            f"{path}: root element {root.tag} is not ssd:SystemStructureDescription"
        )
    system = root.find("ssd:System", NS)
    if system is None:
        raise SystemInputError(f"{path}: no ssd:System element")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise SystemInputError(f"{path}: nested systems are not supported; flatten the system")
    base = path.parent
    components = []
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        ctype = c.get("type", _FMU_TYPE)
        if ctype != _FMU_TYPE:
            raise SystemInputError(f"{_where(path, c)}: type {ctype!r} is not an FMU")
        _source_path(path, c, "source", base, confine)
        connectors = []
        for k in c.findall("ssd:Connectors/ssd:Connector", NS):
            typed = [e for e in k if etree.QName(e).namespace == NS["ssc"]]
            if len(typed) > 1:
                raise SystemInputError(f"{_where(path, k)}: more than one type element")
            if typed and etree.QName(typed[0]).localname not in _TYPES:
                raise SystemInputError(f"{_where(path, k)}: unknown type element "
                                       f"{etree.QName(typed[0]).localname!r}; expected one of "
                                       f"{_TYPES}")
            try:
                connectors.append(
                    Connector(
                        name=k.get("name"),
                        kind=k.get("kind"),
                        unit=typed[0].get("unit") if typed else None,
                        type=etree.QName(typed[0]).localname if typed else "Real",
                    )
                )
            except ValueError as exc:
                raise SystemInputError(f"{_where(path, k)}: {exc}") from None
        names = [k.name for k in connectors]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SystemInputError(f"{_where(path, c)}: connectors given twice: {dup}")
        ann = _annotation(c)
        rate = _number(path, ann, "rate", int, "1") if ann is not None else 1
        try:
            components.append(
                Component(
                    name=c.get("name"),
                    source=c.get("source"),
                    connectors=tuple(connectors),
                    parameter_bindings=_read_bindings(c, base, path, confine),
                    rate=rate,
                )
            )
        except ValueError as exc:
            if isinstance(exc, SystemInputError):
                raise
            raise SystemInputError(f"{_where(path, c)}: {exc}") from None
    connections = []
    for k in system.findall("ssd:Connections/ssd:Connection", NS):
        if k.get("startElement") is None or k.get("endElement") is None:
            raise SystemInputError(
                f"{_where(path, k)}: connection {k.get('startConnector')} -> "
                f"{k.get('endConnector')}: connections to system connectors are not supported"
            )
        lt = k.find("ssc:LinearTransformation", NS)
        factor = offset = None
        if lt is not None:
            factor = _number(path, lt, "factor", float, "1.0")
            offset = _number(path, lt, "offset", float, "0.0")
        try:
            connections.append(
                Connection(
                    k.get("startElement"),
                    k.get("startConnector"),
                    k.get("endElement"),
                    k.get("endConnector"),
                    factor,
                    offset,
                )
            )
        except ValueError as exc:
            raise SystemInputError(f"{_where(path, k)}: {exc}") from None
    scenario = None
    for a in root.findall("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") == SCENARIO_ANNOTATION_TYPE:
            scenario = ScenarioAnnotation.from_element(a)
    de = root.find("ssd:DefaultExperiment", NS)
    experiment = DefaultExperiment()
    if de is not None:
        ann = _annotation(de)
        try:
            experiment = DefaultExperiment(
                start_time=_number(path, de, "startTime", float, "0.0"),
                stop_time=(_number(path, de, "stopTime") if de.get("stopTime") is not None
                           else None),
                step=_number(path, ann, "step") if ann is not None and ann.get("step") else None,
                algorithm=ann.get("algorithm") if ann is not None else None,
            )
        except ValueError as exc:
            if isinstance(exc, SystemInputError):
                raise
            raise SystemInputError(f"{_where(path, de)}: {exc}") from None
    return SystemStructure(
        name=root.get("name"),
        components=tuple(components),
        connections=tuple(connections),
        parameter_bindings=_read_bindings(system, base, path, confine),
        default_experiment=experiment,
        system_name=system.get("name", "root"),
        description=root.get("description"),
        scenario=scenario,
    )


# ---------------------------------------------------------------------------------- writing
def _parameter_set_element(ps: ParameterSet, tag: str) -> etree._Element:
    elem = etree.Element(tag, nsmap={"ssv": NS["ssv"]})
    elem.set("version", "1.0")
    elem.set("name", ps.name)
    params = etree.SubElement(elem, _q("ssv", "Parameters"))
    for key, value in ps.values.items():
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=key)
        etree.SubElement(p, _q("ssv", "Real"), value=_fmt(value))
    return elem


def write_ssv(ps: ParameterSet, path: str | Path) -> Path:
    """Write a parameter set as an SSV 1.0 file."""
    path = Path(path)
    elem = _parameter_set_element(ps, _q("ssv", "ParameterSet"))
    return atomic_write_bytes(
        path, etree.tostring(elem, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    )


def _add_annotation(parent: etree._Element, osp: etree._Element | None = None,
                    **attrs: str) -> None:
    """``ssd:Annotations`` with the master's annotation (``attrs``) and, when given, the OSP
    annotation holding ``osp`` (libcosim matches the literal prefixes ``ssd``, ``ssc``,
    ``osp``)."""
    anns = etree.SubElement(parent, _q("ssd", "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=ANNOTATION_TYPE)
    etree.SubElement(ann, f"{{{_PT_NS}}}Master", **attrs)
    if osp is not None:
        etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP_ANNOTATION_TYPE).append(osp)


def _osp(tag: str, **attrs: str) -> etree._Element:
    """An OSP element; its namespace is declared on the root (libcosim's parser reads a
    namespace declaration on ``osp:Algorithm`` as an unknown algorithm)."""
    return etree.Element(f"{{{_OSP_NS}}}{tag}", **attrs)


def _write_bindings(parent: etree._Element, bindings: Sequence[ParameterBinding]) -> None:
    if not bindings:
        return
    pbs = etree.SubElement(parent, _q("ssd", "ParameterBindings"))
    for b in bindings:
        pb = etree.SubElement(pbs, _q("ssd", "ParameterBinding"))
        if b.prefix:
            pb.set("prefix", b.prefix)
        if b.source is not None:
            pb.set("source", b.source)
        else:
            pv = etree.SubElement(pb, _q("ssd", "ParameterValues"))
            pv.append(_parameter_set_element(b.parameters, _q("ssv", "ParameterSet")))


def _ssd_element(s: SystemStructure) -> etree._Element:
    root = etree.Element(
        _q("ssd", "SystemStructureDescription"),
        nsmap={"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"], "pt": _PT_NS,
               "osp": _OSP_NS},
    )
    root.set("version", "1.0")
    root.set("name", s.name)
    if s.description:
        root.set("description", s.description)
    system = etree.SubElement(root, _q("ssd", "System"), name=s.system_name)
    _write_bindings(system, s.parameter_bindings)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    for c in s.components:
        ce = etree.SubElement(elements, _q("ssd", "Component"), name=c.name, source=c.source)
        ce.set("type", _FMU_TYPE)
        if c.connectors:
            cs = etree.SubElement(ce, _q("ssd", "Connectors"))
            for k in c.connectors:
                ke = etree.SubElement(cs, _q("ssd", "Connector"), name=k.name, kind=k.kind)
                typed = etree.SubElement(ke, _q("ssc", k.type))
                if k.unit and k.type == "Real":
                    typed.set("unit", k.unit)
        _write_bindings(ce, c.parameter_bindings)
        if c.rate != 1:
            step = s.default_experiment.step
            hint = None if step is None else _osp("StepSizeHint", value=_fmt(c.rate * step))
            _add_annotation(ce, hint, rate=str(c.rate))
    if s.connections:
        cons = etree.SubElement(system, _q("ssd", "Connections"))
        for k in s.connections:
            ke = etree.SubElement(
                cons,
                _q("ssd", "Connection"),
                startElement=k.start_element,
                startConnector=k.start_connector,
                endElement=k.end_element,
                endConnector=k.end_connector,
            )
            if k.has_transformation:
                etree.SubElement(
                    ke,
                    _q("ssc", "LinearTransformation"),
                    factor=_fmt(1.0 if k.factor is None else k.factor),
                    offset=_fmt(0.0 if k.offset is None else k.offset),
                )
    de = s.default_experiment
    dee = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_fmt(de.start_time))
    if de.stop_time is not None:
        dee.set("stopTime", _fmt(de.stop_time))
    attrs = {}
    if de.step is not None:
        attrs["step"] = _fmt(de.step)
    if de.algorithm is not None:
        attrs["algorithm"] = de.algorithm
    if attrs:
        algorithm = None
        if de.step is not None:
            algorithm = _osp("Algorithm")
            etree.SubElement(algorithm, f"{{{_OSP_NS}}}FixedStepAlgorithm",
                             baseStepSize=_fmt(de.step))
        _add_annotation(dee, algorithm, **attrs)
    if s.scenario is not None:
        etree.SubElement(root, _q("ssd", "Annotations")).append(s.scenario.element())
    return root


def ssd_to_string(s: SystemStructure) -> bytes:
    """The ``.ssd`` XML of a system structure."""
    return etree.tostring(
        _ssd_element(s), xml_declaration=True, encoding="UTF-8", pretty_print=True
    )


def write_ssd(s: SystemStructure, path: str | Path) -> Path:
    """Write ``SystemStructure.ssd`` (and every binding's external ``.ssv`` next to it)."""
    path = Path(path)
    atomic_write_bytes(path, ssd_to_string(s))
    for b in (*s.parameter_bindings, *(b for c in s.components for b in c.parameter_bindings)):
        if b.source is not None:
            target = path.parent / b.source
            target.parent.mkdir(parents=True, exist_ok=True)
            write_ssv(b.parameters, target)
    return path


def write_ssp(s: SystemStructure, path: str | Path, fmus: Mapping[str, str | Path],
              parameter_sets: Mapping[str, ParameterSet] | None = None,
              comment: str = "") -> Path:
    """Write an ``.ssp`` archive: ``SystemStructure.ssd``, the ``.ssv`` files and the FMUs.

    Parameters
    ----------
    fmus : mapping
        Component ``source`` (as written in the SSD) -> FMU file on disk. Every component's
        source must be given.
    parameter_sets : mapping, optional
        Archive path -> a further ``.ssv`` written into the archive and bound nowhere (the
        values of the bindings under component-qualified names, for a tool that takes one
        parameter set: fmpy's ``simulate_ssp``).
    comment : str
        The archive's zip comment (ASCII).
    """
    path = Path(path)
    missing = sorted({c.source for c in s.components} - set(fmus))
    if missing:
        raise ExportError(f"write_ssp: no FMU file given for the sources {missing}")
    with tempfile.TemporaryDirectory() as tmp:
        ssd = write_ssd(s, Path(tmp) / "SystemStructure.ssd")
        for name, ps in (parameter_sets or {}).items():
            target = Path(tmp) / name
            target.parent.mkdir(parents=True, exist_ok=True)
            write_ssv(ps, target)

        def pack(partial: Path) -> None:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.comment = comment.encode("ascii")
                zf.write(ssd, "SystemStructure.ssd")
                for f in sorted(Path(tmp).rglob("*.ssv")):
                    zf.write(f, f.relative_to(tmp).as_posix())
                for source, fmu in fmus.items():
                    zf.write(fmu, source)

        atomic_write(path, pack, suffix=".ssp")
    return path


def qualified_parameter_set(s: SystemStructure) -> ParameterSet:
    """Every binding's value under its component-qualified name (``controller.phi0[1]``), after
    :meth:`SystemStructure.parameter_values`: the one parameter set of the system."""
    values = s.parameter_values()
    return ParameterSet(s.name, {f"{comp}.{var}": v for comp, vs in values.items()
                                 for var, v in vs.items()})


def with_component_bindings(s: SystemStructure, folder: str = "parameters") -> SystemStructure:
    """``s`` with its parameter values bound on the components, one ``.ssv`` each.

    Each component gets one binding, ``<folder>/<component>.ssv``, with its values after every
    binding of ``s`` (:meth:`SystemStructure.parameter_values`) under names relative to it;
    the system keeps no binding. The values every reader applies are unchanged. libcosim's SSP
    loader reads bindings only on components (those of the system, and a binding's
    ``prefix``, it ignores), so this is the form it runs as written.
    """
    values = s.parameter_values()
    comps = tuple(replace(c, parameter_bindings=(ParameterBinding(
        ParameterSet(f"{s.name}.{c.name}", values[c.name]),
        source=f"{folder}/{c.name}.ssv"),) if values[c.name] else ()) for c in s.components)
    return replace(s, components=comps, parameter_bindings=())


@contextlib.contextmanager
def open_system(path: str | Path) -> Iterator[tuple[SystemStructure, Path]]:
    """Open an ``.ssp`` archive or an ``.ssd`` file.

    Yields ``(structure, base)`` where ``base`` is the folder the components' ``source`` paths
    are relative to (a temporary extraction of the archive, removed on exit).
    """
    path = Path(path)
    if not path.exists():
        raise SystemInputError(f"{path}: no such file")
    if path.is_dir():
        raise SystemInputError(f"{path}: is a folder; expected an .ssp archive or an .ssd file")
    if path.suffix.lower() == ".ssd":
        yield read_ssd(path), path.parent
        return
    if not zipfile.is_zipfile(path):
        raise SystemInputError(f"{path}: expected an .ssp archive (zip) or an .ssd file")
    tmp = Path(tempfile.mkdtemp(prefix="ptczd_ssp_"))
    try:
        try:
            with zipfile.ZipFile(path) as zf:
                member = unsafe_member(zf.namelist())
                if member is not None:
                    raise SystemInputError(f"{path}: unsafe member name {member!r} (it "
                                           "would be written outside the archive's folder)")
                zf.extractall(tmp)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
            raise SystemInputError(f"{path}: a damaged archive: {exc}") from None
        ssd = tmp / "SystemStructure.ssd"
        if not ssd.exists():
            raise SystemInputError(f"{path}: the archive has no SystemStructure.ssd")
        try:
            structure = read_ssd(ssd, confine=tmp)
        except SystemInputError as exc:
            raise SystemInputError(f"{path}: {str(exc).replace(f'{tmp}{os.sep}', '')}") from None
        yield structure, tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
