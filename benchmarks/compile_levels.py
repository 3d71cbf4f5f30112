"""Compile time against step time of every catalogue FMU at gcc's -O0, -O1 and -O2.

Run:  python benchmarks/compile_levels.py [--steps 2000] [--repeats 3] [--levels -O0 -O1 -O2]
                                          [NAME ...]

For each FMU (default: the whole catalogue) the block's CasADi C is generated once; then, for
each level, the FMI 2.0 Co-Simulation FMU (wrapper and ``model.c``; the Model Exchange products
are on no stepping path and are compiled at -O0 whatever the level) is compiled without the
build cache and

* its compile cost is the CPU time (user + system) of the compiler processes, which, unlike wall
  time, hardly depends on what else the machine runs;
* its step time is ``setReal + doStep + getReal`` through fmpy (best of ``--repeats``, as in
  ``benchmarks/fmu_step.py``);
* its outputs over the run are compared with those at the level the catalogue uses now (the
  largest relative difference; the flag ``-ffp-contract=off`` keeps the arithmetic of every level
  the same operation by operation, so a difference here is one of last bits).

The table it prints is the one in ``docs/guide/building.rst``; the catalogue's default level per
FMU (``ExportOptions.optimisation`` in its recipe) is chosen from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import sys
import tempfile
from pathlib import Path

import numpy as np

from ptczd_cosim.fmu.build import CATALOGUE
from ptczd_cosim.fmu.codegen import generate_model, generate_sources
from ptczd_cosim.fmu.export import export_fmu

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_step import run_fmu, step_times  # noqa: E402  (a sibling benchmark script)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def measure(name: str, levels: list[str], steps: int, repeats: int, tmp: Path) -> list[dict]:
    recipe = CATALOGUE[name]
    block = recipe.block()
    cs = dataclasses.replace(recipe.options, model_exchange=False)
    model = generate_model(block, cs)
    rows = []
    for level in levels:
        options = dataclasses.replace(cs, optimisation=level)
        sources = generate_sources(block, options, model=dataclasses.replace(model,
                                                                             options=options))
        path = tmp / level.strip("-") / f"{name}.fmu"
        c0 = _children_cpu()
        export_fmu(block, path, sources=sources)
        cpu = _children_cpu() - c0
        step = step_times(name, path, steps, repeats)["fmpy_io"]
        rows.append({"name": name, "level": level, "compile_cpu_s": cpu, "step_us": step * 1e6,
                     "y": run_fmu(name, path, min(steps, 500), keep=True),
                     "model_c_mb": len(sources.files["model.c"]) / 1e6})
    ref = next((r for r in rows if r["level"] == recipe.options.optimisation), rows[0])
    for r in rows:
        scale = np.maximum(np.abs(ref["y"]), 1e-300)
        r["rel_diff"] = float(np.max(np.abs(r["y"] - ref["y"]) / scale, initial=0.0))
        r["default"] = r["level"] == recipe.options.optimisation
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(CATALOGUE),
                        help="FMUs of the catalogue (default: all)")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--levels", nargs="+", default=["-O0", "-O1", "-O2"])
    parser.add_argument("--rst", type=Path, default=None,
                        help="also write the rows as a reStructuredText list-table here")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(CATALOGUE))
    if unknown:
        parser.error(f"unknown FMU(s) {unknown}; the catalogue has {sorted(CATALOGUE)}")

    print(f"{'FMU':20s} {'model.c':>8s} {'level':>5s} {'compile':>8s} {'step':>9s} "
          f"{'step/best':>9s} {'max rel diff':>12s}")
    print(f"{'':20s} {'MB':>8s} {'':>5s} {'CPU s':>8s} {'us':>9s} {'':>9s} "
          f"{'vs default':>12s}")
    table = [".. list-table::", "   :header-rows: 1", ""]
    table += _rst_row(["FMU", "``model.c`` (MB)", "level", "compile (CPU s)", "step (us)",
                       "step / best", "max rel. diff. vs the catalogue's level"])
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.names:
            rows = measure(name, args.levels, args.steps, args.repeats, Path(tmp))
            best = min(r["step_us"] for r in rows)
            for r in rows:
                mark = " *" if r["default"] else ""
                print(f"{name:20s} {r['model_c_mb']:8.2f} {r['level']:>5s} "
                      f"{r['compile_cpu_s']:8.1f} {r['step_us']:9.1f} "
                      f"{r['step_us'] / best:9.2f} {r['rel_diff']:12.1e}{mark}", flush=True)
                table += _rst_row([f"``{name}``", f"{r['model_c_mb']:.2f}",
                                   f"{r['level']}{mark}", f"{r['compile_cpu_s']:.1f}",
                                   f"{r['step_us']:.1f}", f"{r['step_us'] / best:.2f}",
                                   f"{r['rel_diff']:.1e}"])
    print("* the catalogue's level now")
    if args.rst is not None:
        args.rst.write_text("\n".join(table) + "\n", encoding="utf-8")
    return 0


def _rst_row(cells: list[str]) -> list[str]:
    return [f"   * - {cells[0]}", *(f"     - {c}" for c in cells[1:])]


if __name__ == "__main__":
    sys.exit(main())
