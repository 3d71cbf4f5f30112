"""Paced runs (:mod:`ptczd_cosim.realtime`): absolute deadlines on the monotonic clock, the
per-period log, a paced run against the same run unpaced, and the two-part co-simulation
against the whole system's."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from ptczd_cosim.realtime import Pacer, PeriodLog, request_rt_priority, run_paced, run_split
from ptczd_cosim.realtime.clock import monotonic_ns

ROBOT = ("plant", "sensor", "enc_a", "enc_b")


def _runnable_ns() -> int:
    """This thread's time on a CPU plus its time ready on the run queue, in ns, from the
    kernel's scheduler statistics (``/proc/self/task/<tid>/schedstat``)."""
    with open(f"/proc/self/task/{threading.get_native_id()}/schedstat") as f:
        on_cpu, run_delay, _ = f.read().split()
    return int(on_cpu) + int(run_delay)


def test_deadlines_stay_on_their_grid_after_an_overrun():
    """A period that overruns by several periods does not shift the later deadlines: the
    periods it missed start at once and the next wakes on the original grid (``sleep for h``
    would be late by the overrun for ever after)."""
    period = 0.005
    pacer = Pacer(period, monotonic_ns() + 1_000_000)
    wakes = []
    for k in range(12):
        wakes.append(pacer.wait(k))
        if k == 3:
            time.sleep(4.5 * period)  # periods 4 .. 7 are missed
    wakes = np.array(wakes)
    deadlines = np.array([pacer.deadline(k) for k in range(12)])
    assert np.all(deadlines == pacer.start_ns + np.arange(12) * pacer.period_ns)
    # clock_nanosleep(TIMER_ABSTIME) never returns before its deadline
    assert np.all(wakes >= deadlines)
    # after the overrun (at least 4.5 periods after period 3's wake) 4 .. 7 start at once
    assert np.all(wakes[4:8] >= wakes[3] + 4.5 * pacer.period_ns)
    assert np.all(wakes[4:8] > deadlines[4:8])
    # periods 9 .. 11 are back on the grid: each wakes after its own deadline and before the
    # next one (OVERSLEEP: one period, 5 ms, the scheduling delay a sleep may take on this
    # loaded 2-core machine; "sleep for h" would be 3.5 periods off the grid here)
    oversleep = pacer.period_ns
    assert np.all(wakes[9:] - deadlines[9:] < oversleep)


def test_a_spinning_wait_ends_at_its_deadline_never_before():
    """``Pacer.wait(k, spin_ns)``: sleeps to ``spin_ns`` before the deadline, spins the rest,
    and returns at the deadline, never before it; the spin shows in the kernel's scheduler
    statistics of this thread as time running or ready to run (a sleep shows neither), and a
    past deadline returns at once."""
    period = 0.002
    spin = 1_500_000  # 1.5 ms of each 2 ms period: enough CPU to see above the clock's reads
    pacer = Pacer(period, monotonic_ns() + 1_000_000)
    busy0 = _runnable_ns()
    wakes = np.array([pacer.wait(k, spin) for k in range(20)])
    busy = _runnable_ns() - busy0
    deadlines = np.array([pacer.deadline(k) for k in range(20)])
    assert np.all(wakes >= deadlines)
    # SPIN_CPU: the thread ran or was ready to run for at least half of the 20 spins (30 ms);
    # the sleeping waits of the test above take a few microseconds each. Running and ready
    # are counted together because a spinning thread that another process preempts (the DDS
    # tests' SCHED_FIFO ends in the other test worker) waits on the run queue, still spinning
    assert busy > 0.5 * 20 * spin
    late = pacer.deadline(10)  # long past
    before = monotonic_ns()
    assert pacer.wait(10, spin) >= before >= late


def test_spin_must_fit_the_period():
    from ptczd_cosim.realtime.clock import spin_ns

    assert spin_ns(0.0003, 0.001) == 300_000
    assert spin_ns(0, 0.001) == 0
    for bad in (-1e-4, 0.002, float("nan"), True):
        with pytest.raises(ValueError, match="spin = .*expected 0 <= spin <= the period"):
            spin_ns(bad, 0.001)
    from ptczd_cosim.realtime.clock import within_period_ns

    assert within_period_ns("command_wait", 0.0005, 0.001) == 500_000
    with pytest.raises(ValueError, match=r"command_wait = 0\.003 s; expected 0 <= "
                       r"command_wait <= the period 0\.001 s"):
        within_period_ns("command_wait", 0.003, 0.001)


