"""Our engine against libcosim on the same SSP archive: whole processes, 10 s of CDR task, 1 ms.

Each run is a fresh Python process timed from its start to its exit (interpreter, imports,
loading the archive and its FMUs, the run, writing the result), on the archive
``ptczd-cosim build`` writes (``fmus/cdr_lissajous.ssp``):

* ``ours``     -- ``ptczd-cosim run ARCHIVE --algorithm jacobi --stop-time T --record <tip>
  --out <tmp>.npz`` (the compiled fast path, the tip position recorded at every step);
* ``libcosim`` -- ``CosimExecution.from_ssp_file(ARCHIVE)`` (base step and parameter values
  from the archive), a time-series observer on the same three outputs, ``simulate_until(T)``,
  the samples saved as ``.npz``.

Python writes byte code for both into a temporary folder (``PYTHONPYCACHEPREFIX``), as an
installed package has it. Both runs do the same FMI calls on the same FMUs (the Jacobi scheme;
the numbers agree to 1e-12, ``tests/test_other_tools.py``). The rounds interleave the two
(the order alternates), so a load that comes and goes on the machine hits both; each round's
ratio is printed, then the median, the spread, the same for the CPU time (user + system of
every thread: on a loaded machine the wall time of a single-threaded process and of one that
steps its FMUs in worker threads are shared out differently) and as the last line
``ours_over_libcosim=<median of the round ratios of the wall times>``.

Run: python benchmarks/vs_libcosim.py [--ssp fmus/cdr_lissajous.ssp] [--stop-time 10]
     [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

TIP = ("plant.r_a[1]", "plant.r_a[2]", "plant.r_a[3]")

LIBCOSIM = textwrap.dedent("""
    import sys
    import numpy as np
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp, stop, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    names = sys.argv[4:]
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(ssp)
    n = round(stop * 1000)  # 1 ms steps
    obs = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(obs)
    index = {i.name.decode(): i.index for i in ex.slave_infos()}
    refs = []
    for name in names:
        comp, var = name.split(".", 1)
        ref = {v.name.decode(): v.reference for v in ex.slave_variables(index[comp])}[var]
        obs.start_time_series(index[comp], ref, CosimVariableType.REAL)
        refs.append((index[comp], ref))
    if not ex.simulate_until(round(stop * 1e9)):
        sys.exit("libcosim stopped early")
    data = {}
    for name, (i, ref) in zip(names, refs):
        times, steps, values = obs.time_series_real_samples(i, ref, 1, n + 1)
        data[name] = np.asarray(values)
    data["time"] = np.asarray(times) * 1e-9
    np.savez(out, **data)
""")


def timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system, every thread) in s of the process ``cmd`` from
    its start to its exit (fails loudly)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode:
        raise SystemExit(f"{cmd[:4]} failed ({done.returncode}): {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return seconds, cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ssp", type=Path, default=Path("fmus/cdr_lissajous.ssp"),
                    help="the archive (default: %(default)s, from `ptczd-cosim build`)")
    ap.add_argument("--stop-time", type=float, default=10.0, help="s (default: %(default)s)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds (default: 5)")
    args = ap.parse_args(argv)
    if not args.ssp.exists():
        raise SystemExit(f"{args.ssp}: no such archive; run `ptczd-cosim build` first")
    with tempfile.TemporaryDirectory() as tmp:
        ours_cmd = [sys.executable, "-m", "ptczd_cosim.cli", "run", str(args.ssp),
                    "--algorithm", "jacobi", "--stop-time", repr(args.stop_time),
                    "--no-progress", "--out", f"{tmp}/ours.npz", "--record", *TIP]
        lib_cmd = [sys.executable, "-c", LIBCOSIM, str(args.ssp), repr(args.stop_time),
                   f"{tmp}/libcosim.npz", *TIP]
        # byte code cached as an installed package has it (in a folder of its own, also where
        # the environment says not to write it); the first runs warm the caches (byte code,
        # the fast path's library, the page cache) for both
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = f"{tmp}/pycache"
        # the same numpy start for both: `ptczd-cosim run` sets one BLAS thread (it does no
        # linear algebra), and so does the libcosim script's process here (it uses numpy only
        # to save its samples), so the setting does not count for either side
        env["OPENBLAS_NUM_THREADS"] = "1"
        timed(ours_cmd, env)
        timed(lib_cmd, env)
        ours, lib, ratios, cpu_ratios = [], [], [], []
        for k in range(args.rounds):
            pair = (ours_cmd, lib_cmd) if k % 2 == 0 else (lib_cmd, ours_cmd)
            first, second = timed(pair[0], env), timed(pair[1], env)
            (o, o_cpu), (c, c_cpu) = (first, second) if k % 2 == 0 else (second, first)
            ours.append(o)
            lib.append(c)
            ratios.append(o / c)
            cpu_ratios.append(o_cpu / c_cpu)
            print(f"round {k + 1}: ours {o:.3f} s (cpu {o_cpu:.3f} s), libcosim {c:.3f} s "
                  f"(cpu {c_cpu:.3f} s), ratio {o / c:.3f} (cpu {o_cpu / c_cpu:.3f})")
    print(f"ours     median {statistics.median(ours):.3f} s (min {min(ours):.3f}, "
          f"max {max(ours):.3f})")
    print(f"libcosim median {statistics.median(lib):.3f} s (min {min(lib):.3f}, "
          f"max {max(lib):.3f})")
    print(f"cpu time ratios (user + system; libcosim steps its FMUs in worker threads): min "
          f"{min(cpu_ratios):.3f}, median {statistics.median(cpu_ratios):.3f}, max "
          f"{max(cpu_ratios):.3f}")
    print(f"wall time ratios: min {min(ratios):.3f}, median {statistics.median(ratios):.3f}, "
          f"max {max(ratios):.3f}")
    print(f"ours_over_libcosim={statistics.median(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
