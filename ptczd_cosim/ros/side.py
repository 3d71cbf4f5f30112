"""What both ends of a DDS loop share: the side's part of the system, its DDS node, the clock
of its samples, and its report.

A sample's ``header.stamp`` is the communication point it belongs to, ``t_k = t0 + k h`` of the
system's clock (simulation time, as ROS 2 stamps under ``use_sim_time``), so that each end
knows which period a sample is for whatever the transport did to it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..realtime.part import Part
from ..realtime.split import part_parameters
from ..ssp import open_system
from .config import DdsBinding, load_binding
from .dds import DdsNode
from .inbox import Inbox

__all__ = ["Side", "LoopOutcome"]


@dataclass
class LoopOutcome:
    """How a side's loop ended: ``status`` ``"completed"``, ``"stopped"`` (``reason``) or
    ``"interrupted"``; ``facts`` are the counters and times for the result's metadata."""

    status: str = "completed"
    reason: str | None = None
    facts: dict[str, object] = field(default_factory=dict)


class Side:
    """One side of a bound system (a context manager): its :class:`~ptczd_cosim.realtime.part.Part`,
    :class:`~.dds.DdsNode` and :class:`~.inbox.Inbox`.

    Parameters
    ----------
    system : path-like
        The ``.ssd``/``.ssp``.
    binding : path-like or DdsBinding
        The TOML binding (:func:`~.config.load_binding`).
    side : {"robot", "controller"}
    stop_time : float, optional
        End time in s (default: the system's).
    domain : int, optional
        DDS domain (default: the binding's).
    parameters : mapping, optional
        ``component.variable`` values (those of this side's components are applied).
    """

    def __init__(self, system: str | Path, binding: str | Path | DdsBinding, side: str, *,
                 stop_time: float | None = None, domain: int | None = None,
                 parameters: Mapping[str, float] | None = None) -> None:
        self.system = Path(system)
        self._binding = binding
        self.side = side
        self.stop_time = stop_time
        self.domain = domain
        self.parameters = dict(parameters or {})
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> Side:
        stack = contextlib.ExitStack()
        try:
            if isinstance(self._binding, DdsBinding):
                self.binding = self._binding
            else:
                with open_system(self.system) as (structure, _):
                    self.binding = load_binding(self._binding, structure)
            b = self.binding
            self.part = stack.enter_context(Part(
                self.system, b.side(self.side), b.inputs(self.side), b.outputs(self.side),
                stop_time=self.stop_time, fast="auto"))
            self.node = stack.enter_context(DdsNode(b, self.side, self.domain))
            self.inbox = Inbox(self.node, b.frame_id, self.part)
            self.codecs = self.inbox.pub_codecs
            self.out_index = self.inbox.out_index
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stack is not None:
            stack, self._stack = self._stack, None
            stack.close()

    # ------------------------------------------------------------------ the clock
    def initialize(self) -> None:
        self.part.initialize(part_parameters(self.parameters, self.part.components),
                             self.stop_time)
        opts = self.part.master.options
        self.h = opts.step
        self.h_ns = int(round(self.h * 1e9))
        self.t0 = opts.start_time
        self.n_steps = opts.n_steps(self.part.master.stop_time)
        self.inbox.attach(self.h, self.t0,
                          np.array([self.stamp(k) for k in range(self.n_steps + 1)], np.int64))

    def stamp(self, k: int) -> int:
        """The stamp of point ``k`` in ns: ``t_k = t0 + k h`` (the master's grid)."""
        return int(round((self.t0 + k * self.h) * 1e9))

    def point_of(self, stamp: int) -> int:
        """The point a stamp belongs to."""
        return int(round((stamp / 1e9 - self.t0) / self.h))

    def publish(self, k: int) -> None:
        """Publish the side's outputs at its current point as the samples of point ``k``
        (every sample composed first, then written back to back: the set leaves together)."""
        self.inbox.publish(k)

    def wait_for_peer(self, until_ns: int, clock) -> bool:
        """Wait until every topic of the side is matched by the other side (or ``until_ns``
        of ``clock``); whether it was."""
        while clock() < until_ns:
            if self.node.readers_matched() > 0 and self.node.writers_matched() > 0:
                return True
            self.node.wait(min(50_000_000, until_ns - clock()))
        return False