def test_pacer_refuses_a_bad_period():
    with pytest.raises(ValueError, match="period = 0"):
        Pacer(0)
    with pytest.raises(ValueError, match="rt priority = 0"):
        request_rt_priority(0)


def test_period_log_summary():
    """The summary of hand-made periods: latency and compute in us, a miss when the period's
    work ends after the next deadline."""
    log = PeriodLog(4, 1e-3)
    # (deadline, wake, end) in ns: on time, late wake, overrun, late and overrun
    for d, w, e in [(0, 10_000, 300_000), (1_000_000, 1_200_000, 1_900_000),
                    (2_000_000, 2_005_000, 3_100_000), (3_000_000, 4_500_000, 4_600_000)]:
        log.add(d, w, e)
    s = log.summary()
    assert s["periods"] == 4 and s["misses"] == 2 and s["miss_fraction"] == 0.5
    np.testing.assert_array_equal(log.missed, [False, False, True, True])
    np.testing.assert_allclose(s["latency_max_us"], 1500.0)
    np.testing.assert_allclose(s["compute_p50_us"], np.median([290, 700, 1095, 100]))
    assert "2 missed (50.00 %)" in PeriodLog.describe(s)


def test_rt_priority_says_what_it_got():
    """Granted or refused, each of SCHED_FIFO and mlockall is reported, never raised."""
    import os

    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    try:
        rt = request_rt_priority(1)
        assert rt.fifo == (os.sched_getscheduler(0) == os.SCHED_FIFO)
        assert rt.fifo or any("SCHED_FIFO refused" in m for m in rt.messages)
        assert rt.locked or any("mlockall refused" in m for m in rt.messages)
        assert ("SCHED_FIFO priority 1" in rt.describe()) == rt.fifo
    finally:
        os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
        import ctypes

        ctypes.CDLL(None).munlockall()


def test_paced_run_is_the_unpaced_run_on_the_wall_clock(lissajous_models):
    """``run_paced`` gives the numbers of ``Master.run`` bit for bit, takes at least the
    simulated time on the wall clock, and logs every period."""
    from ptczd_cosim.master import Master

    ssd = lissajous_models / "cdr_lissajous.ssd"
    stop = 0.2
    with Master(ssd, stop_time=stop) as m:
        free = m.run()
        t0 = time.monotonic()
        paced = run_paced(m)
        wall = time.monotonic() - t0
    assert paced.completed and len(paced) == len(free) == 201
    for name in free.names:
        np.testing.assert_array_equal(paced[name], free[name], err_msg=name)
    assert wall >= stop
    rt = paced.metadata["realtime"]
    assert rt["periods"] == 200 and rt["rt"] == "not requested"
    assert 0 <= rt["misses"] <= 200
    assert paced["rt.latency"][1:].min() >= 0  # never woken before a deadline
    np.testing.assert_array_equal(paced["rt.missed"][1:].astype(bool),
                                  paced["rt.compute"][1:] + paced["rt.latency"][1:] > 1e-3)
    # spinning the last 0.3 ms of each period changes when a step runs, not what it computes
    with Master(ssd, stop_time=stop) as m:
        spun = run_paced(m, spin=0.0003)
    assert spun.completed and spun.metadata["realtime"]["spin_s"] == 0.0003
    for name in free.names:
        np.testing.assert_array_equal(spun[name], free[name], err_msg=name)
    assert spun["rt.latency"][1:].min() >= 0


def test_split_run_is_the_whole_run_with_one_period_of_delay(lissajous_models):
    """The two-part co-simulation (the DDS loop's reference) against the whole system: the
    robot's first step sees the controller's initial outputs in both, and the one-period
    transport delay moves the tracked tip by far less than the tracking error itself."""
    from ptczd_cosim.master import simulate

    ssd = lissajous_models / "cdr_lissajous.ssd"
    stop = 1.5  # past the probing (t_control = 1.3 s) into tracking
    robot, controller = run_split(ssd, ROBOT, stop_time=stop)
    whole = simulate(ssd, stop_time=stop)
    assert robot.completed and controller.completed
    np.testing.assert_array_equal(robot.time, whole.time)
    np.testing.assert_array_equal(controller.time, whole.time)
    # the reference has no input: the same in both
    np.testing.assert_array_equal(controller["reference.r_d[1]"], whole["reference.r_d[1]"])
    # the plant's first step is the same (the controller's outputs at t0 in both)
    np.testing.assert_array_equal(robot["plant.r_a[1]"][:2], whole["plant.r_a[1]"][:2])
    r_a = np.stack([robot[f"plant.r_a[{i}]"] for i in (1, 2, 3)], axis=1)
    r_w = np.stack([whole[f"plant.r_a[{i}]"] for i in (1, 2, 3)], axis=1)
    r_d = np.stack([whole[f"reference.r_d[{i}]"] for i in (1, 2, 3)], axis=1)
    tracking = whole.time > 1.3
    # DELAY_TOL: a 1 ms delay in a loop whose error converges in t_c = 1 s changes the tip by
    # a small part of the distance still to go (half of it, with margin for the probing)
    gap = np.linalg.norm(r_a - r_w, axis=1)[tracking].max()
    error = np.linalg.norm(r_d - r_w, axis=1)[tracking].max()
    assert 0 < gap < 0.5 * error


