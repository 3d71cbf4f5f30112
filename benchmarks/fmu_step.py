"""Build time (cold and cached) and per-step time in fmpy of every project FMU.

Run:  python benchmarks/fmu_step.py [--steps 2000] [--repeats 3] [NAME ...]

For each FMU (default: the five of the paper's systems) it reports, side by side in one run:

* cold build: :func:`ensure_fmu` with ``force=True`` (builder + generation + compile + pack),
  and apart the block builder, the source generation (CasADi C + hash) and the compile + pack
  (from the manifest);
* cached build: :func:`ensure_fmu` on the unchanged FMU (builder + generation + hash, no
  compile);
* per step through fmpy's ``FMU2Slave``: ``setReal(inputs) + doStep + getReal(outputs)``, and
  ``doStep`` alone; next to it the same step evaluated by calling the CasADi functions from
  Python (``update`` + ``output``), and the ratio;
* the output of ``fmpy.validation.validate_fmu``.

Times are the best of ``--repeats`` runs (wall clock, ``time.perf_counter``).

``--against DIR`` also times ``DIR/<name>.fmu`` (FMUs built by another checkout, e.g. an older
commit's ``ptczd-cosim build --fmu-dir DIR``) in the same process, the two alternating repeat
by repeat, and prints the ratio of this checkout's step time to that one's.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from ptczd_cosim.fmu.build import CATALOGUE, MANIFEST, PROJECT_FMUS, ensure_fmu
from ptczd_cosim.fmu.codegen import generate_sources


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def build_times(name: str, fmu_dir: Path) -> dict[str, float]:
    recipe = CATALOGUE[name]
    t0 = time.perf_counter()
    block = recipe.block()
    t1 = time.perf_counter()
    generate_sources(block, recipe.options)
    t2 = time.perf_counter()
    cold = ensure_fmu(name, fmu_dir, force=True)
    cached = ensure_fmu(name, fmu_dir)
    assert cold.built and not cached.built
    manifest = json.loads((fmu_dir / MANIFEST).read_text())
    return {"builder": t1 - t0, "generate": t2 - t1,
            "compile_pack": float(manifest[name]["compile_seconds"]),
            "cold": cold.seconds, "cached": cached.seconds}


def run_fmu(name: str, path: Path, steps: int, with_io: bool = True,
            keep: bool = False) -> np.ndarray | None:
    """``steps`` steps of the FMU at ``path`` through fmpy's ``FMU2Slave`` with the block's
    default inputs (with ``with_io``: ``setReal`` before and ``getReal`` after each
    ``doStep``); with ``keep``, the outputs of every step."""
    block = CATALOGUE[name].block()
    h = block.default_step
    unzip = extract(str(path))
    md = read_model_description(unzip)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    in_vr = [vrs[v] for v in block.input_names]
    out_vr = [vrs[v] for v in block.output_names]
    u_list = list(block.default_inputs())
    rows = []
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(steps):
            if with_io and in_vr:
                fmu.setReal(in_vr, u_list)
            fmu.doStep(k * h, h)
            if with_io:
                y = fmu.getReal(out_vr)
                if keep:
                    rows.append(y)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    return np.asarray(rows, dtype=float) if keep else None


def step_times(name: str, path: Path, steps: int, repeats: int) -> dict[str, float]:
    block = CATALOGUE[name].block()
    h = block.default_step
    u = block.default_inputs()

    def fmu_run(with_io: bool) -> None:
        run_fmu(name, path, steps, with_io)

    p = block.default_parameters()
    x0 = np.asarray(block.init(p), dtype=float).ravel()

    def casadi_run() -> None:
        x = x0
        for k in range(steps):
            block.output(k * h, x, u, p)
            x = block.update(k * h, h, x, u, p)

    return {
        "fmpy_io": _best(lambda: fmu_run(True), repeats) / steps,
        "fmpy_dostep": _best(lambda: fmu_run(False), repeats) / steps,
        "casadi": _best(casadi_run, repeats) / steps,
    }


def compare(names: list[str], against: Path, steps: int, repeats: int) -> int:
    """Step time of this checkout's FMUs against those in ``against``, interleaved."""
    missing = [n for n in names if not (against / f"{n}.fmu").is_file()]
    if missing:
        print(f"error: {against} has no {', '.join(f'{n}.fmu' for n in missing)}",
              file=sys.stderr)
        return 2
    print(f"{'FMU':20s} {'this':>10s} {'against':>10s} {'ratio':>7s}")
    print(f"{'':20s} {'us/step':>10s} {'us/step':>10s} {'':>7s}")
    with tempfile.TemporaryDirectory() as tmp:
        ours = Path(tmp)
        for name in names:
            ensure_fmu(name, ours, model_exchange=False)
            best = {"this": float("inf"), "against": float("inf")}
            for _ in range(repeats):  # alternate, so that a change of load hits both
                best["this"] = min(best["this"], step_times(
                    name, ours / f"{name}.fmu", steps, 1)["fmpy_io"])
                best["against"] = min(best["against"], step_times(
                    name, against / f"{name}.fmu", steps, 1)["fmpy_io"])
            print(f"{name:20s} {best['this'] * 1e6:10.1f} {best['against'] * 1e6:10.1f} "
                  f"{best['this'] / best['against']:7.3f}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(PROJECT_FMUS),
                        help=f"FMUs of the catalogue (default: {' '.join(PROJECT_FMUS)})")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", type=Path, default=None,
                        help="folder of FMUs of the same names to time side by side")
    args = parser.parse_args(argv)
    if args.against is not None:
        return compare(args.names, args.against, args.steps, args.repeats)

    with tempfile.TemporaryDirectory() as tmp:
        fmu_dir = Path(tmp)
        rows = []
        for name in args.names:
            b = build_times(name, fmu_dir)
            s = step_times(name, fmu_dir / f"{name}.fmu", args.steps, args.repeats)
            problems = validate_fmu(str(fmu_dir / f"{name}.fmu"))
            rows.append((name, b, s, problems))

    print(f"{'FMU':18s} {'builder':>8s} {'generate':>9s} {'compile':>8s} {'cold':>7s} "
          f"{'cached':>7s} | {'set+step+get':>12s} {'doStep':>8s} {'CasADi py':>10s} "
          f"{'py/FMU':>7s}")
    print(f"{'':18s} {'s':>8s} {'s':>9s} {'s':>8s} {'s':>7s} {'s':>7s} | {'us':>12s} "
          f"{'us':>8s} {'us':>10s} {'':>7s}")
    for name, b, s, _ in rows:
        print(f"{name:18s} {b['builder']:8.2f} {b['generate']:9.2f} {b['compile_pack']:8.2f} "
              f"{b['cold']:7.2f} {b['cached']:7.2f} | {s['fmpy_io'] * 1e6:12.1f} "
              f"{s['fmpy_dostep'] * 1e6:8.1f} {s['casadi'] * 1e6:10.1f} "
              f"{s['casadi'] / s['fmpy_io']:7.1f}")
    print()
    for name, _, _, problems in rows:
        print(f"validate_fmu({name}.fmu): {problems if problems else '[] (no problems)'}")
    return 0 if all(not p for *_, p in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
