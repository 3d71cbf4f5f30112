"""Real-time factor of the compliant CTR's closed loops (``models/ctr_cosserat_*.ssd``).

Runs each compliant scenario (built FMUs in ``fmus/``) with the compiled fast path, recording
every output as ``ptczd-cosim run`` does, and prints, measured in this one process: the
control rate, the simulated time, the CPU time (``time.process_time``: the fast path runs
in-process, so it counts every FMU and the master) and the wall time, and their ratios to the
simulated time (>= 1: faster than real time). The rigid CTR's ``ctr_circle`` (1 kHz) runs
beside them for scale.

The machine's load disturbs wall times; the CPU ratio is the number to compare. Run:
``python benchmarks/ctr_cosserat_closed_loop.py [--stop-time S] [NAME ...]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ptczd_cosim.master import simulate
from ptczd_cosim.ssp import ScenarioInfo

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("ctr_cosserat_circle", "ctr_cosserat_point", "ctr_cosserat_load", "ctr_circle")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(NAMES))
    ap.add_argument("--stop-time", type=float, default=None,
                    help="simulate only this long, s (default: each scenario's stop time)")
    ap.add_argument("--models", type=Path, default=ROOT / "models")
    args = ap.parse_args()
    print(f"{'scenario':22s} {'control':>8s} {'sim s':>6s} {'CPU s':>7s} {'wall s':>7s} "
          f"{'CPU x RT':>9s} {'wall x RT':>9s}")
    for name in args.names:
        ssd = args.models / f"{name}.ssd"
        info = ScenarioInfo.from_ssd(ssd)
        stop = info.stop_time if args.stop_time is None else args.stop_time
        rate = 1.0 / (info.step * dict(info.rates).get("controller", 1))
        c0, w0 = time.process_time(), time.perf_counter()
        result = simulate(ssd, stop_time=stop, fast=True)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        status = "" if result.completed else f"  (stopped: {result.reason})"
        print(f"{name:22s} {rate:6.0f}Hz {stop:6.2f} {cpu:7.2f} {wall:7.2f} {stop / cpu:9.2f} "
              f"{stop / wall:9.2f}{status}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
