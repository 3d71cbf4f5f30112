"""The CDR Lissajous closed loop across two processes over DDS on loopback, paced at 1 kHz.

``ptczd-cosim robot`` (plant, sensor, encoders, paced on absolute deadlines) and ``ptczd-cosim
controller`` (reference, PTCZD controller) run as two processes on the scenario's binding
(``models/dds/cdr_lissajous.toml``), Cyclone DDS on the project's loopback configuration
(``CYCLONEDDS_URI``: loopback only, no multicast, the peer 127.0.0.1), a domain of their own.
The same scenario is then co-simulated in this process as two parts joined with a one-period
transport delay (:func:`ptczd_cosim.realtime.run_split`: what the loop computes when every
sample arrives in its period). Printed, side by side:

* the machine's load while the loop ran (load average and the busiest other processes: the
  machine is shared; on a virtual machine also the CPU time its host took from it, ``steal``);
* each end's timing summary and the DDS counters;
* ``misses``: the fraction of the robot's periods that missed their deadline (the period's
  work ended after the next deadline) or had no command of their own (the command for
  ``t_k`` not in when period ``k`` began: the robot held the previous one); the periods of a
  loop that stopped early (watchdog, divergence) count as missed;
* ``p99_latency_us``: the 99th percentile, over the controller's steps, of the time from the
  tip sample's source timestamp (``rt/tip``, the first topic the robot publishes in a period:
  the robot's write, on the CLOCK_REALTIME both processes share) to the publication of the
  command computed from it. It holds the transport and the controller's wake-up, so it bounds
  the time from the tip's arrival to the command's publication from above;
* ``e_rmse_ratio``: the tracking e_RMSE after t_c (task time from ``t_control``) of the DDS loop
  over that of the one-period-delay co-simulation (``nan`` when the loop stopped before the
  steady state).

The last three lines are ``misses=<fraction>``, ``p99_latency_us=<us>`` and
``e_rmse_ratio=<ratio>`` (targets of issue 28: at most 0.01, 500 and 2).

Both ends ask for ``SCHED_FIFO`` and locked memory (``--rt-priority``, default 80; ``--no-rt``
for normal scheduling) and the script prints what the OS granted. Needs the ``bench`` extra
(``pip install -e '.[bench]'``: cyclonedds, psutil) and builds the scenario's missing FMUs
into ``--fmu-dir``.

Run: python benchmarks/realtime_loop.py [--stop-time 30] [--fmu-dir fmus] [--rt-priority 80]
     [--no-rt] [--domain 42] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

from ptczd_cosim.fmu import ensure_fmu
from ptczd_cosim.metrics import tracking_metrics
from ptczd_cosim.realtime import run_split
from ptczd_cosim.results import SimulationResult
from ptczd_cosim.ros.dds import use_loopback
from ptczd_cosim.ssp import ScenarioInfo, read_ssd, write_ssd
from ptczd_cosim.study import REFERENCE_SIGNALS, TIP_SIGNALS, model_path, with_fmus_from

ROBOT = ("plant", "sensor", "enc_a", "enc_b")


def e_rmse(robot: SimulationResult, controller: SimulationResult, info: ScenarioInfo) -> float:
    """Tracking e_RMSE after t_c: r_a from the robot's side, r_d from the controller's, on
    their common points."""
    n = min(len(robot), len(controller))
    np.testing.assert_array_equal(robot.time[:n], controller.time[:n])
    r_d = np.stack([controller[s][:n] for s in REFERENCE_SIGNALS], axis=1)
    r_a = np.stack([robot[s][:n] for s in TIP_SIGNALS], axis=1)
    return tracking_metrics(robot.time[:n] - info.t_control, r_d, r_a, info.t_conv).e_rmse


def busiest(own: set[int], n: int = 5) -> list[str]:
    """The ``n`` busiest other processes over a second (name, % of one core)."""
    procs = [p for p in psutil.process_iter(["pid", "name"]) if p.pid not in own]
    for p in procs:
        try:
            p.cpu_percent(None)
        except psutil.Error:
            pass
    time.sleep(1.0)
    load = []
    for p in procs:
        try:
            load.append((p.cpu_percent(None), p.info["name"], p.pid))
        except psutil.Error:
            pass
    return [f"{name}[{pid}] {cpu:.0f} %" for cpu, name, pid in sorted(load, reverse=True)[:n]]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=30.0, help="s of the loop")
    parser.add_argument("--fmu-dir", type=Path, default=Path("fmus"), help="folder of the FMUs")
    parser.add_argument("--rt-priority", type=int, default=80, help="SCHED_FIFO priority")
    parser.add_argument("--no-rt", action="store_true", help="normal scheduling")
    parser.add_argument("--domain", type=int, default=42, help="DDS domain id")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep both ends' results (.npz) in this folder")
    args = parser.parse_args(argv)

    ssd = model_path("cdr_lissajous")
    binding = ssd.parent / "dds" / "cdr_lissajous.toml"
    structure = read_ssd(ssd)
    info = ScenarioInfo.from_structure(structure)
    for component in structure.components:
        ensure_fmu(Path(component.source).stem, args.fmu_dir, model_exchange=False)
    env = use_loopback({**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    print(f"Cyclone DDS configuration: {env['CYCLONEDDS_URI']}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        out = args.keep or tmp
        out.mkdir(parents=True, exist_ok=True)
        system = tmp / "models" / "cdr_lissajous.ssd"  # the scenario with --fmu-dir's FMUs
        system.parent.mkdir()
        write_ssd(with_fmus_from(structure, ssd.parent, args.fmu_dir.resolve()), system)
        for ssv in ssd.parent.glob("cdr_lissajous*.ssv"):
            (system.parent / ssv.name).write_bytes(ssv.read_bytes())
        rt = [] if args.no_rt else ["--rt-priority", str(args.rt_priority)]
        common = ["--dds", str(binding), "--stop-time", str(args.stop_time), "--domain",
                  str(args.domain), *rt]
        cmd = [sys.executable, "-m", "ptczd_cosim"]
        ends = {side: subprocess.Popen([*cmd, side, str(system), "--out",
                                        str(out / f"{side}.npz"), *common],
                                       env=env, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True)
                for side in ("robot", "controller")}
        cpu0, t_cpu0 = psutil.cpu_times(), time.monotonic()
        time.sleep(min(5.0, args.stop_time / 2))
        print(f"load average {os.getloadavg()[0]:.2f} (2-core machine shared with other "
              f"work); busiest other processes: "
              f"{', '.join(busiest({os.getpid(), *(p.pid for p in ends.values())}))}")
        logs = {side: p.communicate(timeout=args.stop_time + 300)[0] for side, p in ends.items()}
        cpu1, t_cpu1 = psutil.cpu_times(), time.monotonic()
        steal = getattr(cpu1, "steal", 0.0) - getattr(cpu0, "steal", 0.0)
        print(f"CPU time the hypervisor took from this VM while the loop ran (steal): "
              f"{steal:.2f} s of {2 * (t_cpu1 - t_cpu0):.1f} core-s")
        for side, log in logs.items():
            print(f"--- {side} (exit {ends[side].returncode})")
            print(log.rstrip())
        results = {}
        for side in ends:
            path = out / f"{side}.npz"
            path = path if path.exists() else out / f"{side}.failed.npz"
            if not path.exists():
                print(f"the {side} end wrote no result (exit {ends[side].returncode}; its "
                      "output is above): no measurement", file=sys.stderr)
                return 3
            results[side] = SimulationResult.from_npz(path)
        ref_robot, ref_controller = run_split(system, ROBOT, stop_time=args.stop_time)

    robot, controller = results["robot"], results["controller"]
    r, c = robot.metadata["realtime"], controller.metadata["realtime"]
    complete = robot.completed and controller.completed
    periods = r["periods"]
    planned = len(ref_robot) - 1  # a loop that stopped early missed the periods it never ran
    misses = (r["loop_misses"] + planned - periods) / planned
    e_ref = e_rmse(ref_robot, ref_controller, info)
    try:
        e_loop = e_rmse(robot, controller, info)
    except ValueError as exc:  # stopped before the steady state: no e_RMSE to compare
        print(f"the DDS loop has no e_RMSE: {exc}")
        e_loop = float("nan")
    print(f"robot: {periods} periods, {r['misses']} overran, {r['commands_late']} without "
          f"their command; {r['rt']}")
    print(f"controller: {c['periods']} steps, {c['periods_without_samples']} periods without "
          f"samples; tip taken -> set complete p50 {c['latency_p50_us']:.0f} / p99 "
          f"{c['latency_p99_us']:.0f} us, set -> command published p50 "
          f"{c['compute_p50_us']:.0f} / p99 {c['compute_p99_us']:.0f} us, DDS transport "
          f"(source timestamp to taken) p50 {c['transport_p50_us']:.0f} us; {c['rt']}")
    ended = ("both ends completed" if complete else
             f"STOPPED: {robot.reason or controller.reason}")
    print(f"tracking e_RMSE after t_c: DDS loop {e_loop:.3e} m, one-period-delay "
          f"co-simulation {e_ref:.3e} m ({ended})")
    print(f"misses={misses:.5f}")
    print(f"p99_latency_us={c['written_to_published_p99_us']:.1f}")
    print(f"e_rmse_ratio={e_loop / e_ref:.4f}")
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
