"""A system structure resolved against its FMUs: what the plan and the master need.

:func:`load_system` reads each component's model description, checks and resolves the
connections, chooses the recorded variables and derives every component's ports and direct
dependencies (:class:`~.plan.ComponentPorts`) for the planner.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import FmuError, SystemInputError
from ..ssp import Component, SystemStructure
from .description import REAL_TYPES, FmuInfo, read_fmu_info
from .plan import ComponentPorts, Link

__all__ = ["System", "load_system", "apply_overrides", "check_connectors", "KIND_CAUSALITIES"]


@dataclass(frozen=True)
class System:
    """A loaded system: the structure, each component's FMU description, and the plan inputs.

    Attributes
    ----------
    structure : SystemStructure
        The SSD's system.
    base : Path
        Folder the components' sources are relative to.
    infos : tuple of FmuInfo
        Model description of each component, in the structure's order.
    ports, links : tuples
        The planner's view of the components and the connections.
    record : tuple of str
        Recorded ``component.variable`` names.
    parameters : dict
        Component -> variable -> value: the SSD's parameter bindings with the load's overrides.
    """

    structure: SystemStructure
    base: Path
    infos: tuple[FmuInfo, ...]
    ports: tuple[ComponentPorts, ...]
    links: tuple[Link, ...]
    record: tuple[str, ...]
    parameters: dict[str, dict[str, float]]

    @property
    def names(self) -> tuple[str, ...]:
        """Component names, in the structure's order."""
        return tuple(c.name for c in self.structure.components)

    def parameter_values(
        self, parameters: Mapping[str, float] | None = None
    ) -> dict[str, dict[str, float]]:
        """The SSD's parameter values per component with ``parameters`` (``component.variable``
        -> value) applied, each checked to be a settable Real of its FMU.

        Raises
        ------
        ValueError
            For a malformed name, an unknown component or a non-finite value.
        FmuError
            For an unknown variable or one that cannot be given a value.
        """
        values = apply_overrides(self.structure.parameter_values(), parameters)
        for info, name in zip(self.infos, self.names, strict=True):
            for var in values.get(name, {}):
                info.settable(var)
        return values

    def out_of_range(self, values: Mapping[str, Mapping[str, float]]) -> tuple[str, str] | None:
        """The first value of ``values`` (component -> variable -> value) outside the range
        its FMU declares, as ``(component, message)``; None when all lie inside."""
        for info, name in zip(self.infos, self.names, strict=True):
            for var, value in values.get(name, {}).items():
                try:
                    info.check_value(var, value)
                except FmuError as exc:
                    return name, f"component {name!r}: {exc}"
        return None

    def units(self) -> dict[str, str]:
        """Recorded variable -> unit."""
        infos = dict(zip(self.names, self.infos, strict=True))
        return {n: infos[n.partition(".")[0]].unit(n.partition(".")[2]) for n in self.record}


