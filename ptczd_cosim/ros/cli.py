"""``ptczd-cosim robot`` and ``ptczd-cosim controller``: the two ends of a DDS loop.

Both take the system and its TOML binding; each writes its side's result (``--out``; on a stop
before the end, the project's ``.failed`` name beside it) and, with ``--mcap``, an MCAP file of
its side's topics, and prints the timing summary. ``register``/``run`` serve the robot
command, :mod:`ptczd_cosim.ros.controller_cli` the controller's (both through
:func:`register_common` and :func:`run_side`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["register", "run", "register_common", "run_side"]


def register_common(parser: argparse.ArgumentParser, side: str) -> None:
    """The arguments both ends take."""
    parser.add_argument("system", type=Path, help="an .ssd or .ssp")
    parser.add_argument("--dds", type=Path, required=True, metavar="BINDING.toml",
                        help="the DDS binding: robot components, topics, QoS, fields "
                             "(e.g. models/dds/cdr_lissajous.toml)")
    parser.add_argument("--out", type=Path, required=True,
                        help=f"the {side} side's result: .csv or .npz")
    parser.add_argument("--mcap", type=Path, default=None,
                        help="also write the side's topics as an MCAP file (ROS 2 encodings)")
    parser.add_argument("--stop-time", type=float, default=None,
                        help="end time in s (default: the system's)")
    parser.add_argument("--domain", type=int, default=None,
                        help="DDS domain id (default: the binding's)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P", nargs="?",
                        const=80, help="ask for SCHED_FIFO at priority P (default 80) and "
                        "locked memory; says so when the OS refuses")
    parser.add_argument("--param", action="append", default=[], metavar="COMP.VAR=VALUE",
                        help="set a parameter (repeatable)")


def register(parser: argparse.ArgumentParser) -> None:
    register_common(parser, "robot")
    parser.add_argument("--lockstep", action="store_true",
                        help="wait for each period's command instead of pacing in real time")
    parser.add_argument("--spin", type=float, default=0.0, metavar="SECONDS",
                        help="spin on the clock for the last SECONDS before each deadline "
                        "instead of sleeping (at most the step; e.g. 0.0003 on a virtual "
                        "machine, docs/guide/robot.rst)")
    parser.add_argument("--command-wait", type=float, default=None, metavar="SECONDS",
                        help="wait up to SECONDS after each deadline for the period's command "
                        "when it is not in yet (default: half the step; at most the step)")


def run_side(args: argparse.Namespace, side: str) -> int:
    """Run one end; 0 when it reached the stop time, 1 when it stopped (watchdog, the other
    end left, a failed step), 130 when interrupted; bad input raises."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from .._checks import require_extra
    from .._io import check_output_file
    from ..master.cli import parse_params
    from ..realtime.clock import PeriodLog
    from .dds import use_loopback

    require_extra("ros", f"ptczd-cosim {side} (the DDS loop)", "cyclonedds")
    if args.mcap is not None:
        require_extra("ros", "--mcap", "mcap", "mcap_ros2")
    use_loopback()
    out = check_output_file(args.out, (".csv", ".npz"))
    mcap = None if args.mcap is None else check_output_file(args.mcap, (".mcap",))
    params = parse_params(args.param)
    if side == "robot":
        from .robot import run_robot

        result = run_robot(args.system, args.dds, stop_time=args.stop_time, domain=args.domain,
                           parameters=params, rt_priority=args.rt_priority,
                           realtime=not args.lockstep, spin=args.spin,
                           command_wait=args.command_wait)
    else:
        from .controller import run_controller

        result = run_controller(args.system, args.dds, stop_time=args.stop_time,
                                domain=args.domain, parameters=params,
                                rt_priority=args.rt_priority, set_spin=args.set_spin)
    from .recording import write_run

    target = write_run(result, out, mcap, args.system, args.dds)
    rt = result.metadata["realtime"]
    prog = f"ptczd-cosim {side}"
    print(f"{prog}: {PeriodLog.describe(rt)}; {rt['rt']}", file=sys.stderr)
    if side == "controller":
        print(f"{prog}: tip written to command published p50 "
              f"{rt['written_to_published_p50_us']:.0f} / p99 "
              f"{rt['written_to_published_p99_us']:.0f} / max "
              f"{rt['written_to_published_max_us']:.0f} us (tip taken to command published "
              f"p50 {rt['response_p50_us']:.0f} / p99 {rt['response_p99_us']:.0f} us); "
              f"{rt['periods_without_samples']} periods without samples", file=sys.stderr)
    else:
        print(f"{prog}: {rt['commands_late']} periods without their command", file=sys.stderr)
    for topic, counts in rt["topics"].items():
        bad = {k: v for k, v in counts.items() if k not in ("received", "used") and v}
        if bad:
            print(f"{prog}: {topic}: {bad}", file=sys.stderr)
    if not result.completed:
        interrupted = str(result.reason).startswith("interrupted")
        print(f"{prog}: stopped at t = {result.stop_time:g} s: {result.reason}; the "
              f"{len(result)} points computed are in {target}", file=sys.stderr)
        return 130 if interrupted else 1
    print(f"{len(result)} points of {len(result.names)} variables written to {out}")
    return 0


def run(args: argparse.Namespace) -> int:
    """``ptczd-cosim robot``: the robot end."""
    return run_side(args, "robot")
