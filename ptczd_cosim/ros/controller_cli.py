"""``ptczd-cosim controller SYSTEM --dds BINDING.toml --out c.csv``: the controller end of a
DDS loop (:func:`~.controller.run_controller`; arguments in :mod:`ptczd_cosim.ros.cli`)."""

from __future__ import annotations

import argparse

from .cli import register_common, run_side

__all__ = ["register", "run"]


def register(parser: argparse.ArgumentParser) -> None:
    register_common(parser, "controller")
    parser.add_argument("--set-spin", type=float, default=None, metavar="SECONDS",
                        help="take again at once instead of sleeping for SECONDS after a "
                        "sample's arrival (the rest of a set coming in) and from SECONDS before "
                        "to SECONDS after the next set is due (default: 0.3 of the step; 0: "
                        "always sleep; docs/guide/robot.rst)")


def run(args: argparse.Namespace) -> int:
    """``ptczd-cosim controller``: the controller end."""
    return run_side(args, "controller")
