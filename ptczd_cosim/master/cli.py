"""``ptczd-cosim run SYSTEM.ssp --stop-time T --out result.csv``: co-simulate an SSP system."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register", "run"]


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


def run(args: argparse.Namespace) -> int:
    from ..errors import PtczdError
    from .simulation import simulate

    rates = {}
    for item in args.rate:
        comp, sep, k = item.partition("=")
        if not sep or not k.isdigit():
            print(f"--rate {item!r}: expected COMP=K with an integer K >= 1", file=sys.stderr)
            return 2
        rates[comp] = int(k)
    params = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        try:
            params[key] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            print(f"--param {item!r}: expected COMP.VAR=VALUE with a number", file=sys.stderr)
            return 2
    if args.out.suffix not in (".csv", ".npz"):
        print(f"--out {args.out}: expected a .csv or .npz file", file=sys.stderr)
        return 2
    fast = {"fast": True, "python": False, "auto": "auto"}[args.engine]
    try:
        result = simulate(
            args.system,
            args.stop_time,
            args.step,
            start_time=args.start_time,
            algorithm=args.algorithm,
            rates=rates,
            record=args.record,
            record_every=args.record_every,
            parameters=params,
            iterate=args.iterate,
            retry=args.retry,
            fast=fast,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except PtczdError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.suffix == ".csv":
        result.to_csv(args.out)
    else:
        result.to_npz(args.out)
    if not result.completed:
        print(f"stopped at t = {result.stop_time} s: {result.reason}", file=sys.stderr)
        return 1
    print(f"{len(result)} points of {len(result.names)} variables written to {args.out}")
    return 0
