"""The controller end of a DDS loop: the controller side of a bound system, driven by the
robot's samples.

:func:`run_controller` runs the components that are not the robot's (reference, controller FMU)
on the master's compiled runner, one communication step per complete set of samples: when every
subscribed topic has its sample stamped ``t_k`` (the measured tip, the actuator feedback) it sets
them as inputs, steps ``t_k -> t_{k+1}`` and publishes the command stamped ``t_{k+1}`` at once.
Its time is the robot's: the stamps say which point a sample is for, and if the samples of some
periods never came, the controller steps through those periods on the inputs it holds so that
both ends stay on one clock. It publishes its command at ``t0`` before the robot starts.

Per set it records, from the arrival of the first subscribed topic's sample (the tip; the time
the controller took it, idle in its wait set until then): the wait for the rest of the set
(``latency_*`` of the summary), the compute time from the complete set to the command's
publication (``compute_*``), their sum (``response_*``: the tip taken to the command
published) and whether that exceeded one period (``misses``: the command would miss the
robot's next period). ``written_to_published_*`` is measured from the tip's source timestamp
(the robot's write, on the CLOCK_REALTIME both processes share) to the command's publication:
it holds the transport and the controller's own wake-up too, so it bounds the time from the
tip's arrival to the command's publication from above whatever the threads' order (the
controller's thread runs below its DDS receive threads, so it may take the tip after the rest
of the set was delivered).

Faults: ``watchdog_periods`` periods without a sample and the controller holds its last command
(it publishes none) and ends with an error naming the time of the last sample; when the robot
leaves (its writers disappear: Ctrl-C, the end of its run) it ends cleanly with its data; so it
does on SIGINT/SIGTERM.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..realtime.clock import (
    PeriodLog,
    gc_held,
    monotonic_ns,
    raise_thread_priority,
    request_rt_priority,
    within_period_ns,
)
from ..realtime.paced import interrupt_flag
from ..results import SimulationResult
from .config import DdsBinding
from .inbox import SILENT, STOPPED, WAITED
from .robot import finish
from .side import LoopOutcome, Side

__all__ = ["run_controller"]


def run_controller(system: str | Path, binding: str | Path | DdsBinding, *,
                   stop_time: float | None = None, domain: int | None = None,
                   parameters: Mapping[str, float] | None = None,
                   rt_priority: int | None = None,
                   set_spin: float | None = None) -> SimulationResult:
    """Run the controller side of ``system`` over DDS until the stop time, a fault or a
    signal.

    Parameters
    ----------
    system, binding, stop_time, domain, parameters
        As for :class:`~.side.Side`.
    rt_priority : int, optional
        Ask for ``SCHED_FIFO`` at this priority and locked memory.
    set_spin : float, optional
        Seconds after a sample's arrival (the rest of a set coming in), and from that long
        before to that long after the next set is due (a period after the last one's tip),
        during which the loop takes again at once instead of sleeping in its wait set
        (default: 0.3 of the step; 0: always sleep), at most the step. With a spin the loop's
        thread runs 5 levels below its DDS receive threads, so that they preempt it to
        deliver; without, 5 above.

    Returns
    -------
    SimulationResult
        The controller components' result with ``metadata["realtime"]``: the latency summary
        (``latency_*``: tip taken to set complete; ``compute_*``; ``response_*``;
        ``written_to_published_*``), the DDS counters,
        ``periods_without_samples`` and the watchdog's facts; ``stopped`` with the reason when
        the loop did not reach the stop time.
    """
    rt = None if rt_priority is None else request_rt_priority(rt_priority)
    out = LoopOutcome()
    with Side(system, binding, "controller", stop_time=stop_time, domain=domain,
              parameters=parameters) as side, interrupt_flag() as stop, gc_held():
        side.initialize()
        set_spin_ns = within_period_ns("set_spin", 0.3 * side.h if set_spin is None
                                       else set_spin, side.h)
        # the DDS threads were created at rt's level: a spinning loop waits below them (they
        # bring the samples it spins for) and steps and publishes above them (they would
        # preempt it there); a loop that does not spin stays above them
        raise_thread_priority(rt, -5 if set_spin_ns else 5)
        part, inbox, b = side.part, side.inbox, side.binding
        if set_spin_ns and rt is not None and rt.fifo:
            inbox.set_priorities(min(99, rt.priority + 5), max(1, rt.priority - 5))
        n, h_ns = side.n_steps, side.h_ns
        log = PeriodLog(n, side.h)
        transport = np.zeros(n, dtype=np.int64)
        response = np.zeros(n, dtype=np.int64)
        from_written = np.zeros(n, dtype=np.int64)
        watchdog_ns = b.watchdog_periods * h_ns
        gap = 0  # periods stepped without their samples
        detected_after_ns = None
        t_start = monotonic_ns()
        if not side.wait_for_peer(t_start + int(b.startup_timeout * 1e9), monotonic_ns):
            out.status = "interrupted" if stop else "stopped"
            out.reason = (f"interrupted ({stop.name}) before the start" if stop else
                          f"no robot matched within {b.startup_timeout:g} s (is `ptczd-cosim "
                          f"robot` running on domain {side.node.domain}?)")
        else:
            side.publish(0)  # the command at t0
            inbox.last_arrival_ns = monotonic_ns() + int(b.startup_timeout * 1e9) - watchdog_ns
            while not part.done:
                if stop:
                    out.status, out.reason = "interrupted", f"interrupted ({stop.name})"
                    break
                # C: wait for a complete set, step through missing periods, step, publish
                rc, j, o = inbox.controller_cycle(part.point, watchdog_ns, h_ns, set_spin_ns)
                gap += int(o[4])
                if j != part.point or rc == STOPPED:
                    part.master.ran(j, rc == STOPPED)
                if rc in (WAITED, SILENT):
                    if side.node.peer_left():  # gone, not silent
                        out.status = "stopped"
                        out.reason = (f"the robot left at t = "
                                      f"{side.t0 + part.point * side.h:g} s (its writers "
                                      "and readers disappeared)")
                        break
                    if rc == SILENT:
                        detected_after_ns = int(o[5])
                        out.status = "stopped"
                        out.reason = (f"watchdog: no sample from the robot for "
                                      f"{o[5] / 1e6:.1f} ms (> {b.watchdog_periods} "
                                      f"periods) after t = "
                                      f"{side.t0 + part.point * side.h:g} s; holding the "
                                      "last command")
                        break
                    continue
                if o[0] and log.count < n:  # a set was used
                    transport[log.count] = o[3]
                    response[log.count] = o[2] - o[0]
                    from_written[log.count] = o[6]
                    # "deadline" the tip's arrival, "wake" the set complete, "end" published:
                    # missed when the command left more than a period after the tip came
                    log.add(int(o[0]), int(o[1]), int(o[2]))
                if rc == STOPPED:
                    out.status, out.reason = "stopped", str(part.failure.reason())
                    break
        side.node.close()  # at once: the robot sees the writers leave
        m = log.count
        resp = response[:m] / 1e3
        out.facts = {**_percentiles("response", resp),
                     **_percentiles("written_to_published", from_written[:m] / 1e3),
                     "rt": "not requested" if rt is None else rt.describe(),
                     "set_spin_s": set_spin_ns / 1e9,
                     "side": "controller", "domain": side.node.domain,
                     "periods_without_samples": gap,
                     "late_commands": int(log.missed[:m].sum()),
                     "transport_p50_us": float(np.percentile(transport[:m], 50) / 1e3)
                     if m else 0.0,
                     "transport_p99_us": float(np.percentile(transport[:m], 99) / 1e3)
                     if m else 0.0,
                     "watchdog_periods": b.watchdog_periods,
                     "watchdog_detected_after_ms": None if detected_after_ns is None
                     else detected_after_ns / 1e6,
                     "topics": inbox.report(), "rejected": inbox.errors}
        result = part.result()
    return finish(result, log, out)


def _percentiles(name: str, us: np.ndarray) -> dict[str, float]:
    """``{name}_p50_us``, ``_p99_us`` and ``_max_us`` of ``us`` (0 when empty)."""
    return {f"{name}_{key}_us": float(f(us)) if len(us) else 0.0
            for key, f in (("p50", lambda x: np.percentile(x, 50)),
                           ("p99", lambda x: np.percentile(x, 99)), ("max", np.max))}
