"""Run the CDR closed loop across two processes over DDS: the robot end and the controller end.

The scenario ``models/cdr_lissajous.ssd`` split by its binding ``models/dds/cdr_lissajous.toml``:
``ptczd-cosim robot`` runs the plant, the tip sensor and the encoders paced on the wall clock
and publishes ``rt/tip``, ``rt/joint_states`` ... as ROS 2 messages; ``ptczd-cosim controller``
runs the reference and the PTCZD controller on those samples and publishes
``rt/joint_commands``. Cyclone DDS is on the project's loopback configuration (no packet
leaves the machine). The two commands, each in a shell of its own, are::

    export CYCLONEDDS_URI=$(python -c "import ptczd_cosim.ros.dds as d; \
        print(d.LOOPBACK_CONFIG.as_uri())")
    ptczd-cosim robot models/cdr_lissajous.ssd --dds models/dds/cdr_lissajous.toml --out r.csv
    ptczd-cosim controller models/cdr_lissajous.ssd --dds models/dds/cdr_lissajous.toml \
        --out c.csv

This script starts both, waits for them, prints each end's timing and the tracking error
against the same scenario co-simulated in two parts with one period of transport delay (what
the loop computes when every sample is on time). With ``--quick`` (or
``PTCZD_EXAMPLES_QUICK=1``) the ends run 0.2 s of tracking in lockstep (each period waits for its
samples) and must give the numbers of that co-simulation exactly.

Run it from a checkout or an installed package::

    python examples/dds_loop.py --fmu-dir fmus [--rt-priority 80] [--mcap robot.mcap]
    python examples/dds_loop.py --quick
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ptczd_cosim.fmu import ensure_fmu
from ptczd_cosim.metrics import tracking_metrics
from ptczd_cosim.realtime import run_split
from ptczd_cosim.results import SimulationResult
from ptczd_cosim.ros.config import load_binding
from ptczd_cosim.ros.dds import use_loopback
from ptczd_cosim.ssp import ScenarioInfo, read_ssd, write_ssd
from ptczd_cosim.study import REFERENCE_SIGNALS, TIP_SIGNALS, model_path, with_fmus_from


def e_rmse(robot, controller, info) -> float:
    """Steady-state tracking error: r_a from the robot's end, r_d from the controller's."""
    n = min(len(robot), len(controller))
    r_d = np.stack([controller[s][:n] for s in REFERENCE_SIGNALS], axis=1)
    r_a = np.stack([robot[s][:n] for s in TIP_SIGNALS], axis=1)
    return tracking_metrics(robot.time[:n] - info.t_control, r_d, r_a,
                            min(info.t_conv, robot.time[n - 1] - info.t_control)).e_rmse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", type=Path, default=Path("fmus"), help="folder of the FMUs")
    parser.add_argument("--out", type=Path, default=Path("."), help="folder of the results")
    parser.add_argument("--rt-priority", type=int, default=None,
                        help="ask both ends for SCHED_FIFO at this priority")
    parser.add_argument("--mcap", type=Path, default=None,
                        help="also write the robot's topics as an MCAP file")
    parser.add_argument("--domain", type=int, default=None, help="DDS domain id")
    parser.add_argument("--quick", action="store_true",
                        default=bool(os.environ.get("PTCZD_EXAMPLES_QUICK")),
                        help="0.2 s of tracking in lockstep (also when "
                        "PTCZD_EXAMPLES_QUICK is set)")
    args = parser.parse_args(argv)

    ssd = model_path("cdr_lissajous")
    binding = ssd.parent / "dds" / "cdr_lissajous.toml"
    structure = read_ssd(ssd)
    info = ScenarioInfo.from_structure(structure)
    for component in structure.components:
        ensure_fmu(Path(component.source).stem, args.fmu_dir, model_exchange=False)
    stop = info.t_control + 0.2 if args.quick else info.stop_time
    env = use_loopback({**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        system = Path(tmp) / "cdr_lissajous.ssd"  # the scenario on --fmu-dir's FMUs
        write_ssd(with_fmus_from(structure, ssd.parent, args.fmu_dir), system)
        for ssv in ssd.parent.glob("cdr_lissajous*.ssv"):
            (system.parent / ssv.name).write_bytes(ssv.read_bytes())
        options = ["--dds", str(binding), "--stop-time", str(stop)]
        if args.domain is not None:
            options += ["--domain", str(args.domain)]
        if args.rt_priority is not None:
            options += ["--rt-priority", str(args.rt_priority)]
        robot_options = ["--lockstep"] if args.quick else []
        if args.mcap is not None:
            robot_options += ["--mcap", str(args.mcap)]
        outs = {side: args.out / f"{side}.npz" for side in ("robot", "controller")}
        command = [sys.executable, "-m", "ptczd_cosim"]
        ends = {side: subprocess.Popen(
            [*command, side, str(system), "--out", str(outs[side]), *options,
             *(robot_options if side == "robot" else [])],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for side in outs}
        for side, proc in ends.items():
            log, _ = proc.communicate(timeout=stop + 120)
            print(f"--- {side}:\n{log.rstrip()}")
            if proc.returncode != 0:
                raise SystemExit(f"the {side} end exited with status {proc.returncode}")
        robot_side = load_binding(binding, structure).robot  # plant, sensor, encoders
        reference = run_split(system, robot_side, stop_time=stop)
    robot, controller = (SimulationResult.from_npz(outs[s]) for s in ("robot", "controller"))
    e_loop, e_ref = e_rmse(robot, controller, info), e_rmse(*reference, info)
    rt = controller.metadata["realtime"]
    print(f"tip written to command published: p50 {rt['written_to_published_p50_us']:.0f} / "
          f"p99 {rt['written_to_published_p99_us']:.0f} us; robot periods without their "
          "command: "
          f"{robot.metadata['realtime']['commands_late']}")
    print(f"tracking e_RMSE: DDS loop {e_loop:.3e} m, co-simulation with one period of delay "
          f"{e_ref:.3e} m (ratio {e_loop / e_ref:.3f})")
    if args.quick:  # lockstep: the co-simulation's numbers exactly
        for name in reference[0].names:
            if not np.array_equal(robot[name], reference[0][name]):
                raise SystemExit(f"lockstep loop differs from the co-simulation in {name}")
    elif e_loop > 2 * e_ref:
        raise SystemExit(f"the DDS loop tracked {e_loop / e_ref:.2f} times worse than the "
                         "co-simulation (late samples: see the counters above)")
    print(f"wrote {outs['robot']} and {outs['controller']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
