"""Time of one PTCZD controller step evaluated from Python, side by side.

Prints the time per step of the controller block's CasADi step function called from Python
(numpy in, numpy out), the same function called on CasADi DM, and a plain numpy matrix-vector
product as a yardstick for Python call overhead, and the ratios to the yardstick.

Run: python benchmarks/controller_step.py
"""

import time

import casadi as ca
import numpy as np

from ptczd_cosim.controllers import build_controller


def per_call(fn, n=2000) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    t0 = time.perf_counter()
    blk = build_controller()
    step = blk.step()
    t_build = time.perf_counter() - t0
    p = blk.default_parameters()
    x = np.asarray(blk.init(p)).ravel()
    rng = np.random.default_rng(0)
    u = rng.normal(scale=0.01, size=len(blk.inputs))
    # put the block in its control phase so the whole step (estimator + RK4 IK) is timed
    x[blk.state_names.index("seg")] = 2 * 6 + 1
    x[blk.state_names.index("J_A[1]") : blk.state_names.index("J_A[1]") + 18] = rng.normal(size=18)
    x[blk.state_names.index("phi_dot[1]") : blk.state_names.index("phi_dot[1]") + 6] = 1e-3
    x[blk.state_names.index("nu_c")] = 0.5
    dm = [ca.DM(v) for v in (0.0, 1e-3, x, u, p)]
    A = rng.normal(size=(45, 45))
    rows = [
        ("controller step, numpy args", per_call(lambda: step(0.0, 1e-3, x, u, p))),
        ("controller step, DM args", per_call(lambda: step(*dm))),
        ("numpy 45x45 mat-vec (yardstick)", per_call(lambda: A @ x)),
    ]
    floor = rows[-1][1]
    print(f"build_controller(): {t_build * 1e3:.1f} ms, {blk.n_state} states, "
          f"{len(blk.inputs)} inputs, {len(blk.outputs)} outputs")
    print(f"{'what':40s} {'us/step':>10s} {'x yardstick':>12s}")
    for name, t in rows:
        print(f"{name:40s} {t * 1e6:10.1f} {t / floor:12.1f}")
    print(f"controller_step_us={rows[0][1] * 1e6:.1f}")


if __name__ == "__main__":
    main()
