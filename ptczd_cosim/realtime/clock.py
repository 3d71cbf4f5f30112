"""Pacing against the monotonic clock: absolute deadlines, a per-period log, real-time priority.

A :class:`Pacer` wakes at ``t_start + k * period`` on ``CLOCK_MONOTONIC`` by
``clock_nanosleep(..., TIMER_ABSTIME, ...)``: the deadlines stay on one grid whatever a period
costs, so a late period is never absorbed by stretching the next ones ("sleep for h" drifts by
every period's overrun). A period that could not start before its deadline starts at once and
is counted as missed; time is not stretched. :class:`PeriodLog` records per period the wake-up
latency (wake minus deadline), the compute time and whether the period's work finished after
the next deadline, and summarises them (:meth:`PeriodLog.summary`).

:func:`request_rt_priority` asks for ``SCHED_FIFO`` and ``mlockall`` and says plainly what the
OS refused (without ``CAP_SYS_NICE`` / ``CAP_IPC_LOCK`` or a ``RLIMIT_RTPRIO`` it is refused).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Pacer", "PeriodLog", "RtPriority", "request_rt_priority", "monotonic_ns", "gc_held",
           "raise_thread_priority", "spin_ns"]

_CLOCK_MONOTONIC = 1
_TIMER_ABSTIME = 1
_MCL_CURRENT, _MCL_FUTURE = 1, 2

#: the monotonic clock in ns (the clock of :class:`Pacer`)
monotonic_ns = time.monotonic_ns


def spin_ns(spin: float, period: float) -> int:
    """The spin before each deadline (:meth:`Pacer.wait`) of ``spin`` s in ns; ValueError
    unless ``0 <= spin <= period``."""
    return within_period_ns("spin", spin, period)


def within_period_ns(name: str, value: float, period: float) -> int:
    """``value`` s in ns; ValueError naming ``name`` unless ``0 <= value <= period``."""
    if not (isinstance(value, int | float) and not isinstance(value, bool)
            and 0 <= value <= period):
        raise ValueError(f"{name} = {value!r} s; expected 0 <= {name} <= the period "
                         f"{period:g} s")
    return int(round(value * 1e9))


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_LIBC: ctypes.CDLL | None = None


def _libc() -> ctypes.CDLL:
    global _LIBC
    if _LIBC is None:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        lib.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int,
                                        ctypes.POINTER(_Timespec), ctypes.c_void_p]
        lib.clock_nanosleep.restype = ctypes.c_int
        _LIBC = lib
    return _LIBC


class Pacer:
    """Absolute deadlines ``t_start + k * period`` on the monotonic clock.

    Parameters
    ----------
    period : float
        The period in s (> 0).
    start_ns : int, optional
        Deadline of period 0 in ns of :func:`monotonic_ns` (default: one period from now).
    """

    def __init__(self, period: float, start_ns: int | None = None) -> None:
        if not period > 0:
            raise ValueError(f"period = {period!r} s; expected > 0")
        self.period_ns = int(round(period * 1e9))
        if self.period_ns < 1:
            raise ValueError(f"period = {period!r} s; expected at least 1 ns")
        self.start_ns = monotonic_ns() + self.period_ns if start_ns is None else int(start_ns)
        self._ts = _Timespec()
        self._sleep = _libc().clock_nanosleep

    def deadline(self, k: int) -> int:
        """Deadline of period ``k`` in ns (an integer grid: no accumulated rounding)."""
        return self.start_ns + k * self.period_ns

    def wait(self, k: int, spin_ns: int = 0) -> int:
        """Sleep until the deadline of period ``k`` (at once if it has passed); the wake time
        in ns.

        With ``spin_ns > 0`` it sleeps until ``spin_ns`` before the deadline and spins on the
        clock for the rest, so that the wake-up latency of the sleep (the kernel's timer and
        scheduler, on a virtual machine also its host's) is paid before the deadline; the spin
        costs that part of each period's CPU. It still never returns before the deadline.
        """
        target = self.deadline(k)
        sleep_to = target - max(0, int(spin_ns))
        if monotonic_ns() < sleep_to:
            ts = self._ts
            ts.tv_sec, ts.tv_nsec = divmod(sleep_to, 1_000_000_000)
            while True:
                rc = self._sleep(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(ts), None)
                if rc != 4:  # EINTR: a signal handler ran; sleep on to the same time
                    break
                if monotonic_ns() >= sleep_to:
                    break
        now = monotonic_ns()
        while now < target:
            now = monotonic_ns()
        return now


class PeriodLog:
    """Per-period timing of a paced loop (preallocated; nothing is allocated per period).

    Parameters
    ----------
    n : int
        Periods to log.
    period : float
        The period in s.

    Attributes
    ----------
    latency_ns, compute_ns : int64 arrays
        Wake-up latency (wake minus deadline) and compute time (end of the period's work minus
        wake) of each period, ns.
    missed : bool array
        The period's work ended after the next period's deadline (or the period woke after it).
    count : int
        Periods logged so far.
    """

    def __init__(self, n: int, period: float) -> None:
        self.latency_ns = np.zeros(n, dtype=np.int64)
        self.compute_ns = np.zeros(n, dtype=np.int64)
        self.missed = np.zeros(n, dtype=bool)
        self.period_ns = int(round(period * 1e9))
        self.count = 0

    def add(self, deadline_ns: int, wake_ns: int, end_ns: int) -> bool:
        """Log one period; True if it missed its deadline."""
        k = self.count
        self.latency_ns[k] = wake_ns - deadline_ns
        self.compute_ns[k] = end_ns - wake_ns
        miss = end_ns > deadline_ns + self.period_ns
        self.missed[k] = miss
        self.count = k + 1
        return miss

    def summary(self) -> dict[str, float]:
        """Periods, misses (count and fraction), wake-up latency and compute time p50 / p99 /
        max in us (JSON-serialisable)."""
        n = self.count
        out: dict[str, float] = {"periods": n, "period_us": self.period_ns / 1e3,
                                 "misses": int(self.missed[:n].sum())}
        out["miss_fraction"] = out["misses"] / n if n else 0.0
        for name, a in (("latency", self.latency_ns[:n]), ("compute", self.compute_ns[:n])):
            q = np.percentile(a, [50, 99]) / 1e3 if n else (0.0, 0.0)
            out[f"{name}_p50_us"] = float(q[0])
            out[f"{name}_p99_us"] = float(q[1])
            out[f"{name}_max_us"] = float(a.max() / 1e3) if n else 0.0
        return out

    @staticmethod
    def describe(s: dict[str, float]) -> str:
        """One line of a :meth:`summary` for people."""
        return (f"{s['periods']} periods of {s['period_us']:g} us, {s['misses']} missed "
                f"({100 * s['miss_fraction']:.2f} %); wake-up latency p50 {s['latency_p50_us']:.0f}"
                f" / p99 {s['latency_p99_us']:.0f} / max {s['latency_max_us']:.0f} us; compute "
                f"p50 {s['compute_p50_us']:.0f} / p99 {s['compute_p99_us']:.0f} / max "
                f"{s['compute_max_us']:.0f} us")


@dataclass(frozen=True)
class RtPriority:
    """What :func:`request_rt_priority` obtained.

    Attributes
    ----------
    fifo : bool
        ``SCHED_FIFO`` was granted (at :attr:`priority`).
    locked : bool
        ``mlockall(MCL_CURRENT | MCL_FUTURE)`` succeeded.
    priority : int
        The requested priority.
    messages : tuple of str
        What was refused and why, plainly.
    """

    fifo: bool
    locked: bool
    priority: int
    messages: tuple[str, ...]

    def describe(self) -> str:
        got = []
        if self.fifo:
            got.append(f"SCHED_FIFO priority {self.priority}")
        if self.locked:
            got.append("memory locked")
        text = ", ".join(got) if got else "no real-time scheduling"
        return text + ("" if not self.messages else "; " + "; ".join(self.messages))


def raise_thread_priority(rt: RtPriority | None, above: int) -> None:
    """Put the calling thread ``above`` levels over the priority ``rt`` obtained (the loop's
    thread over the helper threads, e.g. DDS's receive threads, created at ``rt``'s level;
    negative: below them), within 1 .. 99."""
    if rt is not None and rt.fifo:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO,
                                  os.sched_param(max(1, min(99, rt.priority + int(above)))))


def request_rt_priority(priority: int = 80) -> RtPriority:
    """Ask for ``SCHED_FIFO`` at ``priority`` (1-99) for the calling thread (and the threads
    it creates afterwards) and lock the process's memory.

    Nothing raises when the OS refuses: the refusals are in :attr:`RtPriority.messages`.
    """
    if not 1 <= int(priority) <= 99:
        raise ValueError(f"rt priority = {priority!r}; expected 1 .. 99")
    messages = []
    fifo = locked = False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        fifo = True
    except (OSError, AttributeError) as exc:
        messages.append(f"SCHED_FIFO refused ({exc}; needs CAP_SYS_NICE or RLIMIT_RTPRIO >= "
                        f"{priority}): running at normal priority")
    lib = _libc()
    if lib.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
        locked = True
    else:
        err = ctypes.get_errno()
        messages.append(f"mlockall refused ({os.strerror(err)}; needs CAP_IPC_LOCK or "
                        "RLIMIT_MEMLOCK): pages may be swapped out")
    return RtPriority(fifo, locked, int(priority), tuple(messages))


@contextlib.contextmanager
def gc_held():
    """Hold Python's cyclic garbage collector off inside a paced loop (a collection is a pause
    of milliseconds at an arbitrary period); the objects alive at the start are frozen out of
    later collections, and the collector is on again afterwards. A loop that allocates no
    cycles per period grows nothing meanwhile."""
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
