"""Paced runs: a :class:`~ptczd_cosim.master.Master` stepped against the monotonic clock.

:func:`run_paced` initialises a run and then steps the master's compiled runner one
communication step per period of :class:`~.clock.Pacer` (absolute deadlines): step ``k``
(``t_k -> t_{k+1}``) starts at the deadline ``t_start + k h``. The runner is called from
Python once per period (``benchmarks/realtime_loop.py`` measures that overhead against the
runner's own loop); a period that overruns is counted as missed and the next starts at once,
so simulated time keeps to the wall clock on average and a run that falls behind says so in
its summary instead of stretching time. The result carries the summary in
``metadata["realtime"]`` and, when every point is recorded, the per-period columns
``rt.latency`` and ``rt.compute`` (s) and ``rt.missed`` (0/1) at the point each period ends.
"""

from __future__ import annotations

import dataclasses
import signal
from collections.abc import Mapping

import numpy as np

from ..master.simulation import Master
from ..results import SimulationResult
from .clock import (
    Pacer,
    PeriodLog,
    RtPriority,
    gc_held,
    monotonic_ns,
    request_rt_priority,
    spin_ns,
)

__all__ = ["run_paced", "with_timing", "interrupt_flag", "TIMING_COLUMNS"]

#: the per-period columns :func:`with_timing` adds
TIMING_COLUMNS = ("rt.latency", "rt.compute", "rt.missed")


class interrupt_flag:  # noqa: N801 - a context manager used as a flag
    """A context manager that turns SIGINT and SIGTERM into a flag (``bool(flag)``) for a
    loop that must end its period, write its data and leave cleanly; restores the handlers."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, object] = {}

    def __bool__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum, frame) -> None:  # noqa: ARG002
        self.signal = signum

    def __enter__(self) -> interrupt_flag:
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handle)
            except ValueError:  # not the main thread: no handler, no flag
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else ""


def with_timing(result: SimulationResult, log: PeriodLog, extra: Mapping[str, object],
                first_row: int = 1, columns: Mapping[str, np.ndarray] | None = None
                ) -> SimulationResult:
    """``result`` with the summary of ``log`` (and ``extra``) in ``metadata["realtime"]`` and,
    when it has one row per period after ``first_row``, the per-period columns (those of
    :data:`TIMING_COLUMNS` and ``columns``: name -> one value per period)."""
    summary = {**log.summary(), **extra}
    metadata = {**result.metadata, "realtime": summary}
    data = result.data
    n = log.count
    if len(data) - first_row >= n and result.metadata.get("record_every", 1) == 1:
        columns = dict(columns or {})
        new = np.zeros(len(data), dtype=data.dtype.descr + [
            (c, np.float64) for c in (*TIMING_COLUMNS, *columns)])
        for name in data.dtype.names:
            new[name] = data[name]
        rows = slice(first_row, first_row + n)
        new["rt.latency"][rows] = log.latency_ns[:n] / 1e9
        new["rt.compute"][rows] = log.compute_ns[:n] / 1e9
        new["rt.missed"][rows] = log.missed[:n]
        for c, values in columns.items():
            new[c][rows] = values[:n]
        data = new
    units = {**result.units, "rt.latency": "s", "rt.compute": "s", "rt.missed": "",
             **{c: "" for c in (columns or {})}}
    return dataclasses.replace(result, data=data, metadata=metadata, units=units)


def run_paced(master: Master, parameters: Mapping[str, float] | None = None,
              stop_time: float | None = None, *, rt_priority: int | None = None,
              lead: float = 0.01, spin: float = 0.0) -> SimulationResult:
    """One run of ``master`` paced in real time (one communication step per period).

    Parameters
    ----------
    master : Master
        A loaded master (its compiled runner is stepped from Python).
    parameters, stop_time
        As for :meth:`Master.run`.
    rt_priority : int, optional
        Ask for ``SCHED_FIFO`` at this priority and locked memory (:func:`request_rt_priority`);
        what the OS refused is in ``metadata["realtime"]["rt"]``.
    lead : float
        Seconds between the end of initialisation and the first deadline.
    spin : float
        Seconds before each deadline spent spinning on the clock instead of sleeping
        (:meth:`~.clock.Pacer.wait`; 0: sleep to the deadline); at most the period.

    Returns
    -------
    SimulationResult
        As :meth:`Master.run`; stopped (reason ``interrupted``) after SIGINT/SIGTERM, with every
        completed point.
    """
    spin_at = spin_ns(spin, master.options.step)
    rt: RtPriority | None = None if rt_priority is None else request_rt_priority(rt_priority)
    if master.initialize(parameters, stop_time) is not None:
        return master.result()
    h = master.options.step
    n = master.options.n_steps(master.stop_time)
    log = PeriodLog(n, h)
    with interrupt_flag() as stop, gc_held():
        pacer = Pacer(h, monotonic_ns() + int(lead * 1e9))
        for k in range(n):
            deadline = pacer.deadline(k)
            wake = pacer.wait(k, spin_at)
            if stop:
                break
            ok = master.step()
            log.add(deadline, wake, monotonic_ns())
            if not ok:
                break
    result = master.result()
    extra = {"rt": "not requested" if rt is None else rt.describe(), "engine": master.engine,
             "spin_s": spin_at / 1e9}
    if stop and not master.done:
        result = dataclasses.replace(
            result, status="stopped", stop_time=master.time,
            reason=f"interrupted ({stop.name}) at t = {master.time:g} s")
    return with_timing(result, log, extra)
