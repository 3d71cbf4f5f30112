"""How an FMI call and a run end: the named FMI 2.0 statuses and the record of a stop."""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["FmiStatus", "status_name", "StepFailure", "make_failure"]


class FmiStatus(enum.IntEnum):
    """``fmi2Status`` (FMI 2.0 standard, section 2.1.3), as the C functions return it."""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5

    @property
    def fmi_name(self) -> str:
        """The standard's spelling, e.g. ``"fmi2Discard"``."""
        return "fmi2OK" if self is FmiStatus.OK else "fmi2" + self.name.capitalize()


def status_name(status: int) -> str:
    """``"fmi2OK"`` ... ``"fmi2Pending"`` for a status code, ``"status <n>"`` for another."""
    try:
        return FmiStatus(status).fmi_name
    except ValueError:
        return f"status {status}"


@dataclass(frozen=True)
class StepFailure:
    """Where and why a run stopped.

    Attributes
    ----------
    component : str
        Instance name, or ``"master"`` for an algebraic loop that did not converge.
    function : str
        The FMI function (or master operation) that failed.
    status : str
        Its status (:func:`status_name`), or a word for a failure without one.
    time : float
        Communication point ``t_j`` in s from which the failed transition started.
    point : int
        Its index ``j``.
    message : str
        The FMU's last log message, or the master's explanation.
    """

    component: str
    function: str
    status: str
    time: float
    point: int
    message: str

    def reason(self) -> str:
        return (
            f"{self.component}: {self.function} returned {self.status} at t = {self.time:.17g} s "
            f"(communication point {self.point}): {self.message}"
        )


def make_failure(
    loops: Sequence[Sequence[str]],
    instances: Sequence,
    comp: int,
    function: str,
    status: int,
    t: float,
    point: int,
) -> StepFailure:
    """The record of a stop reported by a runner (component index ``comp``, -1 for the master's
    fixed-point iteration over the algebraic ``loops``)."""
    if comp < 0:
        return StepFailure(
            "master",
            function,
            "no convergence",
            t,
            point,
            f"an algebraic loop did not converge (loops: {list(loops)})",
        )
    inst = instances[comp]
    return StepFailure(inst.name, function, status_name(status), t, point, inst.last_message())