def load_system(
    structure: SystemStructure,
    base: Path,
    rates: Mapping[str, int] | None = None,
    record: Sequence[str] | None = None,
    parameters: Mapping[str, float] | None = None,
) -> System:
    """Resolve a system structure against its FMUs (read from ``base / component.source``),
    after checking every connector against its FMU (:func:`check_connectors`)."""
    comps = structure.components
    index = {c.name: k for k, c in enumerate(comps)}
    rates = dict(rates or {})
    unknown = sorted(set(rates) - set(index))
    if unknown:
        raise ValueError(
            f"rates given for unknown components {unknown}; components are {sorted(index)}"
        )
    read: dict[Path, FmuInfo] = {}  # an FMU shared by components is read once
    for c in comps:
        path = base / c.source
        if path not in read:
            read[path] = read_fmu_info(path)
    infos = tuple(read[base / c.source] for c in comps)
    for c, info in zip(comps, infos, strict=True):
        check_connectors(structure.name, c, info)
    links = []
    for con in structure.connections:
        a, b = index[con.start_element], index[con.end_element]
        va = infos[a].variable(con.start_connector)
        vb = infos[b].variable(con.end_connector)
        if va.type not in REAL_TYPES or vb.type not in REAL_TYPES:
            raise SystemInputError(
                f"connection {con.start} -> {con.end}: only Real connections are supported"
            )
        if va.causality not in ("output", "local", "parameter", "calculatedParameter"):
            raise SystemInputError(
                f"connection {con.start} -> {con.end}: the start has causality {va.causality!r}"
            )
        if vb.causality != "input":
            raise SystemInputError(
                f"connection {con.start} -> {con.end}: the end has causality {vb.causality!r}; "
                "expected 'input'"
            )
        links.append(Link((a, con.start_connector), (b, con.end_connector), con.factor, con.offset))
    if record is None:
        rec = [
            f"{c.name}.{n}"
            for c, info in zip(comps, infos, strict=True)
            for n in info.real_outputs()
        ]
    else:
        rec = list(record)
        dup = sorted({n for n in rec if rec.count(n) > 1})
        if dup:
            raise ValueError(f"recorded variables given twice: {dup}")
    ports = []
    for k, c in enumerate(comps):
        info = infos[k]
        ins = {ln.end[1]: info.variable(ln.end[1]).value_reference
               for ln in links if ln.end[0] == k}
        outs: dict[str, int] = {}
        for ln in links:
            if ln.start[0] == k:
                outs[ln.start[1]] = info.variable(ln.start[1]).value_reference
        for name in rec:
            comp, _, var = name.partition(".")
            if comp == c.name and var not in ins:
                v = info.variable(var)
                if v.type not in REAL_TYPES:
                    raise SystemInputError(f"{name}: only Real variables can be recorded")
                outs[var] = v.value_reference
        depends = {}
        for var in outs:
            v = info.variables[var]
            if v.causality == "output":
                deps = info.depends.get(var, frozenset(ins))
            elif (
                v.causality in ("parameter", "input", "calculatedParameter")
                or v.variability == "constant"
            ):
                deps = frozenset()
            else:  # a local: FMI 2.0 gives no dependencies, assume all inputs
                deps = frozenset(ins)
            depends[var] = frozenset(deps) & frozenset(ins)
        feedthrough = frozenset(d for deps in info.depends.values() for d in deps) & frozenset(ins)
        ports.append(
            ComponentPorts(c.name, int(rates.get(c.name, c.rate)), ins, outs, depends, feedthrough)
        )
    for name in rec:
        comp, _, var = name.partition(".")
        if comp not in index or not var:
            raise ValueError(
                f"recorded variable {name!r}: expected 'component.variable', components "
                f"{sorted(index)}"
            )
    sysm = System(structure, Path(base), infos, tuple(ports), tuple(links), tuple(rec), {})
    values = sysm.parameter_values(parameters)
    refused = sysm.out_of_range(values)
    if refused is not None:  # a binding of the SSD itself outside its FMU's declared range
        raise SystemInputError(f"system {structure.name!r}: {refused[1]}")
    return dataclasses.replace(sysm, parameters=values)


#: SSP connector kind -> the FMI 2.0 causalities it may stand for
KIND_CAUSALITIES: Mapping[str, frozenset[str]] = {
    "input": frozenset({"input"}),
    "output": frozenset({"output"}),
    "parameter": frozenset({"parameter"}),
    "calculatedParameter": frozenset({"calculatedParameter"}),
    "inout": frozenset({"input", "output"}),
}


def _same_type(ssd_type: str, fmi_type: str) -> bool:
    """Whether an SSD connector type (SSP 1.0: ``Real``, ``Integer``, ...) stands for an FMU
    variable type (FMI 2.0: the same names; FMI 3.0: ``Float64`` for ``Real``)."""
    if ssd_type == "Real":
        return fmi_type in REAL_TYPES
    return ssd_type == fmi_type


def check_connectors(system: str, component: Component, info: FmuInfo) -> None:
    """Every connector of ``component`` names a variable of its FMU with the same type, a
    causality its kind allows (:data:`KIND_CAUSALITIES`; ``unspecified`` allows any) and, when
    the connector gives a unit, the same declared unit.

    Raises
    ------
    SystemInputError
        Naming the system, component, connector, what the SSD says and what the FMU declares.
    """
    for k in component.connectors:
        where = f"system {system!r}: component {component.name!r}, connector {k.name!r}"
        v = info.variables.get(k.name)
        if v is None:
            raise SystemInputError(f"{where}: {info.path.name} has no variable {k.name!r}")
        if not _same_type(k.type, v.type):
            raise SystemInputError(f"{where}: type {k.type} in the SSD; {info.path.name} declares "
                                   f"{v.type}")
        allowed = KIND_CAUSALITIES.get(k.kind)
        if allowed is not None and v.causality not in allowed:
            raise SystemInputError(f"{where}: kind {k.kind!r} in the SSD; {info.path.name} "
                                   f"declares causality {v.causality!r}")
        if k.unit is not None and k.unit != info.unit(k.name):
            raise SystemInputError(f"{where}: unit {k.unit!r} in the SSD; {info.path.name} "
                                   f"declares {info.unit(k.name)!r}")


def apply_overrides(
    values: dict[str, dict[str, float]], parameters: Mapping[str, float] | None
) -> dict[str, dict[str, float]]:
    """``values`` (component -> variable -> value) with ``parameters`` (``component.variable``
    -> value) applied; ValueError for an unknown component or a non-finite value."""
    for key, value in (parameters or {}).items():
        comp, _, var = key.partition(".")
        if comp not in values or not var:
            raise ValueError(
                f"parameter {key!r}: expected 'component.variable', components {sorted(values)}"
            )
        if not math.isfinite(float(value)):
            raise ValueError(f"parameter {key} = {value}; expected a finite number")
        values[comp][var] = float(value)
    return values
