"""Compose a system structure from FMUs by port names.

The project's blocks share port names (``r_a[1..3]``, ``phi_cmd[1..n]``, ...), so a system is
described by which vector port feeds which: ``("plant", "r_a", "sensor", "r")`` connects
``plant.r_a[i]`` to ``sensor.r[i]`` for every element ``i``. The connectors and connections are
read off each FMU's model description; the result is an ordinary
:class:`~ptczd_cosim.ssp.SystemStructure` (write it with :func:`~ptczd_cosim.ssp.write_ssp`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import SimulationError
from ..ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    ParameterBinding,
    ParameterSet,
    SystemStructure,
)
from .description import FmuInfo, read_fmu_info

__all__ = ["port_elements", "compose", "CLOSED_LOOP_WIRING"]

#: The closed loop of the project's shared port names (plant, controller, reference, sensor):
#: (start component, start port, end component, end port).
CLOSED_LOOP_WIRING: tuple[tuple[str, str, str, str], ...] = (
    ("reference", "r_d", "controller", "r_d"),
    ("reference", "r_d_dot", "controller", "r_d_dot"),
    ("plant", "r_a", "sensor", "r"),
    ("plant", "r_a_dot", "sensor", "r_dot"),
    ("plant", "r_a_ddot", "sensor", "r_ddot"),
    ("sensor", "r_m", "controller", "r_a"),
    ("sensor", "r_m_dot", "controller", "r_a_dot"),
    ("sensor", "r_m_ddot", "controller", "r_a_ddot"),
    ("controller", "phi", "plant", "phi_cmd"),
    ("plant", "phi", "controller", "phi_a"),
    ("plant", "phi_dot", "controller", "phi_a_dot"),
    ("plant", "phi_ddot", "controller", "phi_a_ddot"),
)

_INDEX = re.compile(r"^(?P<base>[^\[]+)(\[(?P<idx>[0-9,]+)\])?$")


def port_elements(info: FmuInfo, base: str) -> list[str]:
    """The scalar variables of the port ``base`` (``base`` itself, or ``base[1]``, ``base[2]``,
    ... in index order, matrices row-major); an element name such as ``phi[4]`` is the port of
    that one element."""
    if "[" in base:
        return [base] if base in info.variables else []
    found = []
    for name in info.variables:
        m = _INDEX.match(name)
        if m and m.group("base") == base:
            idx = tuple(int(i) for i in m.group("idx").split(",")) if m.group("idx") else ()
            found.append((idx, name))
    return [name for _, name in sorted(found)]


def compose(
    name: str,
    fmus: Mapping[str, str | Path],
    wiring: Sequence[tuple[str, str, str, str]],
    parameters: Mapping[str, float] | None = None,
    experiment: DefaultExperiment | None = None,
    rates: Mapping[str, int] | None = None,
    require_inputs: bool = True,
) -> tuple[SystemStructure, dict[str, Path]]:
    """Build a system structure from FMUs and a port wiring.

    Parameters
    ----------
    name : str
        System name.
    fmus : mapping
        Component name -> FMU file.
    wiring : sequence of (start component, start port, end component, end port)
        Vector ports connected element by element (their sizes must agree).
    parameters : mapping, optional
        ``component.variable`` -> value, written as a system-level parameter binding.
    experiment : DefaultExperiment, optional
        Start and stop time, step, algorithm.
    rates : mapping, optional
        Component -> rate (stepped every ``rate`` base steps).
    require_inputs : bool
        Raise if an input of some FMU is left unconnected.

    Returns
    -------
    (SystemStructure, dict)
        The structure (sources ``resources/<file name>``) and the map source -> FMU file that
        :func:`~ptczd_cosim.ssp.write_ssp` takes.
    """
    infos = {c: read_fmu_info(p) for c, p in fmus.items()}
    kinds: dict[str, dict[str, str]] = {c: {} for c in fmus}
    connections = []
    for a, port_a, b, port_b in wiring:
        if a not in infos or b not in infos:
            raise SimulationError(f"wiring {a}.{port_a} -> {b}.{port_b}: unknown component")
        starts, ends = port_elements(infos[a], port_a), port_elements(infos[b], port_b)
        if not starts or len(starts) != len(ends):
            raise SimulationError(
                f"wiring {a}.{port_a} ({len(starts)} elements) -> {b}.{port_b} ({len(ends)} "
                "elements): the ports must exist and have the same size"
            )
        for s, e in zip(starts, ends, strict=True):
            kinds[a][s] = "output"
            kinds[b][e] = "input"
            connections.append(Connection(a, s, b, e))
    if require_inputs:
        for c, info in infos.items():
            free = [
                n for n, v in info.variables.items() if v.causality == "input" and n not in kinds[c]
            ]
            if free:
                raise SimulationError(f"{c}: inputs left unconnected: {free}")
    sources = {c: f"resources/{Path(p).name}" for c, p in fmus.items()}
    comps = tuple(
        Component(
            c,
            sources[c],
            tuple(Connector(n, k, infos[c].unit(n) or None) for n, k in kinds[c].items()),
            rate=int((rates or {}).get(c, 1)),
        )
        for c in fmus
    )
    bindings = (ParameterBinding(ParameterSet(name, dict(parameters))),) if parameters else ()
    structure = SystemStructure(
        name,
        comps,
        tuple(connections),
        parameter_bindings=bindings,
        default_experiment=experiment or DefaultExperiment(),
    )
    return structure, {sources[c]: Path(p) for c, p in fmus.items()}
