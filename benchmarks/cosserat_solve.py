"""Tip positions and solve times of the Cosserat-rod tendon robot (tension input, no gravity).

Prints, for tensions [2,0,0,0,1,0] N and [4,0,0,0,2,0] N, the tip position (mm) with no load,
with a 0.1 N tip force along -z and along +x of the base frame; the agreement with the PCC
model given the same tendon lengths; and the time of one solve, cold (zero initial guess) and
warm-started (from the solution), for the CasADi virtual machine and for the generated C
compiled with gcc (as in the FMU), value only ("value") and with the implicit-function Jacobian
and the second directional derivative the plant block needs ("value, IFT J, d2r").

With ``--fmu``, also builds the ``cdr_cosserat_plant`` FMU (or reuses it from ``--fmu-dir``)
and times one communication step (1 ms) of it in fmpy, with a 0.05 N push along +x.

Run: ``python benchmarks/cosserat_solve.py [--repeat 20] [--no-compile] [--fmu]``.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ptczd_cosim.plants import cdr_cosserat as cc
from ptczd_cosim.plants.cdr import CdrParams, build_cdr
from ptczd_cosim.plants.routing import TendonRouting

TENSIONS = ([2, 0, 0, 0, 1, 0], [4, 0, 0, 0, 2, 0])
TIP_FORCES = {"no load": (0, 0, 0), "0.1 N along -z": (0, 0, -0.1), "0.1 N along +x": (0.1, 0, 0)}


def median_time(fun, repeat: int) -> float:
    """Median wall time of one call, s (after one warm-up call)."""
    fun()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def pcc_agreement(steps: int) -> tuple[float, float]:
    """Worst tip difference (m) to the PCC model with the same tendon lengths: with the
    backbone lengths from the tendons' common mode, and with the nominal 0.2 m segments."""
    prm = cc.CdrCosseratParams(steps_per_interval=steps)
    model = cc.build_cosserat(prm)
    loads = np.zeros(len(cc.LOAD_NAMES))
    worst_exact = worst_nominal = 0.0
    nominal = build_cdr()
    for tau in TENSIONS:
        tau = np.asarray(tau, dtype=float)
        r, _, w0, _ = model.tension_solution(tau, loads)
        straight = prm.robot.routing.straight_tendon_lengths()
        ell = straight + np.asarray(model.shoot(w0, tau, loads)[3], dtype=float).ravel()
        s1, s2 = ell[:3].mean(), ell[3:].mean() - ell[:3].mean()
        pcc = build_cdr(CdrParams(routing=TendonRouting(segment_lengths=(s1, s2))))
        r_exact = np.asarray(pcc.kinematics(np.r_[[s1] * 3, [s1 + s2] * 3] - ell)).ravel()
        r_nom = np.asarray(nominal.kinematics(straight - ell)).ravel()
        worst_exact = max(worst_exact, float(np.max(np.abs(r - r_exact))))
        worst_nominal = max(worst_nominal, float(np.max(np.abs(r - r_nom))))
    return worst_exact, worst_nominal


def compiled(fun: ca.Function, folder: Path) -> tuple[ca.Function, float]:
    """``fun`` generated as C, compiled with gcc -O2 and loaded; and the build time, s."""
    t0 = time.perf_counter()
    src = folder / f"{fun.name()}.c"
    lib = folder / f"{fun.name()}.so"
    fun.generate(str(src.name), {"with_header": False})
    Path(src.name).replace(src)
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return ca.external(fun.name(), str(lib)), time.perf_counter() - t0


def fmu_step_time(fmu_dir: Path, n_steps: int) -> tuple[float, float]:
    """Build (or reuse) the plant FMU; wall time per 1 ms step in fmpy (s) and the build (s)."""
    from fmpy import read_model_description, simulate_fmu

    from ptczd_cosim.fmu.build import ensure_fmu

    built = ensure_fmu("cdr_cosserat_plant", fmu_dir)
    md = read_model_description(str(built.path))
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    h = 1e-3
    sig = np.zeros(n_steps + 1, dtype=[("time", float)] + [(v, float) for v in names])
    sig["time"] = h * np.arange(n_steps + 1)
    for name, value in (("phi_cmd[1]", 2e-3), ("phi_cmd[2]", -1e-3), ("phi_cmd[3]", -1e-3),
                        ("phi_cmd[5]", 1e-3)):
        sig[name] = value
    sig["f_push[1]"][n_steps // 2:] = 0.05
    t0 = time.perf_counter()
    simulate_fmu(str(built.path), stop_time=n_steps * h, output_interval=h, input=sig,
                 output=["r_a[1]"])
    return (time.perf_counter() - t0) / n_steps, built.seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--fmu", action="store_true", help="also time the plant FMU in fmpy")
    ap.add_argument("--fmu-dir", type=Path, default=Path("fmus"))
    ap.add_argument("--fmu-steps", type=int, default=200)
    args = ap.parse_args()

    model = cc.build_cosserat()
    print("tip position (mm), base frame, no gravity")
    for tau in TENSIONS:
        for label, force in TIP_FORCES.items():
            r = cc.tip_position(tau, force) * 1e3
            print(f"  tau = {tau} N, {label:15s}: x = {r[0]:9.4f}  y = {r[1]:9.4f}  "
                  f"z = {r[2]:9.4f}")

    for steps in (8, 32):
        exact, nominal = pcc_agreement(steps)
        print(f"PCC agreement, {steps} RK4 steps per sub-interval: {exact:.2e} m with the "
              f"same tendon lengths (backbone length from their common mode); {nominal:.2e} m "
              "with the nominal 0.2 m segments (backbone compression)")

    tau = np.asarray(TENSIONS[0], dtype=float)
    loads = np.zeros(len(cc.LOAD_NAMES))
    loads[0:3] = TIP_FORCES["0.1 N along +x"]
    sol = np.asarray(model.solution_tension(tau, loads, np.zeros(6))[1]).ravel()
    zero_dir = np.zeros(6)
    funs = {
        "value": (model.solution_tension, lambda f, g: f(tau, loads, g)),
        "value, IFT J, d2r": (model.tip_tension, lambda f, g: f(tau, loads, g, zero_dir)),
    }
    print(f"one solve, tau = {TENSIONS[0]} N, 0.1 N tip force along +x (median of "
          f"{args.repeat}):")
    with tempfile.TemporaryDirectory() as tmp:
        for label, (fun, call) in funs.items():
            cold = median_time(lambda f=fun, c=call: c(f, np.zeros(6)), max(args.repeat // 4, 3))
            warm = median_time(lambda f=fun, c=call: c(f, sol), max(args.repeat // 4, 3))
            print(f"  CasADi VM, {label:21s}: cold {cold * 1e3:8.2f} ms, warm {warm * 1e3:8.2f} ms")
            if args.no_compile:
                continue
            cfun, build = compiled(fun, Path(tmp))
            cold_c = median_time(lambda f=cfun, c=call: c(f, np.zeros(6)), args.repeat)
            warm_c = median_time(lambda f=cfun, c=call: c(f, sol), args.repeat)
            print(f"  gcc -O2,   {label:21s}: cold {cold_c * 1e3:8.2f} ms, warm "
                  f"{warm_c * 1e3:8.2f} ms (ratio VM / C warm {warm / warm_c:5.1f}; "
                  f"build {build:.0f} s)")
    if args.fmu:
        step, build = fmu_step_time(args.fmu_dir, args.fmu_steps)
        print(f"cdr_cosserat_plant FMU in fmpy: {step * 1e3:.2f} ms per 1 ms step over "
              f"{args.fmu_steps} steps (push from half-way; build or check {build:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
