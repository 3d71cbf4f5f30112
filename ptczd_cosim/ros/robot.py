"""The robot end of a DDS loop: the plant side of a scenario paced in real time.

:func:`run_robot` runs the robot components of a bound system (plant, sensor, encoders) as
one process would drive hardware: in each period ``k`` of a :class:`~ptczd_cosim.realtime.Pacer`
(absolute deadlines) it publishes its outputs at ``t_k`` (stamped ``t_k``), takes the newest
command, sets it and steps to ``t_{k+1}``. The command for period ``k`` is the one stamped
``t_k``, which the controller computed from the samples of ``t_{k-1}``: the loop has the one
period of transport delay of :func:`ptczd_cosim.realtime.split.run_split`, and when every
command arrives in its period the two give the same numbers. A period without its command
holds the last one and is counted (``commands_late``); after ``watchdog_periods`` such
periods in a row the robot holds and ends with an error, and it ends cleanly, with its data,
when the controller leaves (its writers disappear) or on SIGINT/SIGTERM.

It starts its clock once the controller is matched and its first command (stamped ``t0``) is in.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..realtime.clock import (
    Pacer,
    PeriodLog,
    gc_held,
    monotonic_ns,
    raise_thread_priority,
    request_rt_priority,
    spin_ns,
    within_period_ns,
)
from ..realtime.paced import interrupt_flag, with_timing
from ..results import SimulationResult
from .config import DdsBinding
from .inbox import STOPPED
from .side import LoopOutcome, Side

__all__ = ["run_robot"]


def run_robot(system: str | Path, binding: str | Path | DdsBinding, *,
              stop_time: float | None = None, domain: int | None = None,
              parameters: Mapping[str, float] | None = None, rt_priority: int | None = None,
              lead: float = 0.05, realtime: bool = True,
              spin: float = 0.0, command_wait: float | None = None) -> SimulationResult:
    """Run the robot side of ``system`` paced in real time over DDS.

    Parameters
    ----------
    system, binding, stop_time, domain, parameters
        As for :class:`~.side.Side`.
    rt_priority : int, optional
        Ask for ``SCHED_FIFO`` at this priority and locked memory.
    lead : float
        Seconds from the first command to the first deadline.
    realtime : bool
        Pace the periods (True); False: lockstep, each period waits for its command (up to the
        watchdog), as fast as the two ends go. Lockstep gives the numbers of
        :func:`~ptczd_cosim.realtime.split.run_split` bit for bit.
    spin : float
        Seconds before each deadline spent spinning on the clock instead of sleeping
        (:meth:`~ptczd_cosim.realtime.Pacer.wait`; 0: sleep to the deadline); at most the
        system's step.
    command_wait : float, optional
        Seconds after each deadline the period waits for its command when it is not in yet
        (default: half the step; 0: never wait), at most the step. A command that comes
        within it is used in its period; one that does not is late (the last one is held).

    Returns
    -------
    SimulationResult
        The robot components' result with ``metadata["realtime"]`` (timing, DDS counters,
        ``commands_late``) and the per-period timing columns; ``stopped`` with the reason when
        the loop did not reach the stop time.
    """
    rt = None if rt_priority is None else request_rt_priority(rt_priority)
    out = LoopOutcome()
    with Side(system, binding, "robot", stop_time=stop_time, domain=domain,
              parameters=parameters) as side, interrupt_flag() as stop, gc_held():
        side.initialize()
        spin_at = spin_ns(spin, side.h)
        wait_ns = within_period_ns("command_wait", side.h / 2 if command_wait is None
                                   else command_wait, side.h)
        raise_thread_priority(rt, 10)  # over the DDS threads (created at rt's level)
        part, inbox, b = side.part, side.inbox, side.binding
        n, h_ns = side.n_steps, side.h_ns
        log = PeriodLog(n, side.h)
        late = np.zeros(n, dtype=bool)
        # start: the controller matched and its command for t0 in
        t_end = monotonic_ns() + int(b.startup_timeout * 1e9)
        first = side.stamp(0)
        while monotonic_ns() < t_end and not stop:
            side.node.wait(50_000_000)
            inbox.poll()
            if inbox.complete() == first:
                break
        if inbox.complete() != first:
            out.status = "interrupted" if stop else "stopped"
            out.reason = (f"interrupted ({stop.name}) before the start" if stop else
                          f"no command stamped t0 from the controller within "
                          f"{b.startup_timeout:g} s (is `ptczd-cosim controller` running on "
                          f"domain {side.node.domain}?)")
            n_done = 0
        else:
            inbox.use(first)
            pacer = Pacer(side.h, monotonic_ns() + int(lead * 1e9))
            silent = 0
            n_done = 0
            for k in range(n):
                deadline = pacer.deadline(k) if realtime else monotonic_ns()
                # C: (paced: sleep to the deadline,) publish the outputs stamped t_k, take
                wake = inbox.robot_begin(k, deadline, spin_at, realtime)
                if stop:
                    out.status, out.reason = "interrupted", f"interrupted ({stop.name})"
                    break
                want = side.stamp(k)
                if not realtime and k:  # lockstep: wait for this period's command
                    give_up = monotonic_ns() + b.watchdog_periods * h_ns
                    while (inbox.newest_complete_not_after(want) != want and not stop
                           and monotonic_ns() < give_up):
                        if not side.node.wait(min(h_ns, give_up - monotonic_ns())) and \
                                side.node.peer_left():
                            break
                        inbox.poll()
                    if stop:  # the signal came while waiting: not a missing command
                        out.status, out.reason = "interrupted", f"interrupted ({stop.name})"
                        break
                # C: the newest command not for a later period, the inputs, one step
                rc, fresh, end = inbox.robot_finish(k, deadline + wait_ns if realtime else 0)
                part.master.ran(k + 1 if rc != STOPPED else k, rc == STOPPED)
                if not fresh:
                    late[k] = True
                    silent += 1 if realtime else b.watchdog_periods
                else:
                    silent = 0
                log.add(deadline, wake, end)
                n_done = k + 1
                if rc == STOPPED:
                    out.status, out.reason = "stopped", str(part.failure.reason())
                    break
                if silent and side.node.peer_left():
                    out.status = "stopped"
                    out.reason = (f"the controller left at t = {side.t0 + k * side.h:g} s "
                                  "(its readers and writers disappeared); holding the last "
                                  "command")
                    break
                if silent >= b.watchdog_periods:
                    out.status = "stopped"
                    out.reason = (f"watchdog: no command for {silent} periods "
                                  f"({silent * h_ns / 1e6:g} ms) at t = "
                                  f"{side.t0 + k * side.h:g} s; holding the last command")
                    break
        side.node.close()  # at once: the controller sees the writers leave
        out.facts = {"rt": "not requested" if rt is None else rt.describe(),
                     "side": "robot", "domain": side.node.domain,
                     "paced": bool(realtime), "spin_s": spin_at / 1e9,
                     "command_wait_s": wait_ns / 1e9,
                     "commands_late": int(late[:n_done].sum()),
                     "loop_misses": int((late[:n_done] | log.missed[:n_done]).sum()),
                     "topics": inbox.report(), "rejected": inbox.errors}
        result = part.result()
    return finish(result, log, out, {"rt.command_late": late})


def finish(result: SimulationResult, log: PeriodLog, out: LoopOutcome,
           columns: dict[str, np.ndarray] | None = None) -> SimulationResult:
    """The side's result with its timing and counters (and per-period ``columns``), stopped
    with the reason unless the loop completed."""
    result = with_timing(result, log, out.facts, columns=columns)
    if out.status != "completed":
        result = dataclasses.replace(result, status="stopped", reason=out.reason,
                                     stop_time=float(result.time[-1]))
    return result