def test_cli_run_realtime_writes_timing_and_mcap(lissajous_models, tmp_path, capsys):
    """``ptczd-cosim run --realtime --mcap``: the unpaced run's numbers, the per-period timing
    in the result and on the MCAP file's ``/ptczd/timing`` (read by mcap-ros2-support), and the
    summary printed; ``--rt-priority`` alone is refused."""
    pytest.importorskip("mcap_ros2")
    from mcap_ros2.reader import read_ros2_messages

    from ptczd_cosim.cli import main
    from ptczd_cosim.master import simulate
    from ptczd_cosim.results import SimulationResult

    ssd = lissajous_models / "cdr_lissajous.ssd"
    dds = lissajous_models / "dds" / "cdr_lissajous.toml"
    out, mcap = tmp_path / "r.npz", tmp_path / "r.mcap"
    assert main(["run", str(ssd), "--stop-time", "0.05", "--realtime", "--out", str(out),
                 "--mcap", str(mcap), "--dds", str(dds), "--no-progress"]) == 0
    assert "50 periods of 1000 us" in capsys.readouterr().err
    result = SimulationResult.from_npz(out)
    free = simulate(ssd, stop_time=0.05)
    np.testing.assert_array_equal(result["plant.r_a[1]"], free["plant.r_a[1]"])
    timing = [m for m in read_ros2_messages(str(mcap)) if m.channel.topic == "/ptczd/timing"]
    assert len(timing) == len(result) == 51
    np.testing.assert_array_equal([m.ros_msg.vector.x for m in timing], result["rt.latency"])
    assert main(["run", str(ssd), "--rt-priority", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--rt-priority: only with --realtime" in capsys.readouterr().err
    assert main(["run", str(ssd), "--spin", "0.0003", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--spin: only with --realtime" in capsys.readouterr().err
    assert main(["run", str(ssd), "--realtime", "--spin", "0.002", "--stop-time", "0.01",
                 "--out", str(tmp_path / "x.npz"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--spin: spin = 0.002 s; expected 0 <= spin <= the period 0.001 s" in err
    assert not (tmp_path / "x.npz").exists()


def test_missing_ros_extra_is_named_before_any_work(lissajous_models, tmp_path, capsys,
                                                    monkeypatch):
    """Without the ``ros`` extra, ``robot``, ``controller`` and ``run --mcap`` end at once with
    exit status 3 and one line naming the missing module and the extra to install, writing
    nothing (not an internal error after a run)."""
    import importlib.util

    from ptczd_cosim.cli import main

    real = importlib.util.find_spec
    hidden = {"cyclonedds", "mcap", "mcap_ros2"}
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in hidden else real(name, *a))
    ssd = lissajous_models / "cdr_lissajous.ssd"
    dds = lissajous_models / "dds" / "cdr_lissajous.toml"
    out = tmp_path / "x.npz"
    for side in ("robot", "controller"):
        assert main([side, str(ssd), "--dds", str(dds), "--out", str(out)]) == 3
        err = capsys.readouterr().err
        assert (f"ptczd-cosim {side}: error: ptczd-cosim {side} (the DDS loop) needs "
                "cyclonedds, not installed here; install it with: pip install "
                "'ptczd-cosim[ros]'") in err
    assert main(["run", str(ssd), "--out", str(out), "--mcap", str(tmp_path / "x.mcap"),
                 "--dds", str(dds), "--no-progress"]) == 3
    assert "--mcap needs mcap, mcap_ros2, not installed here" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "x.mcap").exists()
