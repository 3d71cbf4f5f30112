"""``ptczd-cosim run SYSTEM.ssp --stop-time T --out result.csv``: co-simulate an SSP system."""

from __future__ import annotations

import argparse
import gc
import os
import sys
from pathlib import Path

__all__ = ["register", "run", "parse_params"]


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("system", type=Path, help="an .ssp archive or an .ssd file")
    parser.add_argument(
        "--stop-time",
        type=float,
        default=None,
        help="end time in s (default: the system's default experiment)",
    )
    parser.add_argument("--start-time", type=float, default=None, help="start time in s")
    parser.add_argument(
        "--step", type=float, default=None, help="communication step in s (default: the system's)"
    )
    parser.add_argument(
        "--algorithm",
        choices=("jacobi", "gauss-seidel"),
        default=None,
        help="coupling scheme (default: the system's, else gauss-seidel)",
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="result file: .csv (fmpy's format) or .npz"
    )
    parser.add_argument(
        "--record",
        nargs="*",
        default=None,
        metavar="COMP.VAR",
        help="variables to record (default: every output)",
    )
    parser.add_argument(
        "--record-every",
        type=int,
        default=1,
        metavar="K",
        help="record every K-th communication point",
    )
    parser.add_argument(
        "--rate",
        action="append",
        default=[],
        metavar="COMP=K",
        help="step component COMP every K base steps (repeatable)",
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="set a parameter or input start value (repeatable)",
    )
    parser.add_argument(
        "--iterate", action="store_true", help="solve algebraic loops by fixed-point iteration"
    )
    parser.add_argument(
        "--retry",
        type=int,
        default=0,
        metavar="N",
        help="retry a failed step from the saved FMU state, up to 2**N sub-steps",
    )
    parser.add_argument(
        "--engine",
        choices=("fast", "python", "auto"),
        default="auto",
        help="compiled fast path, Python engine, or fast when gcc is available",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the run in real time: one communication step per period of "
                        "the monotonic clock (absolute deadlines); prints and records the "
                        "timing (wake-up latency, compute time, missed deadlines)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P", nargs="?",
                        const=80, help="with --realtime: ask for SCHED_FIFO at priority P "
                        "(default 80) and locked memory; says so when the OS refuses")
    parser.add_argument("--spin", type=float, default=None, metavar="SECONDS",
                        help="with --realtime: spin on the clock for the last SECONDS before "
                        "each deadline instead of sleeping (at most the step; e.g. 0.0003 on "
                        "a virtual machine, docs/guide/robot.rst)")
    parser.add_argument("--mcap", type=Path, default=None,
                        help="also write the result as an MCAP file with ROS 2 encodings, "
                        "topics as the binding --dds declares them")
    parser.add_argument("--dds", type=Path, default=None, metavar="BINDING.toml",
                        help="the topics of --mcap (see ptczd-cosim robot)")


def parse_params(items: list[str]) -> dict[str, float]:
    """``COMP.VAR=VALUE`` items (``--param``) as a mapping; InputError for a malformed or
    repeated one."""
    from ..errors import InputError

    params: dict[str, float] = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise InputError(f"--param {item!r}: expected COMP.VAR=VALUE with a number")
        if key in params:
            raise InputError(f"--param {key}: given twice ({params[key]!r} and {value})")
        params[key] = number
    return params


def run(args: argparse.Namespace) -> int:
    """0 when the run reached its stop time, 1 when it stopped before (what it computed is kept
    under :func:`~ptczd_cosim._io.failed_name` of ``--out``; an existing ``--out`` is left as it
    is); bad arguments and input raise (exit status 2, one line, by :func:`ptczd_cosim.cli.main`).
    """
    # A run does no linear algebra: numpy's BLAS need not start its thread pool when numpy is
    # loaded (on 2 cores a third of numpy's import time); a value the user set is kept.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # Importing the engine and numpy creates tens of thousands of objects and no garbage: the
    # cyclic collector, which would scan them again and again while they load, is held off
    # until they are loaded and then told to leave them out of later collections (gc.freeze).
    gc.disable()
    try:
        from .._checks import require_extra
        from .._io import check_output_file
        from ..errors import InputError
        from .simulation import simulate
    finally:
        gc.freeze()
        gc.enable()

    rates = {}
    for item in args.rate:
        comp, sep, k = item.partition("=")
        if not sep or not k.isdigit() or int(k) < 1:
            raise InputError(f"--rate {item!r}: expected COMP=K with an integer K >= 1")
        rates[comp] = int(k)
    params = parse_params(args.param)
    out = check_output_file(args.out, (".csv", ".npz"))
    if args.rt_priority is not None and not args.realtime:
        raise InputError("--rt-priority: only with --realtime")
    if args.spin is not None and not args.realtime:
        raise InputError("--spin: only with --realtime")
    if args.mcap is not None and args.dds is None:
        raise InputError("--mcap: needs --dds BINDING.toml (the topics and their fields)")
    if args.mcap is not None:
        require_extra("ros", "--mcap", "mcap", "mcap_ros2")
    mcap = None if args.mcap is None else check_output_file(args.mcap, (".mcap",))
    fast = {"fast": True, "python": False, "auto": "auto"}[args.engine]
    options = dict(
        start_time=args.start_time,
        algorithm=args.algorithm,
        rates=rates,
        record=args.record,
        record_every=args.record_every,
        iterate=args.iterate,
        retry=args.retry,
        fast=fast,
    )
    if args.realtime:
        from ..realtime.clock import PeriodLog, spin_ns
        from ..realtime.paced import run_paced
        from .simulation import Master

        spin = 0.0 if args.spin is None else args.spin
        with Master(args.system, stop_time=args.stop_time, step=args.step, **options) as m:
            try:
                spin_ns(spin, m.options.step)
            except ValueError as exc:
                raise InputError(f"--spin: {exc}") from None
            result = run_paced(m, params, rt_priority=args.rt_priority, spin=spin)
        rt = result.metadata["realtime"]
        print(f"ptczd-cosim run: {PeriodLog.describe(rt)}; {rt['rt']}", file=sys.stderr)
    else:
        result = simulate(
            args.system,
            args.stop_time,
            args.step,
            parameters=params,
            progress=not args.no_progress and sys.stderr.isatty(),
            **options,
        )
    from ..ros.recording import write_run

    target = write_run(result, out, mcap, args.system, args.dds)
    if not result.completed:
        reason = " ".join(str(result.reason).split())
        print(f"ptczd-cosim run: stopped at t = {result.stop_time} s: {reason}; the "
              f"{len(result)} points computed are in {target}", file=sys.stderr)
        return 1
    print(f"{len(result)} points of {len(result.names)} variables written to {out}")
    return 0
