"""The ``ptczd-cosim`` command: one entry point, one subcommand per job.

Each subcommand lives in the module that does the work; this file only lists them, so that
``ptczd-cosim --help`` imports nothing heavy. A module listed here provides
``register(parser: argparse.ArgumentParser) -> None`` (adds its arguments) and
``run(args: argparse.Namespace) -> int`` (0 success, 1 a run or a checked claim failed) and
raises for everything else: :func:`main` is the one place that turns an exception into one line
on stderr and an exit status (:func:`ptczd_cosim.errors.exit_code`); ``--debug`` adds the
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence

from ._version import __version__
from .errors import EXIT_INPUT, EXIT_NOT_CARRIED_OUT, exit_code, one_line

__all__ = ["main", "SUBCOMMANDS", "EXIT_MEANINGS", "EXIT_STATUS", "EXIT_STATUS_HELP",
           "OneLineParser", "build_parser"]

#: exit status -> what it means; the same for every subcommand (``--help``, the README and the
#: documentation's CLI pages are made from it)
EXIT_MEANINGS: dict[int, str] = {
    0: "success",
    1: "a simulation failed (stopped before its end) or a checked claim is false",
    2: "bad usage or input: an argument, file, element or value is not what is expected",
    3: "a check could not be carried out (undecided verification, failed build or write), "
       "or an internal error",
    130: "interrupted (Ctrl-C)",
}

#: the exit statuses, as ``--help`` states them
EXIT_STATUS_HELP = "exit status (every subcommand):\n" + "\n".join(
    f"  {code:<2d} {meaning}" for code, meaning in EXIT_MEANINGS.items()
) + ("\nerrors are one line on stderr naming the file, element or value; "
     "--debug adds the traceback.")


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (and exit status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: name -> (module, one-line help). Modules are imported only when their subcommand is used
#: (and by ``--help`` to show their arguments).
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "build": ("ptczd_cosim.build_cli", "build the project's FMUs into fmus/ and pack every "
              "scenario into fmus/<name>.ssp (skips unchanged ones)"),
    "pack": ("ptczd_cosim.archives", "pack scenarios into fmus/<name>.ssp archives that run "
             "unchanged in libcosim and fmpy"),
    "verify": ("ptczd_cosim.verify.cli", "certified checks of the paper's stability conditions"),
    "run": ("ptczd_cosim.master.cli", "co-simulate an SSP system (.ssp or .ssd) into CSV/NPZ"),
    "robot": ("ptczd_cosim.ros.cli", "the robot end of a DDS loop: the plant side of a system "
              "paced in real time on ROS 2 topics"),
    "controller": ("ptczd_cosim.ros.controller_cli", "the controller end of a DDS loop: the "
                   "controller side of a system driven by the robot's ROS 2 topics"),
    "sweep": ("ptczd_cosim.sweep.cli", "parameter sweeps and Monte Carlo studies of a scenario"),
    "paper": ("ptczd_cosim.paper", "run the paper's studies and write tables, figures, report"),
}

#: subcommand -> exit status -> what it means (the documentation's CLI pages are made from it)
EXIT_STATUS: dict[str, dict[int, str]] = {
    name: {code: m for code, m in EXIT_MEANINGS.items() if code != 130} for name in SUBCOMMANDS
}


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, only that subcommand's module is imported (a run of one
    subcommand does not pay for the imports of the others)."""
    parser = OneLineParser(
        prog="ptczd-cosim",
        description="Predefined-time convergent (PTCZD) control of continuum robots as FMI 2.0 "
        "co-simulation: build the FMUs, run SSP systems, reproduce the paper, verify its claims.",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=EXIT_STATUS_HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the traceback of an error")
        if only is None or only == name:
            importlib.import_module(module).register(p)
        p.set_defaults(_module=module)
    return parser


def build_parser() -> argparse.ArgumentParser:
    """The ``ptczd-cosim`` parser with every subcommand's arguments (the documentation's CLI
    pages are made from it; imports each subcommand's module)."""
    return _parser()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    first = next((w for w in words if not w.startswith("-")), None)
    parser = _parser(first if first in SUBCOMMANDS else None)
    args = parser.parse_args(words)
    if args.command is None:
        parser.print_help()
        return 0
    prog = f"ptczd-cosim {args.command}"
    try:
        module = importlib.import_module(args._module)
        return int(module.run(args))
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the one error path of the command line
        code = exit_code(exc)
        if args.debug:
            traceback.print_exc()
        internal = code == EXIT_NOT_CARRIED_OUT and not _on_purpose(exc)
        kind = "internal error" if internal else "error"
        hint = "" if args.debug or kind == "error" else " (run with --debug for the traceback)"
        print(f"{prog}: {kind}: {one_line(exc)}{hint}", file=sys.stderr)
        return code


def _on_purpose(exc: BaseException) -> bool:
    """Whether ``exc`` is an error the package raises on purpose (or an OS error on a file)."""
    from .errors import PtczdError

    return isinstance(exc, (PtczdError, ValueError, OSError))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
