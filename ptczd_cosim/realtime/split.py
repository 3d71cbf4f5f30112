"""A system co-simulated in two parts joined with a one-step transport delay.

:func:`run_split` steps two :class:`~.part.Part` s of one system in lockstep: at every
communication point ``t_j`` each part steps to ``t_{j+1}`` with its crossing inputs set from the
other part's outputs at ``t_j`` (Jacobi between the parts, each part's own scheme within). With
the parts robot (plant, sensor, encoders) and controller (reference, controller) this is the
Gauss-Seidel co-simulation of the whole system (plant first) with a one-period transport delay
on the measurement connections, and it is the loop that two processes run over DDS when every
sample arrives in its period (:mod:`ptczd_cosim.ros`): the reference of that loop, value for
value (the tests compare them bit for bit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import SystemInputError
from ..results import SimulationResult
from ..ssp import open_system
from .part import Part, Route, crossing_connections

__all__ = ["run_split", "split_ports", "part_parameters"]


def split_ports(structure, first: Sequence[str]) -> dict[str, tuple]:
    """For the parts ``first`` and the rest of ``structure``: each part's crossing outputs and
    inputs, and the connections between them as ``(output, input, factor, offset)``."""
    names = [c.name for c in structure.components]
    second = tuple(n for n in names if n not in first)
    if not second or len(second) == len(names):
        raise SystemInputError(f"parts {list(first)}: expected some, not all, of {names}")
    out = {}
    for part, other in ((tuple(first), second), (second, tuple(first))):
        into, _ = crossing_connections(structure, part)
        ins = tuple(dict.fromkeys(c.end for c in into))
        _, from_other = crossing_connections(structure, other)
        outs = tuple(dict.fromkeys(c.start for c in from_other))
        out[part] = (outs, ins, tuple(
            (c.start, c.end, 1.0 if c.factor is None else c.factor,
             0.0 if c.offset is None else c.offset) for c in into))
    return out


def part_parameters(parameters: Mapping[str, float] | None,
                    components: Sequence[str]) -> dict[str, float]:
    """The ``component.variable`` values of ``parameters`` that belong to ``components``."""
    keep = set(components)
    return {k: v for k, v in (parameters or {}).items() if k.partition(".")[0] in keep}


def run_split(system: str | Path, first: Sequence[str], *, stop_time: float | None = None,
              parameters: Mapping[str, float] | None = None,
              fast: bool | str = "auto") -> tuple[SimulationResult, SimulationResult]:
    """Co-simulate ``system`` as two parts, ``first`` and the other components, joined with a
    one-step transport delay in both directions (Jacobi between the parts).

    Returns
    -------
    (SimulationResult, SimulationResult)
        The results of ``first`` and of the other part (each its outputs and crossing inputs).
    """
    with open_system(system) as (structure, _):
        ports = split_ports(structure, first)
    (a_names, (a_outs, a_ins, a_links)), (b_names, (b_outs, b_ins, b_links)) = ports.items()
    parts = []
    for names, ins in ((a_names, a_ins), (b_names, b_ins)):
        # a part's outputs are those the other part reads
        own_outs = tuple(o for o in (a_outs + b_outs) if o.partition(".")[0] in names)
        parts.append(Part(system, names, ins, own_outs, stop_time=stop_time, fast=fast))
    a, b = parts
    with a, b:
        routes = []
        for dst, src, links in ((a, b, a_links), (b, a, b_links)):
            pos = {n: i for i, n in enumerate(src.output_names)}
            routes.append(Route([(pos[o], i, f, off) for o, i, f, off in links],
                                dst.input_names))
        a.initialize(part_parameters(parameters, a.components), stop_time)
        b.initialize(part_parameters(parameters, b.components), stop_time)
        u_a, u_b = np.zeros(len(a.input_names)), np.zeros(len(b.input_names))
        while not (a.done or b.done):
            y_a, y_b = a.outputs(), b.outputs()
            routes[0].apply(y_b, u_a)
            routes[1].apply(y_a, u_b)
            a.set_inputs(u_a)
            b.set_inputs(u_b)
            if not (a.step() and b.step()):
                break
        return a.result(), b.result()
