"""Options of a co-simulation, its time grid, and what a runner is given to execute.

The clock is an integer step counter: the communication point ``j`` is ``t_j = t0 + j*h``, and a
run to ``stop_time`` has :func:`grid_steps` transitions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from .plan import Plan

__all__ = ["GRID_TOLERANCE", "SimulationOptions", "RunSetup", "grid_steps"]

#: Relative mismatch allowed between ``stop_time - start_time`` and a whole number of steps:
#: a few ulps of the quotient, so that 10 s / 1 ms is accepted and 10 s / 3 ms is not.
GRID_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SimulationOptions:
    """Options fixed when a system is loaded (see :class:`~.simulation.Master`).

    Parameters
    ----------
    step : float
        Base communication step ``h`` in s.
    start_time : float
        ``t0`` in s.
    algorithm : {"gauss-seidel", "jacobi"}
        Coupling scheme.
    rates : mapping
        Component -> step every ``rate`` base steps.
    record : tuple of str or None
        ``component.variable`` to record (None: every Real output).
    record_every : int
        Record every ``record_every``-th communication point (and the last one).
    iterate : bool
        Solve algebraic loops by fixed-point sweeps.
    atol, rtol : float
        Convergence test of the sweeps (absolute in the variable's unit, relative).
    max_iterations : int
        Sweeps before a loop counts as not converged.
    retry : int
        Halvings of a failed ``doStep`` (up to ``2**retry`` sub-steps).
    order : tuple of str or None
        Gauss-Seidel order by component name (None: from the dependencies).
    """

    step: float
    start_time: float = 0.0
    algorithm: str = "gauss-seidel"
    rates: Mapping[str, int] = field(default_factory=dict)
    record: tuple[str, ...] | None = None
    record_every: int = 1
    iterate: bool = False
    atol: float = 1e-12
    rtol: float = 1e-12
    max_iterations: int = 100
    retry: int = 0
    order: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("step", "start_time", "atol", "rtol"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v}; expected a finite number")
        if not self.step > 0:
            raise ValueError(f"step = {self.step} s; expected > 0")
        if self.algorithm not in ("jacobi", "gauss-seidel"):
            raise ValueError(f"algorithm {self.algorithm!r}; expected 'jacobi' or 'gauss-seidel'")
        if self.record_every < 1:
            raise ValueError(f"record_every = {self.record_every}; expected an integer >= 1")
        if not (0 <= self.retry <= 20):
            raise ValueError(f"retry = {self.retry}; expected 0..20 halvings")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations = {self.max_iterations}; expected >= 1")
        if self.atol < 0 or self.rtol < 0:
            raise ValueError(f"atol = {self.atol}, rtol = {self.rtol}; expected >= 0")
        for comp, r in self.rates.items():
            if int(r) != r or r < 1:
                raise ValueError(f"rate of {comp!r} = {r}; expected an integer >= 1")

    def n_steps(self, stop_time: float) -> int:
        """Transitions of a run to ``stop_time`` (s) on this grid (see :func:`grid_steps`)."""
        return grid_steps(self.start_time, stop_time, self.step)


def grid_steps(start_time: float, stop_time: float, step: float) -> int:
    """The number of steps ``n`` with ``t0 + n*h = stop_time``.

    Parameters
    ----------
    start_time, stop_time : float
        ``t0`` and the end time in s.
    step : float
        ``h`` in s (> 0).

    Raises
    ------
    ValueError
        If ``stop_time`` is not finite, not after ``start_time``, or not a whole number of
        steps after it (within :data:`GRID_TOLERANCE`).
    """
    if not math.isfinite(stop_time):
        raise ValueError(f"stop_time = {stop_time}; expected a finite number")
    if not stop_time > start_time:
        raise ValueError(f"stop_time = {stop_time} s; expected > start_time = {start_time} s")
    q = (stop_time - start_time) / step
    n = round(q)
    if n < 1 or abs(q - n) > GRID_TOLERANCE * max(1.0, q):
        raise ValueError(
            f"stop_time - start_time = {stop_time - start_time} s is not a whole "
            f"number of steps of {step} s ({q:.12g} steps)"
        )
    return int(n)


@dataclass(frozen=True)
class RunSetup:
    """What a runner (:class:`~.pyrunner.PythonRunner`, :class:`~.fastpath.FastRunner`) executes.

    Parameters
    ----------
    plan : Plan
        The stepping plan.
    instances : sequence of FmuInstance
        Initialised instances, in the plan's component order.
    options : SimulationOptions
        Start time, step, retries, iteration tolerances and recording interval.
    rec_slots : int array
        Recorded slots of the plan's value buffer.
    rows : float64 array
        C-contiguous, ``capacity x (1 + len(rec_slots))``: time and recorded values of each
        recorded point, written by the runner.
    """

    plan: Plan
    instances: Sequence
    options: SimulationOptions
    rec_slots: np.ndarray
    rows: np.ndarray
