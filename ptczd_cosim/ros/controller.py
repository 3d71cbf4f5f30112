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
publication (``compute_*``), their sum (``response_*``: the tip's arrival to the command's
publication) and whether that exceeded one period (``misses``: the command would miss the
robot's next period).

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
)
from ..realtime.paced import interrupt_flag
from ..results import SimulationResult
from .config import DdsBinding
from .robot import finish
from .side import LoopOutcome, Side

__all__ = ["run_controller"]


def run_controller(system: str | Path, binding: str | Path | DdsBinding, *,
                   stop_time: float | None = None, domain: int | None = None,
                   parameters: Mapping[str, float] | None = None,
                   rt_priority: int | None = None) -> SimulationResult:
    """Run the controller side of ``system`` over DDS until the stop time, a fault or a
    signal.

    Parameters
    ----------
    system, binding, stop_time, domain, parameters
        As for :class:`~.side.Side`.
    rt_priority : int, optional
        Ask for ``SCHED_FIFO`` at this priority and locked memory.

    Returns
    -------
    SimulationResult
        The controller components' result with ``metadata["realtime"]``: the latency summary
        (``latency_*``: tip arrival to command publication; ``compute_*``), the DDS counters,
        ``periods_without_samples`` and the watchdog's facts; ``stopped`` with the reason when
        the loop did not reach the stop time.
    """
    rt = None if rt_priority is None else request_rt_priority(rt_priority)
    out = LoopOutcome()
    with Side(system, binding, "controller", stop_time=stop_time, domain=domain,
              parameters=parameters) as side, interrupt_flag() as stop, gc_held():
        side.initialize()
        raise_thread_priority(rt, 5)  # over the DDS threads (created at rt's level)
        part, inbox, b = side.part, side.inbox, side.binding
        n, h_ns = side.n_steps, side.h_ns
        u = np.zeros(len(part.input_names))
        log = PeriodLog(n, side.h)
        transport = np.zeros(n, dtype=np.int64)
        response = np.zeros(n, dtype=np.int64)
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
                inbox.poll()
                stamp = inbox.complete()
                if stamp is None:
                    silent_ns = monotonic_ns() - inbox.last_arrival_ns
                    if silent_ns > watchdog_ns or not side.node.wait(
                            min(h_ns, watchdog_ns - silent_ns + 1)):
                        if side.node.peer_left():  # gone, not silent
                            out.status = "stopped"
                            out.reason = (f"the robot left at t = "
                                          f"{side.t0 + part.point * side.h:g} s (its writers "
                                          "and readers disappeared)")
                            break
                        if silent_ns > watchdog_ns:
                            detected_after_ns = silent_ns
                            out.status = "stopped"
                            out.reason = (f"watchdog: no sample from the robot for "
                                          f"{silent_ns / 1e6:.1f} ms (> {b.watchdog_periods} "
                                          f"periods) after t = "
                                          f"{side.t0 + part.point * side.h:g} s; holding the "
                                          "last command")
                            break
                    continue
                k = side.point_of(stamp)
                arrival, transport_ns = inbox.arrival(stamp)
                if k < part.point:  # an old set completed late: not used
                    inbox.discard(stamp)
                    continue
                while part.point < k and not part.done:  # samples of some periods missing
                    gap += 1
                    if not part.step():
                        break
                if part.done:
                    break
                begin = monotonic_ns()
                inbox.use(u, stamp)
                part.set_inputs(u)
                ok = part.step()
                if ok:
                    side.publish(part.point)
                end = monotonic_ns()
                if log.count < n:
                    transport[log.count] = transport_ns
                    response[log.count] = end - arrival
                    # "deadline" the tip's arrival, "wake" the set complete, "end" published:
                    # missed when the command left more than a period after the tip came
                    log.add(arrival, begin, end)
                if not ok:
                    out.status, out.reason = "stopped", str(part.failure.reason())
                    break
        side.node.close()  # at once: the robot sees the writers leave
        m = log.count
        resp = response[:m] / 1e3
        out.facts = {"response_p50_us": float(np.percentile(resp, 50)) if m else 0.0,
                     "response_p99_us": float(np.percentile(resp, 99)) if m else 0.0,
                     "response_max_us": float(resp.max()) if m else 0.0,
                     "rt": "not requested" if rt is None else rt.describe(),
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
