"""``ptczd-cosim build``: write the project's FMUs (see :mod:`ptczd_cosim.fmu.build`).

Kept apart from the build module so that ``ptczd-cosim --help`` does not import CasADi.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run"]


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``ptczd-cosim build``."""
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="FMUs to build (default: the whole catalogue; see --list)")
    parser.add_argument("--fmu-dir", type=Path, default=Path("fmus"),
                        help="output folder (default: %(default)s)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--option", action="append", default=[], metavar="NAME.KEY=VALUE",
                        help="a builder keyword for one FMU, e.g. ptczd_controller.n=4 "
                        "(other controller dimensions); repeatable")
    parser.add_argument("--jobs", type=int, default=None,
                        help="compilers run in parallel (default: the number of cores)")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="the build cache shared by every checkout (default: "
                        "$PTCZD_COSIM_CACHE, else the user cache folder, "
                        "~/.cache/ptczd-cosim on Linux)")
    parser.add_argument("--no-cache", action="store_true",
                        help="neither take from nor store in the build cache")
    parser.add_argument("--list", action="store_true", help="list the catalogue and exit")
    parser.add_argument("--fmi-version", action="append", choices=("2.0", "3.0"), default=None,
                        help="FMI versions to write: 2.0 into FMU_DIR/<name>.fmu, 3.0 into "
                        "FMU_DIR/fmi3/<name>.fmu (default: both); repeatable")


def run(args: argparse.Namespace) -> int:
    """0 when every FMU is built or up to date; an FMU that failed to build raises
    :class:`~ptczd_cosim.errors.ExportError` (exit status 3) after the others are built; an
    unknown name or a bad option raises :class:`~ptczd_cosim.errors.InputError` (2)."""
    from .._io import check_output_dir
    from ..errors import ExportError, InputError
    from .build import CATALOGUE, build_all, with_options
    from .cache import default_cache

    if args.list:
        for name, recipe in CATALOGUE.items():
            print(f"{name:20s} {recipe.module}.{recipe.function}")
        return 0
    unknown = [n for n in args.names if n not in CATALOGUE]
    if unknown:
        raise InputError(f"unknown FMU {unknown}; known: {sorted(CATALOGUE)}")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: expected an integer >= 1")
    check_output_dir(args.fmu_dir, "--fmu-dir")
    if args.no_cache and args.cache_dir is not None:
        raise InputError("--no-cache and --cache-dir exclude each other")
    try:
        cache = False if args.no_cache else default_cache(args.cache_dir)
    except ValueError as exc:
        raise InputError(str(exc)) from exc
    catalogue = with_options(CATALOGUE, args.option)
    names = args.names or list(catalogue)
    versions = args.fmi_version or ("2.0", "3.0")
    bar = _progress(len(names) * len(versions))

    def done(res) -> None:
        if res.error:
            what = "FAILED   "
        elif not res.built:
            what = "unchanged"
        else:
            what = "cached   " if res.from_cache else "built    "
        line = (f"{what} {res.path}  ({res.seconds:.2f} s"
                + (f", source {res.source_hash[:12]})" if res.source_hash else ")"))
        if bar is None:
            print(line, flush=True)
        else:
            bar.write(line)
            bar.set_postfix_str(res.name)
            bar.update()

    try:
        results = build_all(names, args.fmu_dir, force=args.force, jobs=args.jobs,
                            keep_going=True, catalogue=catalogue, fmi_versions=versions,
                            cache=cache, progress=done)
    finally:
        if bar is not None:
            bar.close()
    failed = [f"{r.name}: {str(r.error).strip().splitlines()[0] if str(r.error).strip() else '?'}"
              for r in results if r.error]
    if failed:
        raise ExportError(f"{len(failed)} of {len(results)} FMUs could not be built: "
                          + "; ".join(failed))
    return 0


def _progress(total: int):
    """A tqdm bar on a terminal (one line per FMU above it as each finishes); None elsewhere
    or without tqdm (the lines are printed as they come)."""
    import sys

    if not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc="FMUs", unit="fmu")
