"""A part of a system stepped from outside: some of its components, with the connections that
cross to the rest of the system replaced by values given and read between steps.

A :class:`Part` loads the components it is given of an ``.ssd``/``.ssp`` (their connections
among themselves, their parameter values) into a :class:`~ptczd_cosim.master.Master` and exposes
the inputs that other components fed (:meth:`Part.set_inputs`) and the outputs that fed other
components (:meth:`Part.outputs`). One :meth:`Part.step` is one communication step of the
master's compiled runner, ``t_j -> t_{j+1}``. Two parts joined by values carried between their
steps run the system with a one-step transport delay on the connections from the part that
reads its inputs at ``t_j`` (:mod:`.split`); the DDS endpoints (:mod:`ptczd_cosim.ros`) carry the
same values between processes.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import FmiCallError, SimulationError, SystemInputError
from ..master.simulation import Master
from ..results import SimulationResult
from ..ssp import ParameterBinding, ParameterSet, SystemStructure, open_system

__all__ = ["Part", "sub_structure", "crossing_connections"]


def sub_structure(structure: SystemStructure, keep: Sequence[str]) -> SystemStructure:
    """The structure with only the components ``keep``, the connections among them and their
    parameter values.

    Raises
    ------
    SystemInputError
        For a name that is not a component of ``structure``.
    """
    names = [c.name for c in structure.components]
    unknown = sorted(set(keep) - set(names))
    if unknown or not keep:
        raise SystemInputError(f"system {structure.name!r}: components {unknown or list(keep)}; "
                               f"expected some of {names}")
    kept = set(keep)
    values = structure.parameter_values()
    binding = ParameterBinding(ParameterSet(
        f"{structure.name}:{'+'.join(keep)}",
        {f"{c}.{v}": x for c in keep for v, x in values[c].items()}))
    return dataclasses.replace(
        structure,
        name=structure.name,
        components=tuple(dataclasses.replace(c, parameter_bindings=())
                         for c in structure.components if c.name in kept),
        connections=tuple(con for con in structure.connections
                          if con.start_element in kept and con.end_element in kept),
        parameter_bindings=(binding,),
    )


def crossing_connections(structure: SystemStructure, keep: Sequence[str]):
    """``(into, out_of)``: the connections of ``structure`` that end in ``keep`` from outside
    it, and those that start in ``keep`` and end outside it."""
    kept = set(keep)
    into = tuple(c for c in structure.connections
                 if c.end_element in kept and c.start_element not in kept)
    out = tuple(c for c in structure.connections
                if c.start_element in kept and c.end_element not in kept)
    return into, out


class Part:
    """Some components of a system, stepped one communication step at a time (a context
    manager).

    Parameters
    ----------
    system : path-like
        An ``.ssd`` or ``.ssp``.
    components : sequence of str
        The components of the part.
    inputs : sequence of str
        ``component.variable`` inputs of the part given by :meth:`set_inputs`, in this order.
    outputs : sequence of str
        ``component.variable`` outputs read by :meth:`outputs`, in this order.
    stop_time, step : float, optional
        As for :class:`~ptczd_cosim.master.Master`.
    record : sequence of str, optional
        Recorded variables (default: every output of the part); ``outputs`` and ``inputs``
        are added.
    fast : bool or "auto"
        The master's engine.
    """

    def __init__(self, system: str | Path, components: Sequence[str], inputs: Sequence[str],
                 outputs: Sequence[str], *, stop_time: float | None = None,
                 step: float | None = None, record: Sequence[str] | None = None,
                 fast: bool | str = "auto") -> None:
        self.path = Path(system)
        self.components = tuple(components)
        self.input_names = tuple(inputs)
        self.output_names = tuple(outputs)
        for name in (*self.input_names, *self.output_names):
            comp, _, var = name.partition(".")
            if comp not in self.components or not var:
                raise SystemInputError(f"{name!r}: expected 'component.variable' with a "
                                       f"component of the part {list(self.components)}")
        self._stop_time, self._step, self._record, self._fast = stop_time, step, record, fast
        self._stack: contextlib.ExitStack | None = None
        self.master: Master | None = None

    def __enter__(self) -> Part:
        stack = contextlib.ExitStack()
        try:
            structure, base = stack.enter_context(open_system(self.path))
            self.structure = structure
            sub = sub_structure(structure, self.components)
            def load(record):
                return Master(sub, base=base, stop_time=self._stop_time, step=self._step,
                              record=record, fast=self._fast)

            if self._record is None:  # every output, and the inputs given from outside
                with load(None) as probe:
                    record = list(probe.system.record)
            else:
                record = list(self._record)
            record = list(dict.fromkeys([*record, *self.output_names, *self.input_names]))
            self.master = stack.enter_context(load(record))
            self._bind()
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stack is not None:
            stack, self._stack = self._stack, None
            stack.close()

    def _bind(self) -> None:
        m = self.master
        by_name = {inst.name: inst for inst in m.instances}
        index = {inst.name: i for i, inst in enumerate(m.instances)}
        groups: dict[str, list[tuple[int, int]]] = {}
        for pos, name in enumerate(self.input_names):
            comp, _, var = name.partition(".")
            v = m.system.infos[m.system.names.index(comp)].variable(var)
            if v.causality != "input":
                raise SystemInputError(f"{name}: causality {v.causality!r}; expected an input")
            groups.setdefault(comp, []).append((pos, v.value_reference))
        #: per component with inputs: (its index in the master's instances, value references,
        #: positions in the input vector)
        self.input_groups = [(index[comp], np.array([r for _, r in items], dtype=np.uint32),
                              np.array([p for p, _ in items], dtype=np.intp))
                             for comp, items in groups.items()]
        self._setters = []
        for comp, items in groups.items():
            inst = by_name[comp]
            n = len(items)
            vr = (ctypes.c_uint * n)(*[r for _, r in items])
            buf = (ctypes.c_double * n)()
            self._setters.append((inst.name, inst.calls()["set_real"],
                                  ctypes.c_void_p(inst.component), vr, buf,
                                  np.frombuffer(buf, dtype=np.float64),
                                  np.array([p for p, _ in items], dtype=np.intp), n))
        try:
            self._out_slots = np.array([m.plan.slot(n) for n in self.output_names],
                                       dtype=np.intp)
        except KeyError as exc:
            raise SystemInputError(f"{exc.args[0]}; the outputs of a part must be read by its "
                                   "plan (recorded or connected)") from None
        self._in_values = np.zeros(len(self.input_names))

    # ------------------------------------------------------------------ a run
    @property
    def step_size(self) -> float:
        """The communication step in s."""
        return self.master.options.step

    def initialize(self, parameters: Mapping[str, float] | None = None,
                   stop_time: float | None = None) -> None:
        """Start a run (:meth:`Master.initialize`); SimulationError when it cannot start."""
        failure = self.master.initialize(parameters, stop_time)
        if failure is not None:
            raise SimulationError(f"{self.path.name} ({'+'.join(self.components)}): "
                                  f"{failure.reason()}")

    def set_inputs(self, values: np.ndarray) -> None:
        """Give the part's inputs (in the order of ``inputs``) for the next step."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(self.input_names),):
            raise ValueError(f"{len(values)} input values; expected {len(self.input_names)}")
        self._in_values[:] = values
        for name, set_real, comp, vr, buf, view, pos, n in self._setters:
            view[:] = values[pos]
            status = set_real(comp, vr, n, buf)
            if status > 1:  # worse than fmi2Warning
                raise FmiCallError(f"{name}: setting {n} inputs failed (status {status})")

    @property
    def output_slots(self) -> np.ndarray:
        """The plan's slots of ``outputs`` (indices into the running engine's values)."""
        return self._out_slots

    def outputs(self) -> np.ndarray:
        """The part's outputs (in the order of ``outputs``) at the current point."""
        return self.master.slot_values(self._out_slots)

    def step(self) -> bool:
        """One communication step; False if the run stopped (see :attr:`failure`)."""
        return self.master.step()

    @property
    def done(self) -> bool:
        return self.master.done

    @property
    def point(self) -> int:
        return self.master.point

    @property
    def failure(self):
        return self.master.failure

    def result(self) -> SimulationResult:
        """The part's result so far (:meth:`Master.result`)."""
        return self.master.result()


class Route:
    """Values of one vector set into inputs of another: ``inputs[dst] = factor * values[src] +
    offset`` (a connection with its linear transformation, vectorised).

    Parameters
    ----------
    links : sequence of (int, str, float, float)
        ``(index into the values, input name, factor, offset)``.
    input_names : sequence of str
        The receiving vector's names.
    """

    def __init__(self, links: Sequence[tuple[int, str, float, float]],
                 input_names: Sequence[str]) -> None:
        pos = {n: i for i, n in enumerate(input_names)}
        self.src = np.array([s for s, _, _, _ in links], dtype=np.intp)
        self.dst = np.array([pos[n] for _, n, _, _ in links], dtype=np.intp)
        self.factor = np.array([f for _, _, f, _ in links], dtype=np.float64)
        self.offset = np.array([o for _, _, _, o in links], dtype=np.float64)
        self.plain = bool(np.all(self.factor == 1.0) and np.all(self.offset == 0.0))

    def apply(self, values: np.ndarray, inputs: np.ndarray) -> None:
        """Write ``values`` into ``inputs`` in place."""
        x = values[self.src]
        inputs[self.dst] = x if self.plain else self.factor * x + self.offset
