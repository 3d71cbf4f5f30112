"""What every plant model returns: the :class:`PlantModel` result, and the argument checks the
plant parameter sets share."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._checks import check_finite, check_positive  # noqa: F401 (re-exported)
from ..blocks.base import Block
from ..errors import ModelError

__all__ = [
    "PlantModel",
    "CONSTRAINT_TOL",
    "check_positive",
    "check_finite",
    "as_tuple",
    "plant_model",
    "derivative_directions",
]

#: Slack (in the constraint's own unit, m for the CTR translations) below which an actuation
#: constraint counts as violated: far above round-off of positions of order 0.1 m, far below
#: any physically meaningful overlap of two tubes.
CONSTRAINT_TOL = 1e-9


@contextlib.contextmanager
def derivative_directions(n: int) -> Iterator[None]:
    """Within the block, CasADi bundles at most ``n`` directions into one derivative function
    (``casadi.GlobalOptions.setMaxNumDir``; CasADi's default is 64).

    A Jacobian by 12 forward directions through a function called many times (the RK4 step of
    a shooting) is otherwise one generated ``fwd12_`` function of about 13 times the function's
    own size: with ``n = 1`` it is the ``fwd1_`` function, which second derivatives need
    anyway, called once per direction. The derivatives are the same operations, direction by
    direction, so the same numbers to the last bit; the generated C is a fraction of the size
    and compiles in a fraction of the time. The previous bound is restored on exit (the option
    is global: the block must not run while another thread builds CasADi functions).
    """
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n = {n!r}; expected an integer >= 1")
    previous = ca.GlobalOptions.getMaxNumDir()
    ca.GlobalOptions.setMaxNumDir(n)
    try:
        yield
    finally:
        ca.GlobalOptions.setMaxNumDir(previous)


def as_tuple(name: str, values: Sequence[float], n: int | None = None) -> tuple[float, ...]:
    """``values`` as a tuple of floats, of length ``n`` when given."""
    out = tuple(float(v) for v in values)
    if n is not None and len(out) != n:
        raise ValueError(f"{name} has {len(out)} entries; expected {n}")
    return out


@dataclass(frozen=True)
class PlantModel:
    """A robot plant: kinematics, exact Jacobian, backbone and the co-simulation block.

    Parameters
    ----------
    name : str
        ``"cdr"``, ``"ctr"``, ...
    kinematics : casadi.Function
        ``phi (n) -> r_a (3)``: tip position in m (eq. 10 of Tan, Yu and Huang).
    jacobian : casadi.Function
        ``phi (n) -> J (3 x n)``: ``J = d r_a / d phi`` by algorithmic differentiation (eq. 11).
    backbone : casadi.Function
        ``phi (n) -> points (3 x K)``: points along the robot from base to tip, m, for drawing.
    block : Block
        Actuators plus kinematics, advanced over one communication step (see
        :func:`ptczd_cosim.plants.plant_block.assemble_plant_block`).
    actuator_names, actuator_units, actuator_descriptions : tuple of str
        One entry per actuator, in the order of ``phi``.
    actuator_lower, actuator_upper : tuple of float
        Range of each actuator (its own unit) used to validate initial positions.
    actuators : tuple
        The :class:`~ptczd_cosim.plants.actuators.Actuator` of each channel.
    phi_home : tuple of float
        Default initial actuator positions (the block's ``phi0`` start values).
    constraint : casadi.Function or None
        ``phi -> g (n_c)``; the actuation is admissible when every ``g_i >= 0``.
    constraint_messages : tuple of str
        What ``g_i < 0`` means, one per constraint.
    params : object
        The frozen parameter set the model was built from.
    metadata : Mapping
        Sources of the default parameters and build options.
    """

    name: str
    kinematics: ca.Function
    jacobian: ca.Function
    backbone: ca.Function
    block: Block
    actuator_names: tuple[str, ...]
    actuator_units: tuple[str, ...]
    actuator_descriptions: tuple[str, ...]
    actuator_lower: tuple[float, ...]
    actuator_upper: tuple[float, ...]
    actuators: tuple
    phi_home: tuple[float, ...]
    constraint: ca.Function | None = None
    constraint_messages: tuple[str, ...] = ()
    params: object = None
    metadata: Mapping[str, object] = field(default_factory=dict)

    @property
    def n_actuators(self) -> int:
        return len(self.actuator_names)

    def check_actuators(self, phi: Sequence[float]) -> np.ndarray:
        """Return ``phi`` as an array, or raise when it is not an admissible actuation.

        Raises
        ------
        ValueError
            Wrong length or a non-finite entry.
        ModelError
            An actuation constraint is violated (the message names it and the values).
        """
        arr = np.asarray(phi, dtype=float).ravel()
        if arr.size != self.n_actuators:
            raise ValueError(
                f"{self.name}: phi has {arr.size} entries; expected {self.n_actuators}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.name}: phi = {arr.tolist()} contains a non-finite entry")
        if self.constraint is not None:
            g = np.asarray(self.constraint(arr), dtype=float).ravel()
            for gi, msg in zip(g, self.constraint_messages, strict=True):
                if gi < -CONSTRAINT_TOL:
                    values = ", ".join(
                        f"{n} = {v:.6g} {u}"
                        for n, v, u in zip(self.actuator_names, arr, self.actuator_units,
                                           strict=True)
                    )
                    raise ModelError(f"{self.name}: {msg} (violated by {-gi:.3g}); {values}")
        return arr

    def tip(self, phi: Sequence[float]) -> np.ndarray:
        """Tip position (m) at a checked actuation ``phi``."""
        return np.asarray(self.kinematics(self.check_actuators(phi)), dtype=float).ravel()

    def jacobian_at(self, phi: Sequence[float]) -> np.ndarray:
        """Jacobian (3 x n) at a checked actuation ``phi``."""
        return np.asarray(self.jacobian(self.check_actuators(phi)), dtype=float)


def plant_model(name: str, kinematics: ca.Function, jacobian: ca.Function,
                backbone: ca.Function, block: Block, names: Sequence[str],
                descriptions: Sequence[str], actuators: Sequence, phi_home: Sequence[float],
                params: object, constraint: ca.Function | None = None,
                constraint_messages: Sequence[str] = ()) -> PlantModel:
    """A :class:`PlantModel` whose actuator facts are read off its actuator channels."""
    return PlantModel(
        name=name,
        kinematics=kinematics,
        jacobian=jacobian,
        backbone=backbone,
        block=block,
        actuator_names=tuple(names),
        actuator_units=tuple(a.unit for a in actuators),
        actuator_descriptions=tuple(descriptions),
        actuator_lower=tuple(a.lower for a in actuators),
        actuator_upper=tuple(a.upper for a in actuators),
        actuators=tuple(actuators),
        phi_home=tuple(phi_home),
        constraint=constraint,
        constraint_messages=tuple(constraint_messages),
        params=params,
        metadata=dict(block.metadata),
    )
